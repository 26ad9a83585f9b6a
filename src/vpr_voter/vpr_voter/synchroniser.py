"""The ballot synchroniser: group each frame's ballots by header stamp and decide when to vote.

A small state machine with no clock of its own: every call passes `now` (seconds), so tests need no
sleeping. A frame is decided as soon as every expected technique's ballot is in, or once `timeout`
has passed since its first ballot with at least `min_voters` ballots (with fewer it is dropped).
Expected techniques are `voters`, or, when that is empty, those seen so far (then a frame is
decided early only once no new technique has appeared for `timeout`). Decisions come out in stamp
order: a frame waits for every older pending frame.

Dropped and counted, never raised: ballots after their frame was decided (late), a second ballot
of a technique for a frame (the first wins), ballots naming another reference set than the
frame's first ballot, and malformed ballots (reported through `malformed`). At most `max_pending`
frames wait; beyond that the oldest is decided (or dropped) at once.
"""
from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass, field

from vpr_msgs_py.ballot import BallotData


@dataclass(frozen=True)
class SyncConfig:
    voters: tuple[str, ...] = ()
    min_voters: int = 1
    timeout: float = 0.5
    slop_ns: int = 0
    max_pending: int = 100

    def __post_init__(self) -> None:
        if self.min_voters < 1:
            raise ValueError(f"min_voters must be at least 1, got {self.min_voters}")
        if self.timeout < 0 or self.slop_ns < 0 or self.max_pending < 1:
            raise ValueError("timeout and slop must be >= 0 and max_pending >= 1")


@dataclass
class PendingFrame:
    stamp_ns: int
    reference_set: str
    first_arrival: float
    last_arrival: float
    ballots: dict[str, BallotData] = field(default_factory=dict)


@dataclass(frozen=True)
class Decision:
    """A frame ready to vote on: its ballots (by technique name, sorted) and who is missing."""

    stamp_ns: int
    reference_set: str
    ballots: tuple[BallotData, ...]
    missing: tuple[str, ...]
    first_arrival: float
    last_arrival: float
    complete: bool

    @property
    def voters(self) -> tuple[str, ...]:
        return tuple(b.technique for b in self.ballots)


@dataclass
class Synchroniser:
    config: SyncConfig = field(default_factory=SyncConfig)
    pending: list[PendingFrame] = field(default_factory=list)  # ascending stamp
    counts: dict[str, Counter] = field(default_factory=lambda: defaultdict(Counter))
    frames: Counter = field(default_factory=Counter)  # decided, dropped, evicted
    seen: dict[str, float] = field(default_factory=dict)  # technique -> first seen
    last_new_technique: float = float("-inf")
    last_released_ns: int = -1

    def expected(self) -> tuple[str, ...]:
        return self.config.voters or tuple(sorted(self.seen))

    def malformed(self, technique: str) -> None:
        """Count a ballot that failed validation."""
        self.counts[technique or "<empty>"]["malformed"] += 1

    def add(self, ballot: BallotData, now: float) -> list[Decision]:
        """Take one ballot; returns the decisions it makes ready (possibly none)."""
        name = ballot.technique
        self.counts[name]["received"] += 1
        if name not in self.seen:
            self.seen[name] = now
            self.last_new_technique = now
        frame = self._find(ballot.stamp_ns)
        if frame is None:
            if ballot.stamp_ns <= self.last_released_ns:
                self.counts[name]["late"] += 1
                return self.poll(now)
            frame = PendingFrame(ballot.stamp_ns, ballot.reference_set, now, now)
            self._insert(frame)
        if ballot.reference_set != frame.reference_set:
            self.counts[name]["wrong_reference_set"] += 1
        elif name in frame.ballots:
            self.counts[name]["duplicate"] += 1
        else:
            frame.ballots[name] = ballot
            frame.last_arrival = now
        decisions = []
        while len(self.pending) > self.config.max_pending:
            self.frames["evicted"] += 1
            decisions += self._release(self.pending[0], now)
        return decisions + self.poll(now)

    def poll(self, now: float) -> list[Decision]:
        """Decide every frame that is ready, oldest first, stopping at the first that must wait."""
        decisions: list[Decision] = []
        while self.pending and self._ready(self.pending[0], now):
            decisions += self._release(self.pending[0], now)
        return decisions

    def _find(self, stamp_ns: int) -> PendingFrame | None:
        slop = self.config.slop_ns
        best = None
        for frame in self.pending:
            gap = abs(frame.stamp_ns - stamp_ns)
            if gap <= slop and (best is None or gap < abs(best.stamp_ns - stamp_ns)):
                best = frame
        return best

    def _insert(self, frame: PendingFrame) -> None:
        position = len(self.pending)
        while position and self.pending[position - 1].stamp_ns > frame.stamp_ns:
            position -= 1
        self.pending.insert(position, frame)

    def _complete(self, frame: PendingFrame, now: float) -> bool:
        expected = self.expected()
        if not set(expected) <= set(frame.ballots):
            return False
        return bool(self.config.voters) or now - self.last_new_technique >= self.config.timeout

    def _ready(self, frame: PendingFrame, now: float) -> bool:
        return self._complete(frame, now) or now - frame.first_arrival >= self.config.timeout

    def _release(self, frame: PendingFrame, now: float) -> list[Decision]:
        self.pending.remove(frame)
        self.last_released_ns = max(self.last_released_ns, frame.stamp_ns)
        missing = tuple(t for t in self.expected() if t not in frame.ballots)
        for technique in missing:
            self.counts[technique]["missing"] += 1
        if len(frame.ballots) < self.config.min_voters:
            self.frames["dropped"] += 1
            return []
        self.frames["decided"] += 1
        ballots = tuple(frame.ballots[t] for t in sorted(frame.ballots))
        return [Decision(frame.stamp_ns, frame.reference_set, ballots, missing, frame.first_arrival,
                         frame.last_arrival, complete=not missing)]
