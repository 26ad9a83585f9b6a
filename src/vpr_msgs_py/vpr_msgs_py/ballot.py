"""`BallotData`: one technique's top-K vote for one frame, as numpy arrays, and the checks of a ballot.

`validate_ballot` is the one definition of a valid ballot, used by the voter node (through
`BallotData`), the evaluator's bag reader and the voting API. Its element checks are
`ballot_problem`, plain loops that the voting core compiles with numba and runs on every ballot
of a vote; a problem found there is worded by `validate_ballot` on that ballot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vpr_msgs_py.errors import VotingInputError

UINT32_MAX = 2**32 - 1

# The problems `ballot_problem` finds, in the order it looks for them.
NO_PROBLEM = 0
ID_OUT_OF_RANGE = 1  # an id outside [0, 2**32) (negative, or too large for Ballot.msg's uint32)
ID_BEYOND_REFERENCES = 2  # an id at or beyond the reference set's size, when that is known
DUPLICATE_ID = 3  # an id listed twice
SCORE_NOT_FINITE = 4  # a NaN or infinite score


def has_duplicate(ids: np.ndarray) -> bool:
    """Whether an id occurs more than once in `ids`, by numpy's sort (the voting core compiles its own
    implementation, `vpr_voter.voting.profile`, over ids already checked to lie in [0, 2**32))."""
    ordered = np.sort(ids)
    return bool((ordered[1:] == ordered[:-1]).any())


def ballot_problem(ids: np.ndarray, scores: np.ndarray, reference_count: int) -> int:
    """The first problem of one ballot, NO_PROBLEM if none: `ids` (integers) and `scores` of the
    same length, `reference_count` the reference set's size (0: unknown)."""
    n = len(ids)
    for j in range(n):
        if ids[j] < 0 or ids[j] > UINT32_MAX:
            return ID_OUT_OF_RANGE
    if reference_count > 0:
        for j in range(n):
            if ids[j] >= reference_count:
                return ID_BEYOND_REFERENCES
    if n <= 32:  # a short ballot: compare every pair
        for j in range(1, n):
            for earlier in range(j):
                if ids[j] == ids[earlier]:
                    return DUPLICATE_ID
    elif has_duplicate(ids):
        return DUPLICATE_ID
    for j in range(n):
        if not math.isfinite(scores[j]):
            return SCORE_NOT_FINITE
    return NO_PROBLEM


def validate_ballot(technique: str, ids: np.ndarray, scores: np.ndarray, reference_count: int = 0, *,
                    voter: str | None = None) -> None:
    """Raise VotingInputError unless the ballot keeps the Ballot.msg contract.

    The contract: a non-empty technique name; ids and scores 1-D and of equal length; ids integers,
    unique, in [0, 2**32) and below `reference_count` when that is known (non-zero); scores finite.
    Messages name the ballot by its technique, or by `voter` when given (the voting API's
    "voter 3", which needs no technique name).
    """
    if voter is None and not technique:
        raise VotingInputError("ballot has an empty technique name; set Ballot.technique")
    who = voter if voter is not None else f"'{technique}'"
    ids = np.asarray(ids)
    scores = np.asarray(scores)
    if ids.ndim != 1 or scores.ndim != 1:
        raise VotingInputError(f"ballot of {who}: ids and scores must be 1-D sequences")
    if len(ids) != len(scores):
        raise VotingInputError(
            f"ballot of {who} has {len(ids)} ids but {len(scores)} scores; they must have the same length"
        )
    if not len(ids):
        return
    if ids.dtype.kind not in "iu":
        raise VotingInputError(f"ballot of {who}: ids must be integers, got {ids.dtype}")
    problem = ballot_problem(ids, scores, reference_count)
    if problem == ID_OUT_OF_RANGE:
        negative = ids[ids < 0].tolist()
        if negative:
            raise VotingInputError(f"ballot of {who} has negative reference ids {negative}, outside [0, 2**32)")
        raise VotingInputError(f"ballot of {who} has reference ids {ids[ids > UINT32_MAX].tolist()} outside [0, 2**32)")
    if problem == ID_BEYOND_REFERENCES:
        raise VotingInputError(
            f"ballot of {who} names reference id {int(ids.max())}, "
            f"but its reference set has only {reference_count} references"
        )
    if problem == DUPLICATE_ID:
        unique, counts = np.unique(ids, return_counts=True)
        raise VotingInputError(f"ballot of {who} lists reference id(s) {unique[counts > 1].tolist()} more than once "
                               "(duplicate ids): each id may be ranked once")
    if problem == SCORE_NOT_FINITE:
        raise VotingInputError(f"ballot of {who} has NaN or infinite scores")


@dataclass(frozen=True, eq=False)
class BallotData:
    """A validated ballot (compared by identity: its fields are arrays). `stamp_ns` is the query image's header stamp in nanoseconds."""

    stamp_ns: int
    technique: str
    reference_set: str
    ids: np.ndarray
    scores: np.ndarray
    compute_time: float = 0.0
    reference_count: int = 0
    frame_id: str = ""

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids)
        if ids.size == 0:
            ids = ids.astype(np.int64)
        scores = np.asarray(self.scores, dtype=np.float64)
        validate_ballot(self.technique, ids, scores, self.reference_count)
        object.__setattr__(self, "ids", ids.astype(np.uint32))
        object.__setattr__(self, "scores", scores.astype(np.float32))

    @property
    def k(self) -> int:
        """Number of ranked ids."""
        return len(self.ids)
