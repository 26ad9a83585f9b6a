"""Deciding frames with a rule: validate each frame, prepare it (`profile.prepare_frame`), apply the
rule's kernel, rank the candidates by (rounded score, tie-break order).

`Drivers(kernels)` compiles the loop over F frames for the given rules' kernels (rule number r is the
r-th of them): serially (the single-frame API and the single-threaded batch), and with `prange` over
the frames, each by the serial loop on that frame alone (the batch API). numba copies every function a
compiled function calls into it and optimises the copy again, so a loop over more rules costs more to
compile: a process compiles one loop for the rules it uses together (a voter's rule and its fallback,
the evaluator's rules), not one for every registered rule nor one per rule. The frame's validation,
preparation and ranking are compiled into the serial loop itself (`inline_kernel`), once; the parallel
loop calls it. Each loop is cached by numba under a name made of its rules' names (`loop_name`).

The loops return (ranking, ranked scores, info): ranking (F, N K) int64 candidate ids best first,
NO_DECISION past the frame's C candidates; the rule's rounded scores beside them (NaN past C);
info (F, INFO) per frame at the column indices below.
"""
from __future__ import annotations

import hashlib
import types
from typing import Callable, Mapping

import numpy as np
from numba import types as nb

from vpr_msgs_py.ballot import NO_PROBLEM
from vpr_voter.voting.compiled import (inline_kernel, is_cached, kernel as compile_serial, parallel_kernel as compile_parallel,
                                prange)
from vpr_voter.voting.profile import frame_problem, prepare_frame, rank, rounded
from vpr_voter.voting.result import NO_DECISION

WINNER, CONFIDENCE, CANDIDATES, REFUSED, PROBLEM, VOTER = range(6)
INFO = 6
CHUNK = 16  # frames per block of the parallel loop


def _apply_first(rule, frame, options):
    """Rule number `rule` of KERNEL (number 0) and the kernels of REST (numbers 1, 2, ...) on `frame`."""
    if rule == 0:
        return KERNEL(frame, options)  # noqa: F821 (bound by `_dispatch`)
    return REST(rule - 1, frame, options)  # noqa: F821


def _apply_last(rule, frame, options):
    """KERNEL (the last rule) on `frame`."""
    return KERNEL(frame, options)  # noqa: F821 (bound by `_dispatch`)


def _dispatch(kernels: tuple[Callable, ...], name: str) -> Callable:
    """`apply_rule(rule, frame, options)`: kernels[rule] on `frame`, as a chain of `if rule == r` compiled into the
    caller (numba's literal_unroll over the kernels would type the whole caller once per kernel)."""
    if len(kernels) == 1:
        return inline_kernel(_bound(_apply_last, f"apply_rule__{name}__0", KERNEL=kernels[0]))
    rest = _dispatch(kernels[1:], name)
    return inline_kernel(_bound(_apply_first, f"apply_rule__{name}__{len(kernels) - 1}", KERNEL=kernels[0], REST=rest))


def _decide_frames(rule, ids, scores, lengths, weights, order, options):
    """F frames by rule number `rule` (of the kernels `apply_rule` dispatches to): (F, N, K) int64 ids and float64
    scores, (F, N) ballot lengths, (F, N) or (1, N) weights, the tie-break `order` (`profile.tie_break_order`), the
    rule's options (float64). Each frame is validated, prepared, decided and ranked."""
    frames, voters, k = ids.shape
    width = max(voters * k, 1)
    ranking = np.full((frames, width), NO_DECISION, np.int64)
    ranked_scores = np.empty((frames, width))
    info = np.zeros((frames, INFO))
    for f in range(frames):
        for c in range(width):
            ranked_scores[f, c] = np.nan
        w = weights[f if weights.shape[0] > 1 else 0]
        info[f, WINNER] = NO_DECISION
        problem, voter = frame_problem(ids[f], scores[f], lengths[f], w)
        if problem != NO_PROBLEM:
            info[f, PROBLEM] = problem
            info[f, VOTER] = voter
            continue
        frame, candidate_ids = prepare_frame(ids[f], scores[f], lengths[f], w, order)
        if frame.candidates == 0:
            continue
        score, confidence, refused = apply_rule(rule, frame, options)  # noqa: F821 (bound by `Drivers`)
        if refused:
            info[f, REFUSED] = 1
            continue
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
    return ranking, ranked_scores, info


def _decide_frames_in_parallel(rule, ids, scores, lengths, weights, order, options):
    """`_decide_frames` over the frames in parallel: blocks of CHUNK frames, each by the serial loop
    (`decide_frames`) on that block alone."""
    frames, voters, k = ids.shape
    width = max(voters * k, 1)
    ranking = np.empty((frames, width), np.int64)
    ranked_scores = np.empty((frames, width))
    info = np.empty((frames, INFO))
    for block in prange((frames + CHUNK - 1) // CHUNK):
        low = np.int64(block) * CHUNK  # (prange's index may be unsigned: int64 slices keep the serial signature)
        high = min(low + CHUNK, frames)
        w = weights[low:high] if weights.shape[0] > 1 else weights
        r, s, i = decide_frames(rule, ids[low:high], scores[low:high], lengths[low:high], w,  # noqa: F821
                                order, options)
        for f in range(high - low):  # (loops: a row assignment would compile numba's shape checks and their messages)
            for c in range(width):
                ranking[low + f, c] = r[f, c]
                ranked_scores[low + f, c] = s[f, c]
            for c in range(INFO):
                info[low + f, c] = i[f, c]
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
        apply_rule = _dispatch(tuple(kernels.values()), name)
        self.serial = compile_serial(_bound(_decide_frames, f"decide_frames__{name}", apply_rule=apply_rule))
        self.parallel = compile_parallel(_bound(_decide_frames_in_parallel, f"decide_frames_in_parallel__{name}",
                                                decide_frames=self.serial))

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
