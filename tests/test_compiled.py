"""How the voting core is compiled and cached (`vpr_voter.voting.compiled`, `decide.Drivers`, `voting.warm_up`): a
process compiles the kernels of the rules it uses only, says so in one line while it compiles, and caches
them where it can write."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba
import pytest
from numba.core import caching

from vpr_voter.voting import compiled, decide
from vpr_voter.voting.rules import RULES

JIT_ONLY = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="with NUMBA_DISABLE_JIT=1 nothing compiles")

# In a fresh process: warm the live voter's loops for a rule and its fallback, then list the rules whose
# kernel this process compiled (a kernel loaded from the cache has no signature).
VOTER = ("import sys; from vpr_voter.voting.rules import RULES; from vpr_voter.voting.vote import warm_up, vote; "
         "warm_up(['plurality', 'schulze'], parallel=False, batch=False); "
         "vote('plurality', [([1, 2], [0.9, 0.1]), ([2], [0.5])], fallback_rule='schulze'); "
         "print(sorted(name for name, r in RULES.items() if r.kernel.signatures))")


def test_a_fallback_is_compiled_only_beside_a_rule_that_can_refuse_a_frame():
    from vpr_voter.voting.vote import rules_to_compile

    assert rules_to_compile(["condorcet"], "schulze") == ["condorcet"]  # condorcet decides every frame
    assert rules_to_compile(["kemeny"], "schulze") == ["kemeny", "schulze"]  # kemeny refuses large cycles
    assert rules_to_compile(["borda", "kemeny", "borda"], "schulze") == ["borda", "kemeny", "schulze"]
    assert rules_to_compile(["kemeny"], None) == ["kemeny"] and rules_to_compile(["kemeny"], "") == ["kemeny"]
    assert not [name for name, r in RULES.items() if r.refuses and name != "kemeny"]  # the rule table's refusers
    with pytest.raises(Exception, match="unknown"):
        rules_to_compile(["condorset"], "schulze")


def run_voter(cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", VOTER], capture_output=True, text=True, timeout=900, env=env)
    assert done.returncode == 0, done.stderr
    return done


def cached_functions(cache: Path) -> set[str]:
    """The functions numba's cache folder holds (the names of its index files, module prefix and line cut)."""
    return {path.name.split(".")[1].rsplit("-", 1)[0] for path in cache.rglob("*.nbi")}


@JIT_ONLY
def test_a_process_using_one_rule_and_its_fallback_compiles_no_other_rule(tmp_path):
    """With an empty cache, warming plurality and schulze compiles their two kernels and one loop for
    both, no other rule's kernel (as the one loop over every rule did), and says so in one line; the
    next process loads them and says nothing."""
    cache = tmp_path / "numba"
    done = run_voter(cache)
    assert done.stdout.split("\n")[-2] == "['plurality', 'schulze']", done.stdout
    held = cached_functions(cache)
    kernels = {name: r.kernel.py_func.__name__ for name, r in RULES.items()}
    assert {name for name, kernel in kernels.items() if kernel in held} == {"plurality", "schulze"}, held
    assert f"decide_frames__{decide.loop_name(('plurality', 'schulze'))}" in held
    assert "padded_lengths" not in held  # the batch API's padding check: the live voter never calls it
    notices = [line for line in done.stderr.splitlines() if "compiling" in line]
    assert len(notices) == 1 and "plurality, schulze" in notices[0] and "about" in notices[0], done.stderr

    again = run_voter(cache)
    assert again.stdout.split("\n")[-2] == "[]", again.stdout  # loaded from the cache, nothing compiled
    assert "compiling" not in again.stderr, again.stderr


@JIT_ONLY
def test_the_core_is_cached_in_the_users_cache_folder_when_its_package_folder_is_read_only(tmp_path, monkeypatch):
    """An installed (read-only) package caches the core in $XDG_CACHE_HOME/vpr-ensemble/numba, still
    stamped with every core source (numba's own user-wide cache would stamp the entry's file only)."""
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    writable = caching._CacheLocator.ensure_cache_path

    def read_only_package(self):
        if Path(self.get_cache_path()).name == "__pycache__":
            raise PermissionError(f"read-only: {self.get_cache_path()}")
        writable(self)

    monkeypatch.setattr(caching._CacheLocator, "ensure_cache_path", read_only_package)
    py_func = RULES["borda"].kernel.py_func
    source = py_func.__code__.co_filename
    locator = next(filter(None, (cls.from_function(py_func, source) for cls in caching.CacheImpl._locator_classes)))
    assert Path(locator.get_cache_path()).is_relative_to(tmp_path / "vpr-ensemble" / "numba"), locator.get_cache_path()
    assert locator.get_source_stamp() == compiled.core_stamp()
    assert compiled.user_cache_folder() == tmp_path / "vpr-ensemble" / "numba"


def test_a_loop_is_named_for_its_rules_so_that_each_set_of_rules_has_its_own_cache_entry():
    assert decide.loop_name(("condorcet", "schulze")) == "condorcet__schulze"
    every = tuple(RULES)
    assert decide.loop_name(every) != decide.loop_name(every[::-1]) and len(decide.loop_name(every)) < 40
    drivers = decide.Drivers({name: RULES[name].kernel for name in ("borda", "irv")})
    assert drivers.numbers == {"borda": 0, "irv": 1}
    assert getattr(drivers.serial, "py_func", drivers.serial).__name__ == "decide_frames__borda__irv"


def test_the_core_stamp_is_the_sources_contents_so_a_checkout_that_only_touches_them_keeps_the_cache():
    """A checkout, copy or `git stash` that leaves a core source's contents as they were keeps its cache
    entries (the stamp was modification times: every such touch recompiled the core, a minute)."""
    source = compiled.CORE_SOURCES[0]
    before, stat = compiled.core_stamp.__wrapped__(), source.stat()
    try:
        os.utime(source, ns=(stat.st_atime_ns, stat.st_mtime_ns + 5_000_000_000))
        assert compiled.core_stamp.__wrapped__() == before
    finally:
        os.utime(source, ns=(stat.st_atime_ns, stat.st_mtime_ns))
