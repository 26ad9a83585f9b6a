"""What a process compiles for the voter's rule and fallback (issue 24, start-up in under 10 s): no numba generic
sort (their recursive implementations are seconds of typing each) and the frame's code once, inside the serial loop;
and the core's one sort (`profile.rank`, `profile.ascending`) orders exactly as numpy's stable sorts do."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from vpr_voter.voting.profile import ascending, rank

JIT_ONLY = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1",
                              reason="with NUMBA_DISABLE_JIT=1 nothing compiles")

# In a fresh process with an empty cache: the module and qualified name of each function numba compiles (its
# "numba:compile" events) while the live voter warms condorcet and its fallback schulze.
COMPILED = ("import json; from numba.core import event; names = []\n"
            "class Seen(event.Listener):\n"
            "    def on_start(self, ev):\n"
            "        f = ev.data['dispatcher'].py_func; names.append([f.__module__, f.__qualname__])\n"
            "    def on_end(self, ev): pass\n"
            "event.register('numba:compile', Seen())\n"
            "from vpr_voter.voting.vote import warm_up; warm_up(['condorcet', 'schulze'], parallel=False)\n"
            "print(json.dumps(names))")


@JIT_ONLY
@pytest.mark.extended  # a cold compile in a fresh process: about 16 s
def test_the_voters_loop_compiles_no_generic_sort_and_the_frame_once(tmp_path):
    """Before: numba's np.sort (ballot_problem) and argsort(kind="mergesort") (relabel, rank) compiled, about 5 s
    of the voter's start, and the frame's code compiled twice (decide_frame, then again linked into the loop)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    done = subprocess.run([sys.executable, "-c", COMPILED], capture_output=True, text=True, timeout=900, env=env)
    assert done.returncode == 0, done.stderr
    compiled = json.loads(done.stdout.splitlines()[-1])
    names = [name for _, name in compiled]
    assert "decide_frames__condorcet__schulze" in names, names
    sorts = [name for name in names if "sort" in name]
    assert not sorts, f"numba's generic sorts compiled: {sorts}"
    assert not [name for name in names if name.startswith("decide_frame__")], names  # the frame: inside the loop
    core = [name for module, name in compiled if module.startswith(("vpr_voter", "vpr_msgs_py"))]
    assert len(core) == len(set(core)), sorted(n for n in core if core.count(n) > 1)  # one signature each


@pytest.mark.parametrize("n", [0, 1, 2, 5, 63, 64, 65, 100, 257, 1000])
def test_rank_orders_by_key_descending_then_tie_then_label_as_two_stable_sorts_do(n):
    """Both of rank's branches (insertion up to INSERTION_SORT_MAX, merge beyond) against numpy's stable sorts,
    with many equal keys and ties."""
    rng = np.random.default_rng(n)
    for pool in (2, 7, n + 1):
        key = rng.integers(0, pool, n).astype(np.float64) / 4
        tie = rng.integers(0, 3, n).astype(np.float64)
        by_tie = np.argsort(tie, kind="stable")
        expected = by_tie[np.argsort(-key[by_tie], kind="stable")]
        assert rank(key, tie).tolist() == expected.tolist(), (n, pool)


@pytest.mark.parametrize("n", [0, 1, 33, 64, 65, 500])
def test_ascending_is_numpys_stable_argsort_for_integers_and_floats(n):
    rng = np.random.default_rng(n + 1)
    ints = rng.integers(0, 2**32, n) // rng.integers(1, 2**31, 1)  # few distinct values, or many
    floats = np.round(rng.normal(size=n), 1)
    for values in (ints, floats, -floats):
        assert ascending(values).tolist() == np.argsort(values, kind="stable").tolist()
