"""The sequence stage after the voting rule: a frame's place from the fused rankings of the recent
frames, not from its own alone (SeqSLAM's straight paths, or an HMM filter over places).

The same code runs live (`SequenceStage`, one frame per `update`) and offline (`sequence_batch`,
F frames at once); both call the same compiled per-frame steps and give identical answers. Causal:
the answer for frame t uses frames <= t only.

Input per frame: the rule's fused ranking (candidate ids best first, the rule's scores), what the
voter has; never a similarity matrix.

Observations. Rules score in their own units (Borda points, Copeland points, vote shares, ...), so
each frame's scores are min-max normalised over the frame's ranked candidates:
``o_t(p) = (s_p - s_min) / (s_max - s_min)``, 1 for every candidate when they all score alike, and
0 for every place the ranking does not list. The winner observes 1; the last listed candidate 0, as
an unlisted place does (a rule's lowest score says no more than its absence).
A frame with no decision (empty ranking: too few ballots, a refused frame) observes 0 everywhere;
it still counts as a frame of the window (path) and still moves the belief (hmm). (Why this
observation and not another: docs/sequence-calibration-selection.md.)

`path` (SeqSLAM-style, after Milford and Wyeth, ICRA 2012). Over the last n = min(L, frames since
the last reset) frames and each velocity v of ``linspace(velocity_min, velocity_max, velocity_steps)``
(reference places per frame), the straight path that ends at place p at frame t passes place
``p - floor(v * j + 0.5)`` at frame t - j. Its score is the mean observation along it,
``S(p) = max_v (1 / n) * sum_{j=0}^{n-1} o_{t-j}(p - floor(v j + 0.5))``, in [0, 1]. Candidates are
the places some observation in the window reaches (below `places` when that is known). The ranking
orders them by S (rounded to 1e-9) descending, then by id; confidence = S(winner): 1 when the
winner's path runs through the fused winner of every frame of a full window.

`hmm` (a forward filter, as in Hausler and Milford's multi-process fusion), with a "lost" state:
none of the map's places (the route has left the map, or the filter has lost its track). A belief b
over the `places` places and P(lost) = b(lost), together summing to 1; after a reset b is uniform
over the places and b(lost) = 0. Per frame, predict: on the map the place moves by d places, d
uniform in ``[c - hmm_band, c + hmm_band]`` with ``c = floor((velocity_min + velocity_max) / 2 + 0.5)``
(belief that moves beyond the map's ends is dropped), and each place's belief goes to the lost state
with probability `hmm_lost`; the lost state stays with probability 1 - `hmm_return` and returns to
each place with probability ``hmm_return / places``:
``b'(p) = (1 - hmm_lost) * mean_d b(p - d) + b(lost) * hmm_return / places``,
``b'(lost) = b(lost) * (1 - hmm_return) + hmm_lost * sum_p b(p)``; update: ``b(p) = b'(p) * (hmm_floor
+ o_t(p))``, ``b(lost) = b'(lost) * hmm_lost_emission`` (the lost state's emission, constant: it
explains a frame better than a place the frame does not list when above hmm_floor, worse than its
fused winner when below 1 + hmm_floor); normalise to sum 1 (a belief with no mass left restarts as
after a reset). `hmm_lost` 0 is the plain filter (b(lost) stays 0). The lost state keeps every
place's belief above ``b(lost) * hmm_return / places``, so the filter re-localises from the frames'
evidence once they fit the map again, however long it was off it. `sequence_length` plays no part.
The lost state's defaults (hmm_lost 0.03, hmm_return 0.3, hmm_lost_emission 1.1) were chosen on
development data only (benchmarks/bench_offmap.py --development), for the highest on-map accuracy.
`hmm_floor` bounds what one frame can say: the fused winner is at most ``1 + 1 / hmm_floor`` times
as likely as an unlisted place. Fused rankings' errors are not independent from frame to frame (a
decoy that resembles the query resembles its neighbours too), so a frame's evidence must stay weak
beside the motion model: the default 1.0 (a likelihood ratio of at most 2 a frame) was chosen on
development data only (benchmarks/bench_sequence.py), as the lowest floor within one standard error
of the best there. The figures behind both choices: docs/benchmarks.md.
The ranking orders places by b (rounded to 1e-9) descending, then by id; confidence = the belief
within +-hmm_band places of the winner (b sums to 1 - P(lost) over the places, so this is the on-map
belief's share near the winner times 1 - P(lost)). `SequenceResult.lost` = b(lost);
`SequenceResult.entropy` = ``-sum_p q(p) ln q(p) / ln(places)`` of the on-map belief q = b / (1 -
b(lost)), in [0, 1] (0 with one place).

Off the map the path has no state to lose: its window holds only the last n frames, so it
re-localises once n frames fit the map again, and its confidence off the map is the best straight
path's mean observation through decoys (no lost state is defined for it).

Rankings are cut to `ranking_size` places. With no observation in the window (path) the answer is
NO_DECISION (-1) with confidence 0 and an empty ranking; the hmm always answers.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

import numba
import numpy as np

from vpr_voter.voting.result import NO_DECISION

SEQUENCE_STAGES: tuple[str, ...] = ("none", "path", "hmm")
RANKING_SIZE = 50
_DIGITS = 9  # scores are compared, and reported, rounded to 1e-9 (as the voting rules are)

compiled = numba.njit(cache=True)


class SequenceError(ValueError):
    """Bad sequence-stage settings or input; the message names the setting and its valid values."""


@dataclass(frozen=True)
class SequenceSettings:
    """The stage's parameters (the voter's parameters of the same names)."""

    sequence: str = "none"  # none | path | hmm
    sequence_length: int = 10  # L: frames the path searches over (path only)
    velocity_min: float = 0.8  # reference places per frame, slowest path (may be negative: reversing)
    velocity_max: float = 1.2  # fastest path
    velocity_steps: int = 5  # velocities from min to max, evenly spaced (1: velocity_min alone)
    hmm_band: int = 1  # +-places around the expected step of the hmm's transition
    hmm_floor: float = 1.0  # the hmm's emission of an unlisted place; the fused winner's is 1 + hmm_floor
    hmm_lost: float = 0.03  # P(on the map -> lost) a frame (0: no lost state)
    hmm_return: float = 0.3  # P(lost -> back on the map, at a place drawn uniformly) a frame
    hmm_lost_emission: float = 1.1  # the lost state's emission, beside floor + o_t(p) of place p

    def __post_init__(self) -> None:
        if self.sequence not in SEQUENCE_STAGES:
            raise SequenceError(f"unknown sequence {self.sequence!r}: use one of {', '.join(SEQUENCE_STAGES)}")
        if not 1 <= int(self.sequence_length) <= 10_000:
            raise SequenceError(f"sequence_length must be in 1..10000 frames, got {self.sequence_length}")
        if not (np.isfinite(self.velocity_min) and np.isfinite(self.velocity_max)):
            raise SequenceError(f"velocity_min and velocity_max must be finite, got {self.velocity_min}, {self.velocity_max}")
        if self.velocity_min > self.velocity_max:
            raise SequenceError(f"velocity_min {self.velocity_min} is above velocity_max {self.velocity_max}; "
                                "swap them")
        if not 1 <= int(self.velocity_steps) <= 1000:
            raise SequenceError(f"velocity_steps must be in 1..1000, got {self.velocity_steps}")
        if not 0 <= int(self.hmm_band) <= 10_000:
            raise SequenceError(f"hmm_band must be in 0..10000 places, got {self.hmm_band}")
        if not (np.isfinite(self.hmm_floor) and 0.0 < self.hmm_floor <= 1e6):
            raise SequenceError(f"hmm_floor must be in (0, 1e6], got {self.hmm_floor}: it is an unlisted place's "
                                "emission beside the fused winner's 1 + hmm_floor (default 1.0)")
        for name in ("hmm_lost", "hmm_return"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value <= 1.0):
                raise SequenceError(f"{name} must be a probability in [0, 1] a frame, got {value} (hmm_lost 0: no "
                                    "lost state)")
        if not (np.isfinite(self.hmm_lost_emission) and 0.0 < self.hmm_lost_emission <= 1e6):
            raise SequenceError(f"hmm_lost_emission must be in (0, 1e6], got {self.hmm_lost_emission}: the lost "
                                "state's emission beside a place's hmm_floor + observation")

    @property
    def enabled(self) -> bool:
        return self.sequence != "none"

    def velocities(self) -> np.ndarray:
        """The path search's velocities, reference places per frame."""
        if self.velocity_steps == 1:
            return np.array([float(self.velocity_min)])
        return np.linspace(float(self.velocity_min), float(self.velocity_max), int(self.velocity_steps))

    def shifts(self) -> np.ndarray:
        """(V, L) int64: places a path of velocity v has moved j frames back, floor(v j + 0.5)."""
        j = np.arange(int(self.sequence_length), dtype=np.float64)
        return np.floor(self.velocities()[:, None] * j[None, :] + 0.5).astype(np.int64)

    def hmm_steps(self) -> tuple[int, int]:
        """The hmm's least and largest step, places per frame."""
        centre = int(np.floor((self.velocity_min + self.velocity_max) / 2 + 0.5))
        return centre - int(self.hmm_band), centre + int(self.hmm_band)


@dataclass(frozen=True, eq=False)
class SequenceResult:
    """One frame's answer of the stage: its winner (NO_DECISION when it has none), its confidence in
    [0, 1], and its ranking, best first, with the stage's scores (see the module's definitions)."""

    winner: int
    confidence: float
    ranking: np.ndarray  # int64
    scores: np.ndarray  # float64
    lost: float = 0.0  # hmm: P(lost) after this frame; path: 0
    entropy: float = 0.0  # hmm: the on-map belief's entropy over ln(places), in [0, 1]; path: 0


@dataclass(frozen=True, eq=False)
class SequenceBatch:
    """F frames' answers: row f is frame f; `ranking` rows padded with -1, `scores` with NaN."""

    winners: np.ndarray  # (F,) int64
    confidence: np.ndarray  # (F,) float64
    ranking: np.ndarray  # (F, R) int64
    scores: np.ndarray  # (F, R) float64
    lost: np.ndarray  # (F,) float64, as SequenceResult.lost
    entropy: np.ndarray  # (F,) float64, as SequenceResult.entropy

    def frame(self, f: int) -> SequenceResult:
        keep = self.ranking[f] != NO_DECISION
        return SequenceResult(int(self.winners[f]), float(self.confidence[f]), self.ranking[f][keep],
                              self.scores[f][keep], float(self.lost[f]), float(self.entropy[f]))

    def __len__(self) -> int:
        return len(self.winners)


# ---- compiled per-frame steps (shared by the live stage and the batch) ----

@compiled
def observations(ids: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """One frame's observations of its ranked candidates: scores min-max normalised to [0, 1], all 1
    when they score alike; 0 from the first id -1 (padding) on."""
    n = 0
    while n < len(ids) and ids[n] >= 0:
        n += 1
    o = np.zeros(len(ids))
    if n == 0:
        return o
    lo, hi = scores[0], scores[0]
    for c in range(1, n):
        lo = min(lo, scores[c])
        hi = max(hi, scores[c])
    for c in range(n):
        o[c] = (scores[c] - lo) / (hi - lo) if hi > lo else 1.0
    return o


@compiled
def _within_rounding_of_the_best(values: np.ndarray, size: int) -> np.ndarray:
    """Indices (ascending) of the values that may be among the `size` largest once rounded to 1e-9:
    those within 1e-9 of the size-th largest. Two passes, no sort of all the values."""
    keep = min(size, len(values))
    best = np.full(max(keep, 1), -np.inf)  # the keep largest so far, descending
    for i in range(len(values)):
        v = values[i]
        if v > best[keep - 1]:
            j = keep - 1
            while j > 0 and best[j - 1] < v:
                best[j] = best[j - 1]
                j -= 1
            best[j] = v
    threshold = best[keep - 1] - 1e-9
    count = 0
    for i in range(len(values)):
        if values[i] >= threshold:
            count += 1
    chosen = np.empty(count, np.int64)
    count = 0
    for i in range(len(values)):
        if values[i] >= threshold:
            chosen[count] = i
            count += 1
    return chosen


@compiled
def _ranked(candidates: np.ndarray, values: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The `size` best of `candidates` (ids, ascending) by `values` rounded to 1e-9, descending; equal
    values in id order. Returns (ids, rounded values)."""
    if len(candidates) == 0:
        return candidates, values
    chosen = _within_rounding_of_the_best(values, size)
    key = np.empty(len(chosen))
    for c in range(len(chosen)):
        key[c] = -np.round(values[chosen[c]], _DIGITS)
    order = np.argsort(key, kind="mergesort")[:min(size, len(chosen))]
    return candidates[chosen[order]], -key[order]


@compiled
def _path_frame(window_ids: np.ndarray, window_obs: np.ndarray, shifts: np.ndarray, places: int, size: int,
                total: np.ndarray, best: np.ndarray, mark: np.ndarray, generation: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The path search's ranking for the newest row of the window ((n, C) ids and observations, oldest
    row first). `total`, `best` and `mark` are scratch arrays longer than any place reached, `mark`
    holding no value above `generation`; returns (ids, scores, the generation to pass next)."""
    n = window_ids.shape[0]
    touched = np.empty(window_ids.size * shifts.shape[0], np.int64)
    count = 0
    first = generation + 1  # mark[p] < first: p not reached yet in this frame
    for v in range(shifts.shape[0]):
        g = first + v  # mark[p] == g: total[p] sums velocity v's path
        for j in range(n):
            row = n - 1 - j
            s = shifts[v, j]
            for c in range(window_ids.shape[1]):
                q = window_ids[row, c]
                if q < 0:
                    break
                p = q + s
                if p < 0 or (places > 0 and p >= places):
                    continue
                if mark[p] != g:
                    if mark[p] < first:
                        best[p] = -1.0
                        touched[count] = p
                        count += 1
                    mark[p] = g
                    total[p] = 0.0
                total[p] += window_obs[row, c]
        for t in range(count):
            p = touched[t]
            if mark[p] == g and total[p] > best[p]:
                best[p] = total[p]
    candidates = np.sort(touched[:count])
    values = np.empty(count)
    for t in range(count):
        values[t] = best[candidates[t]] / n
    ids, scores = _ranked(candidates, values, size)
    return ids, scores, first + shifts.shape[0]


@compiled
def _predicted(prefix: np.ndarray, p: int, low: int, high: int, width: int) -> float:
    """The belief predicted at place p: the mean over the predecessors q = p - d, d in low..high."""
    first, last = max(p - high, 0), min(p - low, len(prefix) - 2)
    return (prefix[last + 1] - prefix[first]) / width if last >= first else 0.0


@compiled
def _hmm_frame(belief: np.ndarray, prefix: np.ndarray, out: np.ndarray, ids: np.ndarray, obs: np.ndarray,
               low: int, high: int, floor: float, lost: float, back: float, lost_emission: float) -> None:
    """One forward step of the hmm into `out` (places + 1 entries, the last one the lost state): the
    belief predicted by steps low..high (uniform) on the map, by the lost state's transitions in and
    out (back to a place drawn uniformly), times the frame's emissions (floor + observation; the lost
    state's lost_emission), normalised; uniform on the map when no mass is left. `prefix` is scratch of
    len(belief)."""
    places = len(belief) - 1
    width = high - low + 1
    prefix[0] = 0.0
    for q in range(places):
        prefix[q + 1] = prefix[q] + belief[q]
    stay = 1.0 - lost
    inflow = belief[places] * back / places
    for p in range(places):
        out[p] = (stay * _predicted(prefix, p, low, high, width) + inflow) * floor
    for c in range(len(ids)):
        if ids[c] < 0:
            break
        out[ids[c]] = (stay * _predicted(prefix, ids[c], low, high, width) + inflow) * (floor + obs[c])
    out[places] = (belief[places] * (1.0 - back) + lost * prefix[places]) * lost_emission
    total = 0.0
    for p in range(places + 1):
        total += out[p]
    if not total > 0.0:
        out[:places] = 1.0 / places
        out[places] = 0.0
        return
    for p in range(places + 1):
        out[p] /= total


@compiled
def _hmm_answer(belief: np.ndarray, band: int, size: int) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """The hmm's ranking of the places, its confidence (the belief within +-band of the winner), P(lost)
    and the on-map belief's entropy over ln(places)."""
    places = len(belief) - 1
    ids, scores = _ranked(np.arange(places), belief[:places], size)
    w = ids[0]
    mass = 0.0
    for p in range(max(w - band, 0), min(w + band + 1, places)):
        mass += belief[p]
    on_map = 1.0 - belief[places]
    entropy = 0.0
    if places > 1 and on_map > 0.0:
        for p in range(places):
            if belief[p] > 0.0:
                q = belief[p] / on_map
                entropy -= q * np.log(q)
        entropy = min(max(entropy / np.log(places), 0.0), 1.0)
    return ids, scores, min(np.round(mass, _DIGITS), 1.0), np.round(belief[places], _DIGITS), np.round(entropy, _DIGITS)


@compiled
def _path_batch(ids: np.ndarray, obs: np.ndarray, starts: np.ndarray, shifts: np.ndarray, places: int,
                size: int, extent: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    frames = ids.shape[0]
    length = shifts.shape[1]
    ranking = np.full((frames, size), NO_DECISION, np.int64)
    ranked = np.full((frames, size), np.nan)
    winners = np.full(frames, NO_DECISION, np.int64)
    confidence = np.zeros(frames)
    total, best, mark = np.zeros(extent), np.zeros(extent), np.zeros(extent, np.int64)
    generation = 0
    for t in range(frames):
        first = max(starts[t], t - length + 1)
        r, s, generation = _path_frame(ids[first:t + 1], obs[first:t + 1], shifts, places, size, total, best,
                                       mark, generation)
        ranking[t, :len(r)] = r
        ranked[t, :len(r)] = s
        if len(r):
            winners[t], confidence[t] = r[0], s[0]
    return winners, confidence, ranking, ranked, np.zeros(frames), np.zeros(frames)


@compiled
def _hmm_start(belief: np.ndarray) -> None:
    """The belief after a reset: uniform over the places, not lost."""
    places = len(belief) - 1
    belief[:places] = 1.0 / places
    belief[places] = 0.0


@compiled
def _hmm_batch(ids: np.ndarray, obs: np.ndarray, starts: np.ndarray, places: int, low: int, high: int,
               band: int, floor: float, lost: float, back: float, lost_emission: float,
               size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    frames = ids.shape[0]
    size = min(size, places)
    ranking = np.full((frames, size), NO_DECISION, np.int64)
    ranked = np.full((frames, size), np.nan)
    winners = np.full(frames, NO_DECISION, np.int64)
    confidence, lost_share, entropy = np.zeros(frames), np.zeros(frames), np.zeros(frames)
    belief, following, prefix = np.empty(places + 1), np.empty(places + 1), np.empty(places + 1)
    _hmm_start(belief)
    for t in range(frames):
        if starts[t] == t:
            _hmm_start(belief)
        _hmm_frame(belief, prefix, following, ids[t], obs[t], low, high, floor, lost, back, lost_emission)
        belief, following = following, belief
        r, s, c, gone, h = _hmm_answer(belief, band, size)
        ranking[t, :len(r)] = r
        ranked[t, :len(r)] = s
        winners[t], confidence[t], lost_share[t], entropy[t] = r[0], c, gone, h
    return winners, confidence, ranking, ranked, lost_share, entropy


# ---- the two APIs ----

def _check_ranking(ids: np.ndarray, scores: np.ndarray, places: int, where: str) -> None:
    if ids.shape != scores.shape:
        raise SequenceError(f"{where}: ids {ids.shape} and scores {scores.shape} must have the same shape")
    if ids.size and ids.dtype.kind not in "iu":
        raise SequenceError(f"{where}: ids must be integers, got {ids.dtype}")
    if ids.size and places > 0 and ids.max() >= places:
        raise SequenceError(f"{where}: id {int(ids.max())} is beyond the {places} places of the map; "
                            "give the stage the reference set's size (places)")
    if ids.size and ids.min() < NO_DECISION:
        raise SequenceError(f"{where}: ids must be place ids, or -1 for padding, got {int(ids.min())}")
    listed = ids >= 0
    if not np.all(np.isfinite(scores[listed])):
        raise SequenceError(f"{where}: the scores of ranked ids must be finite")


def _check_places(settings: SequenceSettings, places: int) -> int:
    places = int(places)
    if places < 0:
        raise SequenceError(f"places must be >= 0 (0: unknown), got {places}")
    if settings.sequence == "hmm" and places == 0:
        raise SequenceError("the hmm needs the reference set's size: give places (the voter's reference_count)")
    return places


class SequenceStage:
    """The live stage: `update(ids, scores)` with each decided frame's fused ranking, in stream order,
    returns that frame's `SequenceResult`; `reset()` forgets the past (a jump in the stream, a service
    call). `places` is the reference set's size (0: unknown, path only)."""

    def __init__(self, settings: SequenceSettings, places: int = 0, ranking_size: int = RANKING_SIZE):
        if not settings.enabled:
            raise SequenceError("sequence 'none' has no stage: check settings.enabled before making one")
        if ranking_size < 1:
            raise SequenceError(f"ranking_size must be >= 1, got {ranking_size}")
        self.settings = settings
        self.places = _check_places(settings, places)
        self.ranking_size = int(ranking_size)
        self._shifts = settings.shifts()
        self._low, self._high = settings.hmm_steps()
        self._largest = -1
        self._grow(0, 1)
        self.reset()

    def reset(self) -> None:
        """Forget every earlier frame: the next update starts a new sequence."""
        self.frames = 0
        if self.settings.sequence == "hmm":
            self._belief, self._following = np.empty(self.places + 1), np.empty(self.places + 1)
            self._prefix = np.empty(self.places + 1)
            _hmm_start(self._belief)

    def _grow(self, extent: int, width: int) -> None:
        """Scratch arrays for places below `extent`, window rows `width` wide (kept rows padded)."""
        length = int(self.settings.sequence_length)
        if not hasattr(self, "_ids"):
            self._ids = np.full((length, width), NO_DECISION, np.int64)
            self._obs = np.zeros((length, width))
            self._extent, self._generation = 0, 0
        if width > self._ids.shape[1]:
            ids = np.full((length, width), NO_DECISION, np.int64)
            obs = np.zeros((length, width))
            ids[:, :self._ids.shape[1]], obs[:, :self._obs.shape[1]] = self._ids, self._obs
            self._ids, self._obs = ids, obs
        if extent > self._extent:
            self._extent = max(extent, 2 * self._extent)
            self._total, self._best = np.zeros(self._extent), np.zeros(self._extent)
            self._mark, self._generation = np.zeros(self._extent, np.int64), 0

    def update(self, ids: Sequence[int] | np.ndarray, scores: Sequence[float] | np.ndarray) -> SequenceResult:
        """The stage's answer for the next frame, from its fused ranking (ids best first, the rule's
        scores; empty when the frame has no decision)."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        _check_ranking(ids, scores, self.places, "fused ranking")
        obs = observations(ids, scores)
        self.frames += 1
        if self.settings.sequence == "hmm":
            settings = self.settings
            _hmm_frame(self._belief, self._prefix, self._following, ids, obs, self._low, self._high,
                       float(settings.hmm_floor), float(settings.hmm_lost), float(settings.hmm_return),
                       float(settings.hmm_lost_emission))
            self._belief, self._following = self._following, self._belief
            size = min(self.ranking_size, self.places)
            r, s, c, lost, entropy = _hmm_answer(self._belief, int(settings.hmm_band), size)
            return SequenceResult(int(r[0]), float(c), r, s, float(lost), float(entropy))
        self._largest = max(self._largest, int(ids.max(initial=-1)))
        self._grow(self.places or self._largest + int(self._shifts.max(initial=0)) + 1, max(len(ids), 1))
        self._ids[:-1], self._obs[:-1] = self._ids[1:], self._obs[1:]  # the window, oldest row first
        self._ids[-1], self._obs[-1] = NO_DECISION, 0.0
        self._ids[-1, :len(ids)], self._obs[-1, :len(ids)] = ids, obs
        n = min(self.frames, len(self._ids))
        r, s, self._generation = _path_frame(self._ids[-n:], self._obs[-n:], self._shifts, self.places,
                                             self.ranking_size, self._total, self._best, self._mark, self._generation)
        if not len(r):
            return SequenceResult(NO_DECISION, 0.0, r, s)
        return SequenceResult(int(r[0]), float(s[0]), r, s)


def warm_up(settings: SequenceSettings) -> float:
    """Compile (or load from numba's cache) the live stage's kernels for `settings` on a scratch
    stage, so that the first frame does not pay for it (with an empty cache the path's take ~7 s
    here); the seconds it took, 0 for sequence 'none'."""
    if not settings.enabled:
        return 0.0
    start = time.perf_counter()
    SequenceStage(settings, places=2).update(np.array([0, 1]), np.array([1.0, 0.5]))
    return time.perf_counter() - start


def sequence_batch(settings: SequenceSettings, ids: np.ndarray, scores: np.ndarray, places: int = 0,
                   ranking_size: int = RANKING_SIZE, starts: Sequence[int] | np.ndarray = ()) -> SequenceBatch:
    """F frames in stream order: `ids` (F, C) fused rankings, -1 padded (BatchResult.ranking), and
    their `scores` (F, C) (BatchResult.scores; NaN padding allowed). `starts`: frames before which the
    stage resets (as `SequenceStage.reset`). The answers equal `SequenceStage.update` frame by frame."""
    if not settings.enabled:
        raise SequenceError("sequence 'none' has no stage: check settings.enabled first")
    if ranking_size < 1:
        raise SequenceError(f"ranking_size must be >= 1, got {ranking_size}")
    places = _check_places(settings, places)
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    scores = np.asarray(scores, dtype=np.float64)
    if ids.ndim != 2:
        raise SequenceError(f"ids must have shape (frames, candidates), got {ids.shape}")
    _check_ranking(ids, scores, places, "fused rankings")
    scores = np.ascontiguousarray(np.where(ids >= 0, scores, 0.0))
    obs = np.zeros(ids.shape)
    for f in range(len(ids)):
        obs[f] = observations(ids[f], scores[f])
    frame_starts = np.zeros(len(ids), np.int64)
    begin = 0
    resets = set(int(s) for s in starts)
    for f in range(len(ids)):
        if f in resets:
            begin = f
        frame_starts[f] = begin
    if settings.sequence == "hmm":
        low, high = settings.hmm_steps()
        return SequenceBatch(*_hmm_batch(ids, obs, frame_starts, places, low, high, int(settings.hmm_band),
                                         float(settings.hmm_floor), float(settings.hmm_lost),
                                         float(settings.hmm_return), float(settings.hmm_lost_emission),
                                         int(ranking_size)))
    shifts = settings.shifts()
    extent = places if places else int(ids.max(initial=-1)) + int(shifts.max(initial=0)) + 1
    return SequenceBatch(*_path_batch(ids, obs, frame_starts, shifts, places, int(ranking_size), max(extent, 1)))
