"""The rule registry (`@rule`), the documented rule table drawn from it, and how the kernels are compiled."""
from __future__ import annotations

import importlib
import inspect

import numba
import pytest

from conftest import REPO
from vpr_msgs_py.errors import VotingInputError
from vpr_voter.voting import compiled
from vpr_voter.voting.rules import PAPER_RULES, RULES, get_rule, markdown_table
from vpr_voter.voting.rules.registry import Option

CORE_MODULES = ["vpr_voter.voting.profile", "vpr_voter.voting.decide", "vpr_voter.voting.rules.counting", "vpr_voter.voting.rules.positional",
                "vpr_voter.voting.rules.pairwise", "vpr_voter.voting.rules.runoff", "vpr_voter.voting.rules.score_fusion"]


def test_every_rule_is_its_kernel_with_its_docstring_as_definition():
    assert list(RULES)[:5] == list(PAPER_RULES)
    assert len(RULES) == 19
    for name, rule in RULES.items():
        assert rule.name == name and get_rule(name) is rule
        assert rule.definition == " ".join(inspect.getdoc(getattr(rule.kernel, "py_func", rule.kernel)).split())
        assert rule.paper == (name in PAPER_RULES)
    assert [n for n, r in RULES.items() if r.refuses] == ["kemeny"]


def test_unknown_rules_and_options_are_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match="unknown voting rule 'borda2'; valid rules: plurality, borda, condorcet"):
        get_rule("borda2")
    with pytest.raises(VotingInputError, match="rule 'borda' has no option"):
        RULES["borda"].option_values({"k": 3})
    assert RULES["approval"].option_values({"k": 5}).tolist() == [5.0]
    assert RULES["combsum"].option_values({"normalisation": "zscore"}).tolist() == [1.0]
    assert RULES["irv"].option_values({}).tolist() == [0.0]  # elimination one
    with pytest.raises(VotingInputError, match=r"rrf needs k >= 0, got k=-1"):
        RULES["rrf"].option_values({"k": -1})
    with pytest.raises(VotingInputError, match="needs a number for k"):
        Option(3, minimum=1).encode("approval", "k", "three")


def documented_rule_table() -> str:
    text = (REPO / "docs" / "voting-rules.md").read_text()
    start = text.find("| rule | | definition | confidence | reference |")
    assert start >= 0, "docs/voting-rules.md has no rule table (header '| rule | | definition | confidence | reference |')"
    lines = []
    for line in text[start:].splitlines():
        if not line.startswith("|"):
            break
        lines.append(line)
    return "\n".join(lines) + "\n"


def test_the_documented_rule_table_is_the_registry():
    """docs/voting-rules.md's table of rules must be `vpr_voter.voting.rules.markdown_table()` verbatim (same
    names, same definitions): paste its output over the table when a rule changes."""
    assert documented_rule_table() == markdown_table()


def test_the_rule_table_lists_every_rule_with_its_definition():
    table = markdown_table().splitlines()
    assert len(table) == 2 + len(RULES)
    for line, rule in zip(table[2:], RULES.values()):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == f"`{rule.name}`" and cells[1] == ("paper" if rule.paper else "")
        assert cells[2].startswith(rule.definition) and cells[3] == rule.confidence and cells[4] == rule.reference


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="with NUMBA_DISABLE_JIT=1 nothing is compiled")
def test_every_compiled_function_of_the_core_is_cached_with_the_core_stamp():
    """numba's cache entry of each kernel goes stale when any core source changes (not only its own
    file), so a kernel never runs with a stale copy of a function it calls from another module."""
    found = 0
    for name in CORE_MODULES:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if isinstance(value, numba.core.registry.CPUDispatcher) and value.__module__ == name:
                assert compiled.CoreCacheLocator in numba.core.caching.CacheImpl._locator_classes
                assert inspect.getsourcefile(value.py_func) in map(str, compiled.CORE_SOURCES), value
                if value.targetoptions.get("cache"):
                    assert isinstance(value._cache._impl.locator, compiled.CoreCacheLocator), value
                    assert value._cache._impl.locator.get_source_stamp() == compiled.core_stamp()
                found += 1
    assert found > 20
    assert {path.name for path in compiled.CORE_SOURCES} >= {"profile.py", "decide.py", "ballot.py", "pairwise.py"}


def test_the_core_stamp_covers_every_source_of_the_rules_package():
    rules_dir = REPO / "src" / "vpr_voter" / "vpr_voter" / "rules"
    assert {p.resolve() for p in rules_dir.glob("*.py")} <= set(compiled.CORE_SOURCES)
    assert [name for name, _, _ in compiled.core_stamp()] == [path.name for path in compiled.CORE_SOURCES]
