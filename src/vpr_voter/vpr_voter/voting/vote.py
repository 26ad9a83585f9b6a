"""The two voting APIs, with identical answers: `vote` for one frame (the live voter) and
`vote_batch` for F frames held as (F, N, K) arrays (the evaluator). Both run the rule's one compiled
kernel (`rules`) through the same loop (`decide`): `vote` on one frame, `vote_batch` on F frames
in parallel. Each rule is decided by the loop compiled for the rules `warm_up` was given together (a
voter's rule and its fallback), else by a loop of its own: a process compiles the kernels of the rules
it uses only. `warm_up` compiles (or loads from numba's cache) them before the first frame, saying so
in one line when they compile.

    >>> vote("borda", [([3, 1], [0.9, 0.2]), ([1, 3], [0.8, 0.1])]).winner
    1

Ties are broken by the chain `tie_break`: the rule's own score decides first, then each key in turn:
"total" (the weighted sum of the voters' min-max normalised scores), "id" (the lowest id). The
default is "total,id"; "id" alone compares with other implementations' lowest-id convention.
Scores and confidences are reported rounded to 1e-9, the precision at which rules compare them.

A rule may refuse a frame (kemeny beyond its exact bound; `rules.RULES[name].refuses`): that frame
is decided by `fallback_rule` when given, else gets winner -1 (NO_DECISION), confidence 0 and an
empty ranking; `VoteResult.refused_rule` and `BatchResult.refused` say so. Bad input raises
`VotingInputError` (a ValueError) naming the voter and the problem.
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from vpr_msgs_py.ballot import validate_ballot
from vpr_msgs_py.errors import VotingInputError
from vpr_voter.voting.compiled import compile_notice, say as on_stderr
from vpr_voter.voting.decide import CANDIDATES, CONFIDENCE, PROBLEM, REFUSED, VOTER, WINNER, Drivers
from vpr_voter.voting.profile import (PAD, WEIGHT_NAN, WEIGHT_NEGATIVE, check_weight_count, padded_lengths, tie_break_order,
                               weight_problem_message)
from vpr_voter.voting.result import NO_DECISION, BatchResult, VoteResult
from vpr_voter.voting.rules import RULES, get_rule

Ballots = Sequence[tuple[Sequence[int], Sequence[float]]]

DEFAULT_FALLBACK_RULE = "schulze"  # decides the frames a rule refuses, live (the voter) and offline (vpr-evaluate)
_NO_IDS = np.zeros(0, np.int64)
_NO_SCORES = np.zeros(0)
_unit_weights: dict[int, np.ndarray] = {}  # (1, N) ones, by N
_full_lengths: dict[tuple[int, int], np.ndarray] = {}  # (1, N) lengths K of full ballots, by (N, K)
_loops: dict[str, Drivers] = {}  # rule name -> the loops that decide it in this process
# What compiling costs with an empty cache, for `warm_up`'s notice (benchmarks/bench_startup.py measures it):
# the first loop of a process (the frame preparation and ranking included), each further rule, the parallel loop.
COMPILE_S = {"first": 9.0, "rule": 2.0, "parallel": 7.0}


def decide_together(rules: Iterable[str], drivers: Drivers | None = None) -> None:
    """From now on in this process, the `rules` not decided yet (by a call or an earlier `decide_together`)
    are decided by one loop (`drivers`, by default a new one for them; compiled on first use)."""
    new = [name for name in dict.fromkeys(rules) if name not in _loops and get_rule(name)]
    if new:
        _loops.update(dict.fromkeys(new, drivers or Drivers({name: RULES[name].kernel for name in new})))


def _drivers(rule: str) -> Drivers:
    """The loops deciding `rule`: those `warm_up` compiled it in, else its own (compiled on first use)."""
    if rule not in _loops:
        _loops[rule] = Drivers({rule: RULES[rule].kernel})
    return _loops[rule]


def vote(
    rule: str,
    ballots: Ballots,
    weights: Sequence[float] | None = None,
    tie_break: str | Sequence[str] | None = None,
    fallback_rule: str | None = None,
    **options: Any,
) -> VoteResult:
    """One frame: `ballots` is a sequence of (ids best first, scores) pairs, one per voter."""
    spec = get_rule(rule)
    values = spec.option_values(options)
    order = tie_break_order(tie_break)
    if fallback_rule is not None:
        get_rule(fallback_rule)
    ids, scores, lengths = _frame_arrays(ballots)
    w = _weight_rows(weights, len(ballots), 1)
    drivers = _drivers(rule)
    ranking, ranked, info = drivers.serial(drivers.numbers[rule], ids, scores, lengths, w, order, values)
    winner, confidence, candidates, refused, problem, _ = info[0].tolist()
    if problem:
        _raise_problem(info, ids, scores, lengths, w, batch=False)
    if refused:
        if fallback_rule:
            decided = vote(fallback_rule, ballots, weights, tie_break)
            if not decided.refused_rule:
                return replace(decided, refused_rule=rule)
        return VoteResult(rule, NO_DECISION, 0.0, _NO_IDS, _NO_SCORES, rule)
    c = int(candidates)
    return VoteResult(rule, int(winner), confidence, ranking[0, :c], ranked[0, :c])


def vote_batch(
    rule: str,
    ids: np.ndarray,
    scores: np.ndarray,
    weights: Sequence[float] | np.ndarray | None = None,
    tie_break: str | Sequence[str] | None = None,
    fallback_rule: str | None = None,
    *,
    parallel: bool = True,
    **options: Any,
) -> BatchResult:
    """F frames: `ids` and `scores` of shape (F, N, K), id -1 padding a short or missing ballot;
    `weights` (N,) or (F, N). `parallel=False` decides the frames on this thread only."""
    spec = get_rule(rule)
    values = spec.option_values(options)
    order = tie_break_order(tie_break)
    if fallback_rule is not None:
        get_rule(fallback_rule)
    ids = np.asarray(ids)
    scores = np.asarray(scores, dtype=np.float64)
    if ids.ndim != 3:
        raise VotingInputError(f"ids must have shape (frames, voters, K), got shape {ids.shape}")
    if ids.shape != scores.shape:
        raise VotingInputError(f"ids {ids.shape} and scores {scores.shape} must have the same shape")
    frames, voters, k = ids.shape
    if voters == 0:
        raise VotingInputError("no ballots: a vote needs at least one voter")
    if ids.size and ids.dtype.kind not in "iu":
        raise VotingInputError(f"ids must be integers, got {ids.dtype}")
    if k == 0:  # every ballot empty: keep one padding slot so that arrays have a ballot axis
        ids, scores = np.full((frames, voters, 1), PAD), np.zeros((frames, voters, 1))
    ids, scores = _compiled_array(ids, np.int64), _compiled_array(scores, np.float64)
    lengths, bad_frame, bad_voter = padded_lengths(ids)
    if bad_frame >= 0:
        raise VotingInputError(f"id -1 pads the end of a ballot only; the ballot of voter {bad_voter} in frame "
                               f"{bad_frame} has an id after its padding: {ids[bad_frame, bad_voter].tolist()}")
    w = _weight_rows(weights, voters, frames)
    drivers = _drivers(rule)
    run = drivers.parallel if parallel else drivers.serial
    ranking, ranked, info = run(drivers.numbers[rule], ids, scores, lengths, w, order, values)
    if info[:, PROBLEM].any():
        _raise_problem(info, ids, scores, lengths, w, batch=True)
    width = max(int(info[:, CANDIDATES].max(initial=0)), 1)
    result = BatchResult(rule, info[:, WINNER].astype(np.int64), info[:, CONFIDENCE].copy(),
                         ranking[:, :width].copy(), ranked[:, :width].copy(), info[:, REFUSED] > 0,
                         fallback_rule or "")
    if fallback_rule and result.refused.any():
        result = _decide_refused(result, ids, scores, w, tie_break, parallel)
    return result


def rules_to_compile(rules: Iterable[str], fallback_rule: str | None = None) -> list[str]:
    """The rules a process deciding by `rules` runs: those, and `fallback_rule` only when one of them can
    refuse a frame (its `refuses`; most rules decide every frame, so their fallback never runs). What the
    voter and vpr-evaluate give `warm_up`, and what `make bootstrap` warms for their defaults."""
    rules = list(dict.fromkeys(rules))
    if fallback_rule and any(get_rule(name).refuses for name in rules):
        rules = list(dict.fromkeys([*rules, fallback_rule]))
    return rules


def warm_up(rules: Iterable[str], parallel: bool = True, say: Callable[[str], None] = on_stderr,
            batch: bool = True) -> dict[str, float]:
    """Compile (or load from numba's cache) the kernels of `rules` for both APIs, so that the first
    frame does not pay for it; the seconds each rule took. The rules not yet compiled in this process
    get one loop together (`decide`), which decides them from now on. `parallel=False` leaves out the
    batch API's loop over every core (a third of the first compile), `batch=False` the batch API
    altogether (its padding check too): the live voter, deciding one frame at a time, runs neither.
    When anything compiles, `say` gets one line saying so first."""
    rules = list(dict.fromkeys(rules))
    for name in rules:
        get_rule(name)
    decide_together(rules)
    loops = list({id(_loops[name]): _loops[name] for name in rules}.values())
    if not all(d.cached(parallel and batch) for d in loops):
        cost = COMPILE_S["first"] + COMPILE_S["rule"] * (len(rules) - 1) + COMPILE_S["parallel"] * (parallel and batch)
        say(compile_notice(f"the voting kernels for {', '.join(rules)}", cost))
    ids, scores = np.array([[[0, 1], [1, PAD]]]), np.array([[[1.0, 0.5], [0.7, 0.0]]])
    ballots = [(ids[0, 0], scores[0, 0]), (ids[0, 1, :1], scores[0, 1, :1])]
    seconds = {}
    for name in rules:
        start = time.perf_counter()
        vote(name, ballots)
        if batch:
            vote_batch(name, ids, scores, parallel=False)
        if batch and parallel:
            vote_batch(name, ids, scores)
        seconds[name] = time.perf_counter() - start
    return seconds


def _decide_refused(result: BatchResult, ids: np.ndarray, scores: np.ndarray, weights: np.ndarray,
                    tie_break: str | Sequence[str] | None, parallel: bool) -> BatchResult:
    """`result` with the frames its rule refused decided by its fallback rule."""
    refused = np.flatnonzero(result.refused)
    fallback = vote_batch(result.fallback_rule, ids[refused], scores[refused],
                          weights if len(weights) == 1 else weights[refused], tie_break, parallel=parallel)
    width = max(result.ranking.shape[1], fallback.ranking.shape[1])
    ranking = np.full((len(result), width), NO_DECISION, np.int64)
    ranked = np.full((len(result), width), np.nan)
    ranking[:, :result.ranking.shape[1]] = result.ranking
    ranked[:, :result.scores.shape[1]] = result.scores
    ranking[refused] = NO_DECISION
    ranking[refused, :fallback.ranking.shape[1]] = fallback.ranking
    ranked[refused] = np.nan
    ranked[refused, :fallback.scores.shape[1]] = fallback.scores
    winners, confidence = result.winners.copy(), result.confidence.copy()
    winners[refused], confidence[refused] = fallback.winners, fallback.confidence
    return replace(result, winners=winners, confidence=confidence, ranking=ranking, scores=ranked)


def _compiled_array(a: np.ndarray, dtype: type) -> np.ndarray:
    """`a` as a writable C-contiguous array of `dtype`: the one array type each kernel is compiled for."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def _frame_arrays(ballots: Ballots) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One frame's ballots as (1, N, K) ids and scores (PAD past a ballot's end) and (1, N) lengths."""
    voters = len(ballots)
    if voters == 0:
        raise VotingInputError("no ballots: a vote needs at least one ballot")
    try:
        ids = np.array([b[0] for b in ballots])
        scores = np.array([b[1] for b in ballots], dtype=np.float64)
    except ValueError:  # ballots of different lengths
        ids = scores = None
    if ids is not None and ids.ndim == 2 and ids.shape == scores.shape and ids.shape[1] and ids.dtype.kind in "iu":
        key = ids.shape  # every ballot full, the common frame
        if key not in _full_lengths:
            _full_lengths[key] = np.full((1, voters), ids.shape[1], np.int64)
        return ids.astype(np.int64, copy=False)[None], scores[None], _full_lengths[key]
    lengths = [len(b[0]) for b in ballots]
    if lengths != [len(b[1]) for b in ballots]:
        _raise_ballot_problem(ballots)
    k = max(max(lengths), 1)
    ids = np.full((voters, k), PAD, np.int64)
    scores = np.zeros((voters, k))
    for i, n in enumerate(lengths):
        if n:
            row = np.asarray(ballots[i][0])
            if row.dtype.kind not in "iu":
                _raise_ballot_problem(ballots)
            ids[i, :n] = row
            scores[i, :n] = ballots[i][1]
    return ids[None], scores[None], np.array([lengths], dtype=np.int64)


def _weight_rows(weights: Sequence[float] | np.ndarray | None, voters: int, frames: int) -> np.ndarray:
    """Weights as (1, N) or (F, N) float64 (values are checked per frame by the kernels)."""
    if weights is None:
        if voters not in _unit_weights:
            _unit_weights[voters] = np.ones((1, voters))
        return _unit_weights[voters]
    w = np.asarray(weights, dtype=np.float64)
    check_weight_count(w, voters)
    if w.ndim == 1:
        return _compiled_array(w.reshape(1, voters), np.float64)
    if w.ndim == 2 and w.shape[0] in (1, frames):
        return _compiled_array(w, np.float64)
    raise VotingInputError(f"weights must have shape (voters,) or (frames, voters) = (, {voters}) or ({frames}, {voters}), "
                           f"got {w.shape}")


def _raise_ballot_problem(ballots: Ballots) -> None:
    """Raise the problem of the first bad ballot, worded by `validate_ballot`."""
    for i, (ids, scores) in enumerate(ballots):
        validate_ballot("", ids, scores, voter=f"voter {i}")
    raise VotingInputError("ballots must be (ids, scores) pairs of integer ids and their scores")


def _raise_problem(info: np.ndarray, ids: np.ndarray, scores: np.ndarray, lengths: np.ndarray, weights: np.ndarray,
                   batch: bool) -> None:
    """Raise the problem the kernels found in the first bad frame."""
    f = int(np.flatnonzero(info[:, PROBLEM])[0])
    problem, voter = int(info[f, PROBLEM]), int(info[f, VOTER])
    if problem in (WEIGHT_NAN, WEIGHT_NEGATIVE):
        raise VotingInputError(weight_problem_message(problem, weights[f if len(weights) > 1 else 0]))
    n = lengths[f, voter]
    validate_ballot("", ids[f, voter, :n], scores[f, voter, :n], voter=f"voter {voter}" + (f" in frame {f}" if batch else ""))
    raise VotingInputError(f"the ballot of voter {voter} in frame {f} is invalid (problem {problem})")
