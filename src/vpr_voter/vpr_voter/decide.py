"""Deciding frames with a rule: validate each frame, prepare it (`profile.prepare_frame`), apply the
rule's kernel, rank the candidates by (rounded score, tie-break order).

`Drivers(kernels)` compiles the loop over F frames for the given rules' kernels (rule number r is the
r-th of them) twice: serially (the single-frame API and the single-threaded batch) and with `prange`
over the frames (the batch API). numba copies every function a compiled function calls into it, so
a loop over more rules costs more to compile, and each loop compiles the frame preparation and the
ranking again: a process compiles one loop for the rules it uses together (a voter's rule and its
fallback, the evaluator's rules), not one for every registered rule nor one per rule. Each loop is
cached by numba under a name made of its rules' names (`loop_name`).

The loops return (ranking, ranked scores, info): ranking (F, N K) int64 candidate ids best first,
NO_DECISION past the frame's C candidates; the rule's rounded scores beside them (NaN past C);
info (F, INFO) per frame at the column indices below.
"""
from __future__ import annotations

import hashlib
import types
from typing import Callable, Mapping

import numpy as np
from numba import literal_unroll, types as nb

from vpr_msgs_py.ballot import NO_PROBLEM
from vpr_voter.compiled import (inline_kernel, is_cached, kernel as compile_serial, parallel_kernel as compile_parallel,
                                prange)
from vpr_voter.profile import frame_problem, prepare_frame, rounded
from vpr_voter.result import NO_DECISION

WINNER, CONFIDENCE, CANDIDATES, REFUSED, PROBLEM, VOTER = range(6)
INFO = 6
INSERTION_SORT_MAX = 64  # up to this many candidates the ranking sorts by insertion, beyond by merge sort


@inline_kernel
def rank(key, tie):
    """Labels best first: by key descending, equal keys in tie-break order (`tie` ascending, then
    the label). By insertion for up to INSERTION_SORT_MAX candidates (a frame of 8 x 10 ids has
    ~60), with the keys moved beside the labels: here that costs less than one of numba's argsorts,
    and this order needs two; by two stable merge sorts beyond."""
    n = len(key)
    if n > INSERTION_SORT_MAX:
        in_order = np.argsort(tie, kind="mergesort")
        descending = np.empty(n)
        for place in range(n):
            descending[place] = -key[in_order[place]]
        return in_order[np.argsort(descending, kind="mergesort")]
    ranked = np.empty(n, np.int64)
    keys = np.empty(n)
    ties = np.empty(n)
    for c in range(n):  # label c goes after every placed label it does not beat (all are lower labels)
        j = c
        while j > 0 and (key[c] > keys[j - 1] or (key[c] == keys[j - 1] and tie[c] < ties[j - 1])):
            ranked[j], keys[j], ties[j] = ranked[j - 1], keys[j - 1], ties[j - 1]
            j -= 1
        ranked[j], keys[j], ties[j] = c, key[c], tie[c]
    return ranked


def _decide_frame(f, rule, ids, scores, lengths, weights, order, options, ranking, ranked_scores, info):
    """Frame f of the loops' arguments (see `_decide_frames`) by KERNELS[rule]."""
    w = weights[f if weights.shape[0] > 1 else 0]
    info[f, WINNER] = NO_DECISION
    problem, voter = frame_problem(ids[f], scores[f], lengths[f], w)
    if problem != NO_PROBLEM:
        info[f, PROBLEM] = problem
        info[f, VOTER] = voter
        return
    frame, candidate_ids = prepare_frame(ids[f], scores[f], lengths[f], w, order)
    if frame.candidates == 0:
        return
    score = np.empty(0)
    confidence = 0.0
    refused = False
    r = 0
    for kernel in literal_unroll(KERNELS):  # noqa: F821 (bound by `Drivers`)
        if r == rule:
            score, confidence, refused = kernel(frame, options)
        r += 1
    if refused:
        info[f, REFUSED] = 1
        return
    key = np.empty(frame.candidates)
    for c in range(frame.candidates):
        key[c] = rounded(score[c])
    ranked = rank(key, frame.tie)
    for place in range(frame.candidates):
        ranking[f, place] = candidate_ids[ranked[place]]
        ranked_scores[f, place] = key[ranked[place]]
    info[f, WINNER] = ranking[f, 0]
    info[f, CONFIDENCE] = rounded(min(max(confidence, 0.0), 1.0))
    info[f, CANDIDATES] = frame.candidates


def _decide_frames(rule, ids, scores, lengths, weights, order, options):
    """F frames by rule number `rule`: (F, N, K) int64 ids and float64 scores, (F, N) ballot
    lengths, (F, N) or (1, N) weights, the tie-break `order` (`profile.tie_break_order`), the
    rule's options (float64)."""
    frames, voters, k = ids.shape
    width = max(voters * k, 1)
    ranking = np.full((frames, width), NO_DECISION, np.int64)
    ranked_scores = np.full((frames, width), np.nan)
    info = np.zeros((frames, INFO))
    for f in prange(frames):  # (prange's index may be unsigned: one signature for decide_frame)
        decide_frame(np.int64(f), rule, ids, scores, lengths, weights, order, options, ranking, ranked_scores,  # noqa: F821
                     info)
    return ranking, ranked_scores, info


# The one signature the APIs call the loops with (`voting` passes C-contiguous arrays of these types).
SIGNATURE = (nb.int64, nb.int64[:, :, ::1], nb.float64[:, :, ::1], nb.int64[:, ::1], nb.float64[:, ::1], nb.int64,
             nb.float64[::1])


def loop_name(rules: tuple[str, ...]) -> str:
    """The name numba caches the loops for `rules` under: the names joined, or for more than four a digest."""
    if len(rules) <= 4:
        return "__".join(rules)
    return f"{len(rules)}_rules_{hashlib.sha1(','.join(rules).encode()).hexdigest()[:10]}"


class Drivers:
    """The serial and the parallel loop over frames for `kernels` (rule name -> kernel), compiled on first
    use; `numbers[name]` is the rule number the loops take."""

    def __init__(self, kernels: Mapping[str, Callable]):
        self.rules = tuple(kernels)
        self.numbers = {name: number for number, name in enumerate(self.rules)}
        name = loop_name(self.rules)
        one = compile_serial(_bound(_decide_frame, f"decide_frame__{name}", KERNELS=tuple(kernels.values())))
        self.serial = compile_serial(_bound(_decide_frames, f"decide_frames__{name}", decide_frame=one))
        self.parallel = compile_parallel(_bound(_decide_frames, f"decide_frames_in_parallel__{name}", decide_frame=one))

    def cached(self, parallel: bool) -> bool:
        """Whether the loops (the parallel one too when `parallel`) load from numba's cache, not compile."""
        return all(is_cached(loop, SIGNATURE) for loop in (self.serial, self.parallel)[:1 + parallel])


def _bound(template: Callable, name: str, **names) -> Callable:
    """A copy of `template` named `name` whose globals also hold `names` (what numba compiles and
    caches under that name)."""
    function = types.FunctionType(template.__code__, {**template.__globals__, **names}, name)
    function.__qualname__ = name
    function.__doc__ = template.__doc__
    return function
