"""The registry of voting rules, in the style of pref_voting: `@rule(name, ...)` on a rule's kernel.

A kernel is a compiled function `kernel(frame, options) -> (score, confidence, refused)` over one
`profile.Frame`: score (C,) per candidate, higher = better; the winner's confidence in [0, 1];
refused, True for a frame the rule declines to decide (its `refuses` says when). `options` holds
the rule's options as float64 in the order they are declared (a choice as its index). The
kernel's docstring is the rule's definition.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from vpr_msgs_py.markdown import pipe_table
from vpr_msgs_py.errors import VotingInputError


@dataclass(frozen=True)
class Option:
    """A rule option: its default, and either the choices it takes or the least value it takes."""

    default: Any
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    meaning: str = ""

    def encode(self, rule: str, name: str, value: Any) -> float:
        """The value as the kernel reads it; VotingInputError naming the valid values otherwise."""
        if self.choices:
            if value not in self.choices:
                raise VotingInputError(f"unknown {name} {value!r} for {rule}: use one of {', '.join(self.choices)}")
            return float(self.choices.index(value))
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise VotingInputError(f"{rule} needs a number for {name}, got {value!r}")
        if self.minimum is not None and not value >= self.minimum:
            meaning = f" ({self.meaning})" if self.meaning else ""
            raise VotingInputError(f"{rule} needs {name} >= {self.minimum:g}{meaning}, got {name}={value}")
        return float(value)


@dataclass(frozen=True, eq=False)
class Rule:
    """A registered voting rule: its kernel, its compiled loops over frames, and its documentation."""

    name: str
    kernel: Callable
    definition: str
    confidence: str
    reference: str
    paper: bool = False
    options: dict[str, Option] = field(default_factory=dict)
    refuses: str = ""  # when the rule declines a frame ("" for never)
    default_options: np.ndarray = field(default=None, repr=False)

    def option_values(self, options: dict[str, Any]) -> np.ndarray:
        """The kernel's float64 options for the given ones (the others at their defaults)."""
        if not options:
            return self.default_options
        unknown = set(options) - set(self.options)
        if unknown:
            valid = ", ".join(self.options) or "none"
            raise VotingInputError(f"rule {self.name!r} has no option(s) {sorted(unknown)}; its options: {valid}")
        return np.array([o.encode(self.name, name, options.get(name, o.default)) for name, o in self.options.items()])


REGISTRY: dict[str, Rule] = {}


def rule(name: str, *, confidence: str, reference: str, paper: bool = False,
         options: dict[str, Option] | None = None, refuses: str = "") -> Callable[[Callable], Callable]:
    """Register the decorated kernel as the rule `name`; its docstring is the definition."""

    def register(kernel: Callable) -> Callable:
        doc = inspect.getdoc(getattr(kernel, "py_func", kernel))
        if not doc:
            raise TypeError(f"rule {name!r}: its kernel needs a docstring, the rule's definition")
        if name in REGISTRY:
            raise ValueError(f"rule {name!r} is registered twice")
        spec = options or {}
        defaults = np.array([o.encode(name, key, o.default) for key, o in spec.items()], dtype=np.float64)
        REGISTRY[name] = Rule(name, kernel, " ".join(doc.split()), confidence, reference, paper, spec, refuses, defaults)
        return kernel

    return register


def markdown_table(rules: dict[str, Rule]) -> str:
    """The table of rules in docs/voting-rules.md: name, whether the paper uses it, definition (with its options),
    confidence, reference."""
    rows = []
    for r in rules.values():
        definition = r.definition
        if r.options:
            definition += " Options: " + ", ".join(
                f"`{k}={o.default}`" + (f" (or {', '.join(c for c in o.choices if c != o.default)})" if o.choices else "")
                for k, o in r.options.items()) + "."
        rows.append([f"`{r.name}`", "paper" if r.paper else "", definition, r.confidence, r.reference])
    return "\n".join(pipe_table(["rule", None, "definition", "confidence", "reference"], rows)) + "\n"
