"""Per-frame decision time of the voting rules: single-frame API, batch API, and pref_voting.

N = 8 voters, K in {1, 5, 10, 20}, random profiles: each voter ranks K distinct ids drawn uniformly
from 111 references (the Corridor map's size), with descending random scores. One core.

    python benchmarks/bench_rules.py [--frames 300] [--rules plurality,borda,...]
"""
from __future__ import annotations

import argparse
import os
import time
from fractions import Fraction

import numpy as np

from vpr_voter.rules import PAPER_RULES, RULES
from vpr_voter.voting import vote, vote_batch

VOTERS = 8
REFERENCES = 111


def random_profiles(frames: int, k: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    ids = np.stack([np.stack([rng.choice(REFERENCES, k, replace=False) for _ in range(VOTERS)]) for _ in range(frames)])
    scores = np.sort(rng.random((frames, VOTERS, k)), axis=2)[:, :, ::-1]
    return ids, scores


def pref_voting_methods():
    from pref_voting.c1_methods import copeland
    from pref_voting.iterative_methods import instant_runoff_for_truncated_linear_orders
    from pref_voting.profiles_with_ties import ProfileWithTies
    from pref_voting.scoring_methods import borda_for_profile_with_ties

    def borda_scores(profile):
        out = {c: Fraction(0) for c in profile.candidates}
        for ranking, count in zip(*profile.rankings_counts):
            for cand, place in ranking.rmap.items():
                out[cand] += count * (len(ranking.rmap) - place + 1)
        return out

    def plurality(prof):
        s = prof.plurality_scores()
        top = max(s.values())
        return [c for c, v in s.items() if v == top]

    def build(frame_ids):
        prof = ProfileWithTies([{int(c): j + 1 for j, c in enumerate(b)} for b in frame_ids])
        prof.use_extended_strict_preference()
        return prof

    return build, {
        "plurality": plurality,
        "borda": lambda prof: borda_for_profile_with_ties(prof, borda_scores=borda_scores),
        "condorcet": copeland,  # the Copeland fallback is our Condorcet rule's cost driver
        "irv": instant_runoff_for_truncated_linear_orders,
    }


def per_frame_us(fn, frames: int, repeat: int = 7) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best / frames * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--rules", default=",".join(PAPER_RULES))
    parser.add_argument("--ks", default="1,5,10,20")
    args = parser.parse_args()
    try:
        build, theirs = pref_voting_methods()
    except ImportError:
        build, theirs = None, {}
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    print(f"N = {VOTERS} voters, ids from {REFERENCES} references, {args.frames} random frames, one core")
    print(f"{'rule':<12} {'K':>3} {'single us':>10} {'batch us':>9} {'batch fps':>10} {'pref_voting us':>15} {'speed-up':>9}")
    for rule in args.rules.split(","):
        for k in map(int, args.ks.split(",")):
            ids, scores = random_profiles(args.frames, k)
            frames = [[(ids[f, i], scores[f, i]) for i in range(VOTERS)] for f in range(args.frames)]
            single = per_frame_us(lambda: [vote(rule, b) for b in frames], args.frames)
            batch = per_frame_us(lambda: vote_batch(rule, ids, scores), args.frames)
            if rule in theirs:
                n = min(args.frames, 100)
                ref = per_frame_us(lambda: [theirs[rule](build(ids[f])) for f in range(n)], n, repeat=1)
                ref_text, ratio = f"{ref:15.1f}", f"{ref / single:8.1f}x"
            else:
                ref_text, ratio = f"{'n/a':>15}", f"{'':>9}"
            print(f"{rule:<12} {k:>3} {single:10.1f} {batch:9.1f} {1e6 / batch:10.0f} {ref_text} {ratio}")
    unused = sorted(set(RULES) - set(args.rules.split(",")))
    if unused:
        print(f"(other rules: --rules {','.join(unused)})")


if __name__ == "__main__":
    main()
