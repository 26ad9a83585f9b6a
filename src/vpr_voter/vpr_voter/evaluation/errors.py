"""The one exception the evaluator's tools (vpr-evaluate, vpr-ballots) raise for input they cannot use."""
from __future__ import annotations


class EvaluationError(RuntimeError):
    """Input the evaluator cannot use; the message names the file and the problem."""
