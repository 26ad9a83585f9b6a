"""The voting rules' speed at another commit beside this working tree's, measured in turns.

This VM's speed drifts by up to 2x within minutes (other work shares its cores), so two figures taken
minutes apart do not compare. Here the two versions run alternately, `--rounds` times each, in fresh
processes on the same random frames as bench_rules.py (N = 8 voters, K = 10, ids from 111
references, one core); each figure is the best of its rounds: the single-frame API's median time
per call and the batch API's time per frame (one thread, best of 7 calls over the frames). The
other commit is checked out into a temporary git worktree (removed afterwards) and imported from
there; its kernels compile into that worktree's numba cache before the first round.

    python benchmarks/compare_rules.py [--base HEAD~1] [--rules plurality,borda,...|all] [--rounds 2]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("src/vpr_voter", "src/vpr_msgs_py")


def measure(rules: list[str], frames: int) -> dict[str, tuple[float, float]]:
    """{rule: (single-frame median us, batch us per frame)} for the vpr_voter on sys.path."""
    from bench_rules import VOTERS, best_seconds, one_core, random_profiles, single_frame_median_us
    from vpr_voter.voting.vote import vote_batch, warm_up

    warm_up(rules)
    one_core()
    ids, scores = random_profiles(frames, 10)
    ballots = [[(ids[f, i], scores[f, i]) for i in range(VOTERS)] for f in range(frames)]
    out = {}
    for rule in rules:
        batch = best_seconds(lambda: vote_batch(rule, ids, scores, parallel=False)) / frames
        out[rule] = (single_frame_median_us(rule, ballots), batch * 1e6)
    return out


def run_side(root: Path, rules: list[str], frames: int) -> dict[str, tuple[float, float]]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(root / p) for p in PACKAGES))
    code = (f"import json, sys; sys.path.insert(0, {str(REPO / 'benchmarks')!r}); import compare_rules; "
            f"print(json.dumps(compare_rules.measure({rules!r}, {frames})))")
    done = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="HEAD~1", help="the commit to compare with (default HEAD~1)")
    parser.add_argument("--rules", default="plurality,borda,condorcet,contingent,irv", help="comma-separated, or 'all'")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--frames", type=int, default=300)
    args = parser.parse_args()
    if args.rules == "all":
        sys.path.insert(0, str(REPO / PACKAGES[0]))
        from vpr_voter.voting.rules import RULES

        rules = [r for r in RULES if r != "kemeny"]  # kemeny refuses bench_rules' frames
    else:
        rules = args.rules.split(",")
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", args.base], check=True,
                            capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as folder:
        base = Path(folder) / "base"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-q", str(base), commit], check=True)
        try:
            best: dict[str, dict[str, list[float]]] = {"base": {}, "here": {}}
            for turn in range(args.rounds):
                for side, root in (("base", base), ("here", REPO)):
                    for rule, figures in run_side(root, rules, args.frames).items():
                        kept = best[side].setdefault(rule, [float("inf"), float("inf")])
                        best[side][rule] = [min(a, b) for a, b in zip(kept, figures)]
                print(f"round {turn + 1} of {args.rounds} done", file=sys.stderr)
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base)], check=True)
    print(f"{commit} (base) against this working tree; N = 8, K = 10, ids from 111 references, {args.frames} frames, "
          f"one core, best of {args.rounds} alternating rounds")
    print(f"{'rule':<13} {'single us base':>14} {'here':>7} {'ratio':>6} | {'batch us/frame base':>19} {'here':>7} "
          f"{'ratio':>6} {'fps here':>9}")
    for rule in rules:
        (s0, b0), (s1, b1) = best["base"][rule], best["here"][rule]
        print(f"{rule:<13} {s0:14.1f} {s1:7.1f} {s0 / s1:5.2f}x | {b0:19.2f} {b1:7.2f} {b0 / b1:5.2f}x {1e6 / b1:9,.0f}")


if __name__ == "__main__":
    main()
