"""The registry of voting rules: name -> `Rule` (its compiled kernel, definition, confidence and
reference), filled by the `@rule` decorators of the rule modules.

Every rule is one kernel over one frame (`registry`); `vpr_voter.voting.vote` applies it to one frame
or to many, and ranks the candidates with the tie-break chain.
"""
from __future__ import annotations

from vpr_msgs_py.errors import VotingInputError
from vpr_voter.voting.decide import Drivers
from vpr_voter.voting.rules import pairwise, positional, runoff, score_fusion  # noqa: F401 (they register the rules)
from vpr_voter.voting.rules.registry import REGISTRY, Option, Rule, markdown_table as _markdown_table, rule

# The paper's five rules first, in its order, then the others by family.
PAPER_RULES: tuple[str, ...] = ("plurality", "borda", "condorcet", "contingent", "irv")
RULES: dict[str, Rule] = {name: REGISTRY[name] for name in PAPER_RULES}
RULES.update({name: r for name, r in REGISTRY.items() if name not in RULES})
RULE_NUMBERS: dict[str, int] = {name: number for number, name in enumerate(RULES)}
# The loops over frames for every rule at once, rule r = RULE_NUMBERS[name] (for benchmarks; `voting` compiles
# the loops of the rules a process uses).
DRIVERS = Drivers({name: r.kernel for name, r in RULES.items()})


def get_rule(name: str) -> Rule:
    """The registered rule called `name`; VotingInputError (a ValueError) listing the valid names otherwise."""
    try:
        return RULES[name]
    except (KeyError, TypeError):
        raise VotingInputError(f"unknown voting rule {name!r}; valid rules: {', '.join(RULES)}") from None


def markdown_table() -> str:
    """The table of the registered rules in docs/voting-rules.md (see `registry.markdown_table`)."""
    return _markdown_table(RULES)


__all__ = ["DRIVERS", "PAPER_RULES", "RULES", "RULE_NUMBERS", "Option", "Rule", "get_rule", "markdown_table", "rule"]
