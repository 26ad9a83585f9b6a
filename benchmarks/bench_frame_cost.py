"""Where one frame's decision time goes: the single-frame API's Python work, numba's dispatch, and
each compiled step of the loop over frames (`decide._decide_frame`), measured apart.

The compiled steps are timed in loops over the same random frames as bench_rules.py (N = 8
voters, K = 10, ids from 111 references), one core, best of --repeat runs:
  validation   `profile.frame_problem` (every ballot checked, `vpr_msgs_py.ballot.ballot_problem`)
  preparation  `profile.prepare_frame`: relabelling, normalised scores, the tie-break key and order
  rule         the rule's kernel on the prepared frame
  ranking      the scores rounded and every candidate ranked (`decide.rank`)
The steps without the rule are what every rule pays: their sum bounds the batch API's frames per
second from above, whatever the rule. The single-frame API adds its Python work around the loop:
`_frame_arrays` (the ballots as arrays), the call into the compiled loop, and the result.

    python benchmarks/bench_frame_cost.py [--rules plurality,borda,condorcet,contingent,irv] [--k 10]
"""
from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np

from bench_rules import VOTERS, one_core, random_profiles
from vpr_voter.voting.decide import rank
from vpr_voter.voting.profile import BY_TOTAL, frame_problem, prepare_frame, rounded
from vpr_voter.voting.rules import DRIVERS, PAPER_RULES, RULE_NUMBERS, RULES
from vpr_voter.voting.vote import _frame_arrays, _weight_rows, vote, warm_up

VALIDATION, PREPARATION, RULE, RANKING = range(4)


def steps_loop(kernel):
    """A compiled loop over frames that runs the steps up to `last` (with `kernel` as the rule)."""

    @numba.njit
    def run(ids, scores, lengths, weights, options, last):
        total = 0.0
        for f in range(ids.shape[0]):
            problem, _ = frame_problem(ids[f], scores[f], lengths[f], weights)
            total += problem
            if last >= PREPARATION:
                frame, candidate_ids = prepare_frame(ids[f], scores[f], lengths[f], weights, BY_TOTAL)
                score = np.zeros(frame.candidates)
                if last >= RULE:
                    score, confidence, refused = kernel(frame, options)
                    total += confidence
                if last >= RANKING:
                    key = np.empty(frame.candidates)
                    for c in range(frame.candidates):
                        key[c] = rounded(score[c])
                    total += candidate_ids[rank(key, frame.tie)[0]]
        return total

    return run


@numba.njit
def _no_op(rule, ids, scores, lengths, weights, order, options):
    return 0


def best_per_frame(fn, frames: int, repeat: int) -> float:
    """Microseconds per frame, best of `repeat` calls of fn() over `frames` frames."""
    fn()
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best / frames * 1e6


def median_per_call(fn, items, rounds: int = 3) -> float:
    """Median microseconds of fn(item) over the items, `rounds` times."""
    fn(items[0])
    times = []
    for _ in range(rounds):
        for item in items:
            start = time.perf_counter()
            fn(item)
            times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rules", default=",".join(PAPER_RULES))
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    rules = args.rules.split(",")
    warm_up(rules)
    one_core()
    ids, scores = random_profiles(args.frames, args.k)
    lengths = np.full((args.frames, VOTERS), args.k, np.int64)
    weights = np.ones(VOTERS)
    ballots = [[(ids[f, i], scores[f, i]) for i in range(VOTERS)] for f in range(args.frames)]
    arrays = [_frame_arrays(b) for b in ballots]
    unit = _weight_rows(None, VOTERS, 1)
    candidates = np.mean([len(np.unique(ids[f])) for f in range(args.frames)])
    print(f"N = {VOTERS}, K = {args.k}, ids from 111 references ({candidates:.0f} candidates a frame), "
          f"{args.frames} frames, one core; load average {os.getloadavg()[0]:.2f}")

    print("\ncompiled steps, us per frame (best of {})".format(args.repeat))
    print(f"{'rule':<12} {'validation':>10} {'preparation':>11} {'rule':>8} {'ranking':>8} {'sum':>7} "
          f"{'without rule':>12} {'fps bound':>10}")
    for name in rules:
        run = steps_loop(RULES[name].kernel)
        options = RULES[name].default_options
        cumulative = [best_per_frame(lambda: run(ids, scores, lengths, weights, options, last), args.frames, args.repeat)
                      for last in (VALIDATION, PREPARATION, RULE, RANKING)]
        steps = np.diff([0.0] + cumulative)
        without_rule = cumulative[-1] - steps[RULE]
        print(f"{name:<12} {steps[0]:10.2f} {steps[1]:11.2f} {steps[2]:8.2f} {steps[3]:8.2f} {cumulative[-1]:7.2f} "
              f"{without_rule:12.2f} {1e6 / without_rule:10,.0f}")

    print("\nthe single-frame API, median us per call")
    print(f"{'rule':<12} {'vote()':>8} {'_frame_arrays':>13} {'dispatch':>9} {'loop (1 frame)':>14} {'result':>7}")
    dispatch = median_per_call(lambda a: _no_op(0, a[0], a[1], a[2], unit, BY_TOTAL, RULES[rules[0]].default_options),
                               arrays)
    for name in rules:
        number, options = RULE_NUMBERS[name], RULES[name].default_options
        outputs = [DRIVERS.serial(number, a[0], a[1], a[2], unit, BY_TOTAL, options) for a in arrays[:1]]
        total = median_per_call(lambda b: vote(name, b), ballots)
        convert = median_per_call(_frame_arrays, ballots)
        loop = median_per_call(lambda a: DRIVERS.serial(number, a[0], a[1], a[2], unit, BY_TOTAL, options), arrays)
        result = median_per_call(lambda out: out[2][0].tolist(), outputs)
        print(f"{name:<12} {total:8.1f} {convert:13.1f} {dispatch:9.1f} {loop:14.1f} {result:7.1f}")
    print("\n(loop: the compiled loop called on one frame, its dispatch included; vote() also looks up the "
          "rule, its options and the tie-break chain, and builds the VoteResult)")


if __name__ == "__main__":
    main()
