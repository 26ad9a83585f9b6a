"""The ballot synchroniser: group each frame's ballots by header stamp and decide when to vote.

A small state machine with no clock of its own: every call passes `now` (seconds of a steady clock),
so tests need no sleeping. Definitions:

- A frame is the set of ballots whose stamps agree (exactly, or within `slop`).
- Expected techniques are `voters`, or, when that is empty, the tracked ones seen so far (then a
  frame is decided early only once no new technique has appeared for `timeout`).
- A frame is *complete* when every expected technique has a ballot or an abstention (an empty
  ballot) in it; it is decided at once. Otherwise it *times out* `timeout` after its first ballot,
  and is decided with its ballots if it has at least `min_voters` (else dropped), but only once the
  stream has passed it: the stream's time is the median over the live techniques (a ballot in the
  last `LIVE_S` seconds) of each one's newest stamp, so a minority stamping frames in the future
  cannot make the majority's frames late. When no ballot arrives for `timeout`, every timed-out
  frame is decided (the stream stopped).
- Decisions come out in stamp order: a frame waits for every older pending frame.

Dropped and counted per technique, never raised: ballots of techniques outside `voters` when it is
set (unexpected), of another reference set than `reference_set` (wrong_reference_set; learned when
empty, see below), stamps more than `max_stamp_jump` from the stream's stamp (stamp_jump, see below),
ballots after their frame was decided (late), a second ballot of a technique for a frame (duplicate:
the first wins; an abstention does not block the real ballot), and malformed ballots (counted
through `reject`).

No technique name can be authenticated (that needs DDS security), so what one peer can do is bounded
by agreement between distinct techniques and by limits:

- Tracked techniques: the names whose state (counts, newest stamp, evidence) is kept, at most
  `max_techniques` besides those in `voters` (always tracked), each at most MAX_NAME_CHARS long. A
  ballot (or a `reject`) of a new name when every place is taken goes to the place of the tracked
  name silent longest if that one has sent nothing for FORGET_S seconds (its state is forgotten);
  otherwise it is dropped and counted in the one aggregate frames["technique_limit"], with an event
  at most every WARN_EVERY_S seconds.
- The stream's stamp, that the stamp-jump check measures from, is the median of the live techniques'
  newest accepted stamps (of every tracked technique's when none is live); with an even number of
  them, the interval between the two middle ones. So one source, stamping ahead or behind, moves it
  only when it is the graph's only technique (or, with `voters` empty, with the names it makes up).
- Learning the reference set (when `reference_set` is empty): each set's evidence is the distinct
  techniques whose accepted (real) ballots named it. When a frame is released the set named by the
  most techniques is fixed if no other set is named by as many, and it is named by at least
  max(`min_voters`, 2) techniques, or by at least `min_voters` once LEARN_FRAMES frames have been
  released (a graph of one technique); a tie waits for more evidence. The reference count, when not
  set, is the one most of the set's techniques state. Until then each frame is decided on the set
  most of its ballots name (ties: the set with more evidence, then the first to arrive), its other
  ballots counted wrong_reference_set, and ballots naming a set beyond the MAX_REFERENCE_SETS first
  are refused (wrong_reference_set).
- Two sources under one name (two_sources): one publisher sends a technique's real ballots (its
  abstentions aside: a technique node sends those out of order by design) in stamp order. A real
  ballot is counted two_sources when it has the stamp of the technique's previous real ballot but
  other ids or another reference set, or when its stamp is below the previous one's and it is the
  technique's TWO_SOURCES_STEPS-th such step back within its last TWO_SOURCES_WINDOW real ballots:
  a restarted bag or clock steps back once, a second publisher interleaving its stream steps back
  and forth. The ballot is still handled as any other; an event names the technique (at most every
  WARN_EVERY_S seconds).

The stream may move as a whole: a new play of a bag, a clock reset, a use_sim_time restart. When
for `timeout` seconds every ballot is rejected as late or as a stamp jump, and they name at least
two frames, the synchroniser decides what it holds and resets its clock to the new stream (one
event in `events`, counted in frames["resets"]).
"""
from __future__ import annotations

from collections import Counter, defaultdict, deque
from dataclasses import dataclass, field
from statistics import median

from vpr_msgs_py.ballot import BallotData

NS_PER_S = 1_000_000_000
LIVE_S = 5.0  # a technique whose last ballot is older than this does not move the stream's time
PERIOD_SAMPLES = 32  # stamp gaps kept to estimate the frame period
MAX_TECHNIQUES = 64  # techniques tracked besides `voters` (SyncConfig.max_techniques)
MAX_NAME_CHARS = 128  # a longer technique name is not tracked
FORGET_S = 60.0  # a tracked technique silent this long gives its place to a new name when all are taken
LEARN_FRAMES = 5  # frames released before a reference set named by fewer than two techniques is fixed
MAX_REFERENCE_SETS = 8  # sets a frame's ballots may name while the reference set is being learned
TWO_SOURCES_STEPS = 3  # steps back of a technique's stamps ...
TWO_SOURCES_WINDOW = 32  # ... within this many of its real ballots: a second publisher under its name
WARN_EVERY_S = 60.0  # the events of technique_limit and of two_sources (per technique) repeat at most this often
TECHNIQUE_COUNTS = ("received", "abstained", "missing", "late", "duplicate", "wrong_reference_set",
                    "unexpected", "stamp_jump", "malformed", "oversized", "two_sources")
FRAME_COUNTS = ("decided", "timed_out", "dropped", "evicted", "resets", "unseen", "technique_limit")


@dataclass(frozen=True)
class SyncConfig:
    voters: tuple[str, ...] = ()
    min_voters: int = 1
    timeout: float = 0.5
    slop_ns: int = 0
    max_pending: int = 1000
    max_stamp_jump_ns: int = 10 * NS_PER_S
    reference_set: str = ""  # "" = learned from the techniques' agreement (the module docstring)
    reference_count: int = 0  # 0 = learned with the reference set, from its techniques' ballots
    max_techniques: int = MAX_TECHNIQUES  # techniques tracked besides `voters`

    def __post_init__(self) -> None:
        if self.min_voters < 1:
            raise ValueError(f"min_voters must be at least 1, got {self.min_voters}")
        if self.timeout < 0 or self.slop_ns < 0 or self.max_pending < 1:
            raise ValueError("timeout and slop must be >= 0 and max_pending >= 1")
        if self.max_stamp_jump_ns <= 0:
            raise ValueError(f"max_stamp_jump must be positive, got {self.max_stamp_jump_ns / NS_PER_S} s")
        if self.reference_count < 0:
            raise ValueError(f"reference_count must be >= 0, got {self.reference_count}")
        if self.max_techniques < 1:
            raise ValueError(f"max_techniques must be at least 1, got {self.max_techniques}")


@dataclass
class PendingFrame:
    stamp_ns: int
    first_arrival: float
    last_arrival: float
    ballots: dict[tuple[str, str], BallotData] = field(default_factory=dict)  # (reference set, technique)
    abstained: dict[tuple[str, str], float] = field(default_factory=dict)  # (reference set, technique) -> arrival

    def techniques(self, reference_set: str) -> set[str]:
        """Techniques with a ballot or an abstention of `reference_set` in this frame."""
        return {t for s, t in self.ballots if s == reference_set} | {t for s, t in self.abstained if s == reference_set}

    def reference_sets(self) -> set[str]:
        return {s for s, _ in self.ballots} | {s for s, _ in self.abstained}


@dataclass
class Source:
    """What a technique's real ballots looked like, to tell a second publisher under its name."""

    stamp_ns: int
    content: tuple[str, bytes]  # reference set, ids
    ballots: int = 0  # real ballots so far
    steps_back: deque = field(default_factory=lambda: deque(maxlen=TWO_SOURCES_STEPS))  # at which ballot
    warned: float = float("-inf")


@dataclass(frozen=True)
class Decision:
    """A frame ready to vote on: its ballots (sorted by technique), who is missing, who abstained."""

    stamp_ns: int
    reference_set: str
    ballots: tuple[BallotData, ...]
    missing: tuple[str, ...]
    abstained: tuple[str, ...]
    first_arrival: float
    last_arrival: float
    complete: bool

    @property
    def voters(self) -> tuple[str, ...]:
        return tuple(b.technique for b in self.ballots)


class Synchroniser:
    """Feed ballots with `add`, call `poll` regularly; both return the frames ready to vote on."""

    def __init__(self, config: SyncConfig | None = None) -> None:
        self.config = config or SyncConfig()
        self.pending: list[PendingFrame] = []  # ascending stamp
        self.counts: dict[str, Counter] = defaultdict(Counter)
        self.frames: Counter = Counter()
        self.events: list[str] = []  # warnings for the node to log (drained by the node)
        self.seen: dict[str, float] = {}  # technique -> first accepted arrival
        self.last_new_technique = float("-inf")
        self.tracked: dict[str, float] = {}  # technique -> arrival of its last ballot: whose state is kept
        self.sources: dict[str, Source] = {}  # technique -> its real ballots' stamps and content
        self.reference_set = self.config.reference_set
        self.reference_count = self.config.reference_count
        self.evidence: dict[str, dict[str, int]] = {}  # reference set -> {technique: reference count stated}
        self.learning_frames = 0  # frames released while learning the reference set
        self.latest = float("-inf")  # the newest `now` passed in
        self.limit_warned = float("-inf")
        self._reset_clock()

    # --- configuration -------------------------------------------------------------------------
    def configure(self, config: SyncConfig) -> None:
        """Apply a new configuration from the next ballot on (pending frames keep their ballots)."""
        if (config.reference_set, config.reference_count) != (self.config.reference_set, self.config.reference_count):
            self.reference_set, self.reference_count = config.reference_set, config.reference_count
            self.evidence, self.learning_frames = {}, 0
        self.config = config

    def expected(self) -> tuple[str, ...]:
        return self.config.voters or tuple(sorted(self.seen))

    # --- input ---------------------------------------------------------------------------------
    def reject(self, technique: str, reason: str = "malformed", now: float | None = None) -> None:
        """Count a ballot that failed validation before it got here (`malformed` or `oversized`);
        `now` defaults to the newest time passed in."""
        name = technique or "<empty>"
        if self._track(name, self.latest if now is None else now):
            self.counts[name][reason] += 1

    def add(self, ballot: BallotData, now: float) -> list[Decision]:
        """Take one ballot; returns the decisions it makes ready (possibly none)."""
        name = ballot.technique
        self.latest = max(self.latest, now)
        if not self._track(name, now):
            return self.poll(now)
        self.counts[name]["received"] += 1
        if ballot.k:
            self._check_source(ballot, now)
        refusal = self._refusal(ballot)
        if refusal is not None:
            self.counts[name][refusal] += 1
            return self.poll(now)
        decisions: list[Decision] = []
        stamp = ballot.stamp_ns
        frame = None if (jumped := self._jumped(stamp, now)) else self._find(stamp)
        if jumped or (frame is None and stamp <= self.last_released_ns):
            self.counts[name]["stamp_jump" if jumped else "late"] += 1
            if self._stream_moved(stamp, now):
                decisions += self._reset(now, stamp)
            else:
                return self.poll(now)
        self._accepted(ballot, now)
        if not self.reference_set:
            named = self.evidence.setdefault(ballot.reference_set, {})
            if ballot.k:
                named[name] = ballot.reference_count
        if frame is None:
            frame = PendingFrame(stamp, now, now)
            self._insert(frame)
        key = (ballot.reference_set, name)
        if key in frame.ballots:
            self.counts[name]["duplicate"] += 1
        elif ballot.k == 0:
            if key in frame.abstained:
                self.counts[name]["duplicate"] += 1
            else:
                self.counts[name]["abstained"] += 1
                frame.abstained[key] = now
                frame.last_arrival = now
        else:
            frame.abstained.pop(key, None)  # a real ballot replaces the abstention
            frame.ballots[key] = ballot
            frame.last_arrival = now
        while len(self.pending) > self.config.max_pending:
            self.frames["evicted"] += 1
            decisions += self._release(self.pending[0])
        return decisions + self.poll(now)

    def poll(self, now: float) -> list[Decision]:
        """Decide every frame that is ready, oldest first, stopping at the first that must wait."""
        self.latest = max(self.latest, now)
        decisions: list[Decision] = []
        while self.pending and self._ready(self.pending[0], now):
            decisions += self._release(self.pending[0])
        return decisions

    def flush(self) -> list[Decision]:
        """Decide every pending frame now (at shutdown or before a reset)."""
        decisions: list[Decision] = []
        while self.pending:
            decisions += self._release(self.pending[0])
        return decisions

    # --- the stream's clock --------------------------------------------------------------------
    def _reset_clock(self) -> None:
        self.last_released_ns = -1
        self.technique_newest: dict[str, tuple[int, float]] = {}  # technique -> (newest stamp, arrival)
        self.last_accepted = float("-inf")
        self.rejected_since: float | None = None  # first rejection since the last accepted ballot
        self.rejected_stamps: set[int] = set()
        self.released: list[int] = []  # recent released stamps, for the frame period

    def _accepted(self, ballot: BallotData, now: float) -> None:
        name, stamp = ballot.technique, ballot.stamp_ns
        if name not in self.seen:
            self.seen[name] = now
            self.last_new_technique = now
        previous = self.technique_newest.get(name, (stamp, now))[0]
        self.technique_newest[name] = (max(previous, stamp), now)
        self.last_accepted = now
        self.rejected_since, self.rejected_stamps = None, set()

    def _stream_moved(self, stamp: int, now: float) -> bool:
        """Whether only rejected ballots (late or stamp jumps), of at least two frames, have come
        for `timeout` seconds: then the stream as a whole has moved."""
        if self.rejected_since is None:
            self.rejected_since = now
        if len(self.rejected_stamps) < 8:
            self.rejected_stamps.add(stamp)
        return now - self.rejected_since >= self.config.timeout and len(self.rejected_stamps) >= 2

    def _reset(self, now: float, stamp: int) -> list[Decision]:
        old = self.stream_stamps(now)
        decisions = self.flush()
        self._reset_clock()
        self.frames["resets"] += 1
        shift = (stamp - (old[0] if stamp < old[0] else old[1])) / NS_PER_S if old is not None else 0.0
        self.events.append(
            f"ballot stamps jumped {'back' if shift < 0 else 'ahead'} by {abs(shift):.3f} s (a new bag play, a clock "
            f"reset or a use_sim_time restart?): the synchroniser followed the new stream")
        return decisions

    def stream_time(self, now: float) -> int | None:
        """The median of the live techniques' newest stamps (None when no technique is live)."""
        live = sorted(s for s, arrival in self.technique_newest.values() if now - arrival <= LIVE_S)
        return live[(len(live) - 1) // 2] if live else None

    def stream_stamps(self, now: float) -> tuple[int, int] | None:
        """The stream's stamp for the stamp-jump check, as an interval: the two middle ones of the live
        techniques' newest stamps (one stamp twice for an odd number), of every tracked technique's
        when none is live; None before the first accepted ballot."""
        newest = sorted(s for s, arrival in self.technique_newest.values() if now - arrival <= LIVE_S)
        newest = newest or sorted(s for s, _ in self.technique_newest.values())
        return (newest[(len(newest) - 1) // 2], newest[len(newest) // 2]) if newest else None

    def _jumped(self, stamp: int, now: float) -> bool:
        stream = self.stream_stamps(now)
        jump = self.config.max_stamp_jump_ns
        return stream is not None and not stream[0] - jump <= stamp <= stream[1] + jump

    # --- what one peer can do ------------------------------------------------------------------
    def _track(self, name: str, now: float) -> bool:
        """Whether `name` is tracked (taking a place for it if there is one): see the module docstring."""
        if name in self.tracked or name in self.config.voters:
            self.tracked[name] = now
            return True
        others = [t for t in self.tracked if t not in self.config.voters]
        if len(name) <= MAX_NAME_CHARS and len(others) >= self.config.max_techniques:
            silent = min(others, key=self.tracked.__getitem__)
            if now - self.tracked[silent] >= FORGET_S:
                self._forget(silent)
                others.remove(silent)
        if len(name) > MAX_NAME_CHARS or len(others) >= self.config.max_techniques:
            self.frames["technique_limit"] += 1
            if now - self.limit_warned >= WARN_EVERY_S:
                self.limit_warned = now
                shown = name if len(name) <= 40 else name[:40] + "..."
                self.events.append(
                    f"dropped a ballot of '{shown}': {len(others)} technique names are tracked already (at most "
                    f"{self.config.max_techniques} besides `voters`, names of at most {MAX_NAME_CHARS} characters); "
                    f"new names are counted technique_limit: set `voters` to the graph's techniques")
            return False
        self.tracked[name] = now
        return True

    def _forget(self, name: str) -> None:
        for table in (self.tracked, self.counts, self.seen, self.technique_newest, self.sources):
            table.pop(name, None)
        for named in self.evidence.values():
            named.pop(name, None)

    def _check_source(self, ballot: BallotData, now: float) -> None:
        """Count the real ballot two_sources when it shows a second publisher (see the module docstring)."""
        name, stamp = ballot.technique, ballot.stamp_ns
        content = (ballot.reference_set, ballot.ids.tobytes())
        source = self.sources.get(name)
        if source is None:
            self.sources[name] = Source(stamp, content, 1)
            return
        source.ballots += 1
        second = stamp == source.stamp_ns and content != source.content
        if stamp < source.stamp_ns:
            source.steps_back.append(source.ballots)
            second = (len(source.steps_back) == TWO_SOURCES_STEPS
                      and source.ballots - source.steps_back[0] < TWO_SOURCES_WINDOW)
        source.stamp_ns, source.content = stamp, content
        if second:
            self.counts[name]["two_sources"] += 1
            if now - source.warned >= WARN_EVERY_S:
                source.warned = now
                self.events.append(
                    f"ballots of '{name}' come from two sources (two ballots for one stamp, or stamps going back and "
                    f"forth): a second publisher uses its name; find it with `ros2 topic info -v` on the ballot topic")

    # --- frames --------------------------------------------------------------------------------
    def _refusal(self, ballot: BallotData) -> str | None:
        """Why the ballot cannot count (a counter name), or None: a technique outside `voters`, another
        reference set, another reference count, or an id beyond the known reference count (whatever
        the ballot's own reference_count says)."""
        if self.config.voters and ballot.technique not in self.config.voters:
            return "unexpected"
        if self.reference_set and ballot.reference_set != self.reference_set:
            return "wrong_reference_set"
        if (not self.reference_set and ballot.reference_set not in self.evidence
                and len(self.evidence) >= MAX_REFERENCE_SETS):
            return "wrong_reference_set"
        known = self.reference_count if self.reference_set else 0
        if known and ballot.reference_count and ballot.reference_count != known:
            return "wrong_reference_set"
        if known and ballot.k and int(ballot.ids.max()) >= known:
            return "malformed"
        return None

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
        expected = set(self.expected())
        sets = [self.reference_set] if self.reference_set else frame.reference_sets()
        if not any(expected <= frame.techniques(s) for s in sets):
            return False
        return bool(self.config.voters) or now - self.last_new_technique >= self.config.timeout

    def _ready(self, frame: PendingFrame, now: float) -> bool:
        if self._complete(frame, now):
            return True
        if now - frame.first_arrival < self.config.timeout:
            return False
        if now - self.last_accepted >= self.config.timeout:
            return True  # the stream stopped: nothing more will come
        stream = self.stream_time(now)
        return stream is None or stream >= frame.stamp_ns

    def _learn_reference_set(self) -> None:
        """Fix the reference set when its evidence is enough (the rule in the module docstring)."""
        ranked = sorted(self.evidence.items(), key=lambda item: -len(item[1]))
        if not ranked:
            return
        leader, named = ranked[0]
        runner_up = len(ranked[1][1]) if len(ranked) > 1 else 0
        enough = len(named) >= max(self.config.min_voters, 2) or (
            len(named) >= self.config.min_voters and self.learning_frames >= LEARN_FRAMES)
        if len(named) > runner_up and enough:
            self._fix_reference_set(leader)

    def _frame_set(self, frame: PendingFrame) -> str:
        """While learning: the set most of the frame's ballots name (ties: more evidence, then the first)."""
        sets = list(dict.fromkeys(s for s, _ in list(frame.ballots) + list(frame.abstained)))
        return max(sets, key=lambda s: (len(frame.techniques(s)), len(self.evidence.get(s, ()))))

    def _fix_reference_set(self, reference_set: str) -> None:
        """Fix the reference set, learn the reference count (the one most of its techniques state),
        and drop from every pending frame what no longer qualifies."""
        self.reference_set = reference_set
        if not self.reference_count:
            stated = Counter(count for count in self.evidence[reference_set].values() if count)
            self.reference_count = stated.most_common(1)[0][0] if stated else 0
        self.evidence = {}
        for other in self.pending:
            for key in [k for k in other.ballots if self._refusal(other.ballots[k]) is not None]:
                self.counts[key[1]][self._refusal(other.ballots[key])] += 1
                del other.ballots[key]
            for key in [k for k in other.abstained if k[0] != self.reference_set]:
                self.counts[key[1]]["wrong_reference_set"] += 1
                del other.abstained[key]

    def _release(self, frame: PendingFrame) -> list[Decision]:
        if not self.reference_set and frame.reference_sets():
            self.learning_frames += 1
            self._learn_reference_set()
        self.pending.remove(frame)
        self._note_released(frame.stamp_ns)
        reference_set = self.reference_set
        if not reference_set and frame.reference_sets():
            reference_set = self._frame_set(frame)
            for _, technique in [k for k in list(frame.ballots) + list(frame.abstained) if k[0] != reference_set]:
                self.counts[technique]["wrong_reference_set"] += 1
        present = frame.techniques(reference_set)
        missing = tuple(t for t in self.expected() if t not in present)
        for technique in missing:
            self.counts[technique]["missing"] += 1
        ballots = tuple(frame.ballots[key] for key in sorted(frame.ballots) if key[0] == reference_set)
        if len(ballots) < self.config.min_voters:
            self.frames["dropped"] += 1
            return []
        self.frames["decided"] += 1
        if missing:
            self.frames["timed_out"] += 1
        abstained = tuple(sorted(t for s, t in frame.abstained if s == reference_set))
        return [Decision(frame.stamp_ns, reference_set, ballots, missing, abstained, frame.first_arrival,
                         frame.last_arrival, complete=not missing)]

    def _note_released(self, stamp: int) -> None:
        """Advance the released clock and count frames no technique sent a ballot for: gaps in the
        released stamps beyond 1.5 times the median frame period."""
        if self.released and stamp > self.released[-1]:
            gaps = [b - a for a, b in zip(self.released, self.released[1:])]
            gap = stamp - self.released[-1]
            if len(gaps) >= 4:
                period = median(gaps)
                if period > 0 and gap > 1.5 * period:
                    self.frames["unseen"] += int(round(gap / period)) - 1
        if not self.released or stamp > self.released[-1]:
            self.released = (self.released + [stamp])[-PERIOD_SAMPLES:]
        self.last_released_ns = max(self.last_released_ns, stamp)

