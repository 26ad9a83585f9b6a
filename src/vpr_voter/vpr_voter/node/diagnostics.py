"""The voter's /diagnostics as data: one status per technique and one for the decisions.

The techniques reported are the synchroniser's tracked ones and the expected ones (so at most
`max_techniques` besides `voters`); the decisions status lists the tracked ones (`techniques_tracked`).

A status is WARN while something went wrong since the previous report (every counter below that grew),
OK otherwise; its values always carry the totals since start. Latency is measured for every published
frame from the arrival of its first ballot to the publish: complete frames and timed-out frames
(which waited on purpose) are reported apart, and a statistic without samples reads "n/a". The
sequence stage's own time a frame (`sequence_stage_*`) is reported beside them.
Status names start with the node's fully qualified name, so two voters can be told apart.
"""
from __future__ import annotations

from collections import Counter
from typing import Sequence

from vpr_msgs_py.diagnostics import BALLOTS_OF, DECISIONS, MATCH_READERS, Status, status_name
from vpr_voter.node.latency import LatencyWindow
from vpr_voter.node.synchroniser import FRAME_COUNTS, TECHNIQUE_COUNTS
from vpr_voter.node.core import VoterCore

TECHNIQUE_PROBLEMS = ("missing", "late", "duplicate", "wrong_reference_set", "unexpected", "stamp_jump",
                      "malformed", "oversized", "two_sources")
FRAME_PROBLEMS = ("dropped", "evicted", "resets", "unseen", "technique_limit", "fallback", "refused",
                  "beyond_calibration")
CORE_FRAME_COUNTS = ("fallback", "refused", "beyond_calibration")  # frame counts the voter core keeps
EXPLAIN = {
    "missing": "frames decided without its ballot", "late": "ballots after their frame was decided",
    "duplicate": "second ballots for a frame", "wrong_reference_set": "ballots of another reference set",
    "unexpected": "ballots of a technique outside `voters`", "stamp_jump": "stamps beyond max_stamp_jump",
    "malformed": "ballots that break the Ballot contract", "oversized": "ballots longer than max_ids",
    "two_sources": "ballots showing a second publisher under this name (two ballots for one stamp, or stamps "
                   "going back and forth)",
    "technique_limit": "ballots of new technique names dropped: as many as can be tracked are (set voters)",
    "dropped": "frames dropped with fewer than min_voters ballots", "evicted": "frames decided early (max_pending)",
    "resets": "stream jumps followed", "unseen": "frames no technique sent a ballot for (gaps in the stamps)",
    "fallback": "frames the rule refused, decided by fallback_rule", "refused": "frames no rule decided",
    "beyond_calibration": "frames whose ballots hold more ids than the calibration's K: set ballot_depth to it",
}


def latency_values(prefix: str, window: LatencyWindow) -> list[tuple[str, str]]:
    def ms(x: float) -> str:
        return f"{x * 1e3:.3f}" if window.count else "n/a"

    return [(f"{prefix}p50_ms", ms(window.percentile(50))), (f"{prefix}p99_ms", ms(window.percentile(99))),
            (f"{prefix}max_ms", ms(window.maximum)), (f"{prefix}samples", str(window.count))]


class VoterDiagnostics:
    """Builds the statuses of one report; remembers the totals of the previous one."""

    def __init__(self, node_name: str) -> None:
        self.node_name = node_name
        self._previous: dict[str, Counter] = {}

    def _problems(self, key: str, counts: Counter, problems: Sequence[str]) -> list[str]:
        before = self._previous.get(key, Counter())
        self._previous[key] = Counter(counts)
        return [f"{counts[p] - before[p]} {p} ({EXPLAIN[p]})" for p in problems if counts[p] > before[p]]

    def statuses(self, core: VoterCore, rule: str, complete: LatencyWindow, timed_out: LatencyWindow,
                 match_publishers: int = 1, match_subscribers: int = 0) -> list[Status]:
        out = []
        sync = core.sync
        techniques = sorted(set(sync.tracked) | set(sync.expected()))
        self._previous = {k: v for k, v in self._previous.items() if k in techniques or k == "<frames>"}
        for technique in techniques:
            counts = sync.counts.get(technique, Counter())
            recent = self._problems(technique, counts, TECHNIQUE_PROBLEMS)
            out.append(Status(status_name(self.node_name, BALLOTS_OF, technique), "WARN" if recent else "OK",
                              "; ".join(recent) if recent else "ok", technique,
                              tuple((k, str(counts[k])) for k in TECHNIQUE_COUNTS)))
        frames = Counter(sync.frames) + Counter({k: v for k, v in core.counts.items() if k in FRAME_PROBLEMS})
        recent = self._problems("<frames>", frames, FRAME_PROBLEMS)
        if match_publishers > 1:
            recent.append(f"{match_publishers} publishers on the match topic: another voter publishes there too")
        values = [(k, str(frames[k])) for k in FRAME_COUNTS + CORE_FRAME_COUNTS]
        values += [("pending", str(len(sync.pending))), ("rule", rule), ("reference_set", sync.reference_set),
                   ("reference_count", str(sync.reference_count)), ("pose_suppressed", str(core.counts["pose_suppressed"])),
               (MATCH_READERS, str(match_subscribers))]
        values += [("techniques_tracked", ", ".join(sorted(sync.tracked)))]
        values += latency_values("latency_", complete) + latency_values("timed_out_latency_", timed_out)
        values += latency_values("sequence_stage_", core.sequence_seconds)
        out.append(Status(status_name(self.node_name, DECISIONS), "WARN" if recent else "OK",
                          "; ".join(recent) if recent else f"rule {rule}", "voter", tuple(values)))
        return out
