"""Per-frame decision time of the voting rules: single-frame API, batch API (one thread and all of
them), pref_voting on the same profiles, and the kernels' first-call compile time.

N = 8 voters, K in {5, 10, 20} (--ks), random profiles: each voter ranks K distinct ids drawn
uniformly from 111 references (the Corridor map's size), with descending random scores. Single
frames and the single-threaded batch run on one core; the parallel batch on every core this
process may use. After warm-up. Kemeny is timed on the frames it accepts (it refuses a frame
with more than 10 candidates in one majority cycle): when it refuses them all, on ids drawn from
10 references instead (the row "kemeny/10").

    python benchmarks/bench_rules.py [--frames 300] [--rules all|plurality,borda,...] [--ks 5,10,20]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from fractions import Fraction

import numpy as np

from vpr_voter.voting.rules import PAPER_RULES, RULES
from vpr_voter.voting.vote import vote, vote_batch, warm_up

VOTERS = 8
REFERENCES = 111


def random_profiles(frames: int, k: int, seed: int = 0, references: int = REFERENCES) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    k = min(k, references)
    ids = np.stack([np.stack([rng.choice(references, k, replace=False) for _ in range(VOTERS)]) for _ in range(frames)])
    scores = np.ascontiguousarray(np.sort(rng.random((frames, VOTERS, k)), axis=2)[:, :, ::-1])
    return ids, scores


def pref_voting_methods():
    """pref_voting's version of each rule it has for truncated ballots: name -> method(profile)."""
    from pref_voting.c1_methods import copeland
    from pref_voting.iterative_methods import instant_runoff_for_truncated_linear_orders
    from pref_voting.margin_based_methods import beat_path, ranked_pairs_tb
    from pref_voting.other_methods import bucklin_for_truncated_linear_orders
    from pref_voting.scoring_methods import borda_for_profile_with_ties

    def scoring(points):
        def scores(profile):
            out = {c: Fraction(0) for c in profile.candidates}
            for ranking, count in zip(*profile.rankings_counts):
                for cand, place in ranking.rmap.items():
                    out[cand] += count * points(place - 1, len(ranking.rmap))
            return out
        return lambda prof: borda_for_profile_with_ties(prof, borda_scores=scores)

    def plurality(prof):
        s = prof.plurality_scores()
        top = max(s.values())
        return [c for c, v in s.items() if v == top]

    return {
        "plurality": plurality,
        "borda": scoring(lambda j, k: k - j),
        "dowdall": scoring(lambda j, k: Fraction(1, j + 1)),
        "approval": scoring(lambda j, k: int(j < 3)),
        "rrf": scoring(lambda j, k: Fraction(1, 60 + j + 1)),
        "condorcet": copeland,  # the Copeland fallback is our Condorcet rule's cost driver
        "copeland": copeland,
        "schulze": beat_path,
        "ranked_pairs": ranked_pairs_tb,
        "bucklin": bucklin_for_truncated_linear_orders,
        "irv": instant_runoff_for_truncated_linear_orders,
    }


def pref_voting_profile(frame_ids):
    from pref_voting.profiles_with_ties import ProfileWithTies

    prof = ProfileWithTies([{int(c): j + 1 for j, c in enumerate(b)} for b in frame_ids])
    prof.use_extended_strict_preference()
    return prof


def one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def every_core(cores: set[int]) -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cores)


def best_seconds(fn, repeat: int = 7) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def single_frame_median_us(rule: str, frames: list) -> float:
    """The single-frame API's median microseconds per call over the frames' ballots (three passes,
    after one call)."""
    vote(rule, frames[0])
    times = []
    for _ in range(3):
        for ballots in frames:
            start = time.perf_counter()
            vote(rule, ballots)
            times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e6


def compile_seconds(rules: list[str]) -> tuple[float, float]:
    """warm_up(rules) in a fresh process with an empty numba cache (cold), then again (warm)."""
    code = ("import sys, time; start = time.perf_counter(); from vpr_voter.voting.vote import warm_up; "
            f"warm_up({rules!r}); print(time.perf_counter() - start)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        cold, warm = (float(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                           text=True).stdout) for _ in range(2))
    return cold, warm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--rules", default=",".join(PAPER_RULES), help="comma-separated, or 'all'")
    parser.add_argument("--ks", default="5,10,20")
    parser.add_argument("--no-compile", action="store_true", help="skip the cold/warm compile measurement")
    args = parser.parse_args()
    rules = list(RULES) if args.rules == "all" else args.rules.split(",")
    try:
        theirs = pref_voting_methods()
    except ImportError:
        theirs = {}
    cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
    import numba

    if not args.no_compile:
        cold, warm = compile_seconds(list(RULES))
        print(f"first call of every rule's kernel (warm_up of all {len(RULES)} rules, fresh process): "
              f"{cold:.1f} s with an empty numba cache, {warm:.2f} s from the cache")
    warm_up(rules)
    print(f"N = {VOTERS} voters, ids from {REFERENCES} references, {args.frames} random frames; "
          f"single frames and the serial batch on one core, the parallel batch on {len(cores)} cores "
          f"({numba.get_num_threads()} numba threads); load average {os.getloadavg()[0]:.2f}")
    print(f"{'rule':<12} {'K':>3} {'C':>4} {'single p50 us':>13} {'batch fps':>10} {'parallel fps':>12} "
          f"{'speed-up':>8} {'pref_voting us':>14} {'ratio':>8}")
    for rule in rules:
        for k in map(int, args.ks.split(",")):
            ids, scores = random_profiles(args.frames, k)
            label = rule
            if rule == "kemeny":  # timed on the frames it accepts
                keep = ~vote_batch(rule, ids, scores).refused
                if not keep.any():
                    print(f"{rule:<12} {k:>3}  refuses every frame (more than 10 candidates in one majority cycle)")
                    ids, scores = random_profiles(args.frames, k, references=10)  # C <= 10: accepted
                    keep, label = ~vote_batch(rule, ids, scores).refused, "kemeny/10"
                ids, scores = ids[keep], scores[keep]
            frames = [[(ids[f, i], scores[f, i]) for i in range(VOTERS)] for f in range(len(ids))]
            candidates = np.mean([len(np.unique(ids[f])) for f in range(len(ids))])
            one_core()
            single = single_frame_median_us(rule, frames)
            serial = len(ids) / best_seconds(lambda: vote_batch(rule, ids, scores, parallel=False))
            every_core(cores)
            parallel = len(ids) / best_seconds(lambda: vote_batch(rule, ids, scores))
            if rule in theirs:
                n = min(len(ids), 20)
                one_core()
                ref = best_seconds(lambda: [theirs[rule](pref_voting_profile(ids[f])) for f in range(n)], repeat=1) / n * 1e6
                every_core(cores)
                ref_text, ratio = f"{ref:14.0f}", f"{ref / single:7.0f}x"
            else:
                ref_text, ratio = f"{'n/a':>14}", f"{'':>8}"
            print(f"{label:<12} {k:>3} {candidates:4.0f} {single:13.1f} {serial:10,.0f} {parallel:12,.0f} "
                  f"{parallel / serial:7.2f}x {ref_text} {ratio}")
    unused = sorted(set(RULES) - set(rules))
    if unused:
        print(f"(other rules: --rules {','.join(unused)}, or --rules all)")


if __name__ == "__main__":
    main()
