"""Ballots for the evaluator, as (F, N, K) arrays: those of ballots bags (here), or computed in-process
by running techniques on a dataset bag's images (`compute`). Ground truth from the bags'
/vpr/ground_truth: a frame's correct reference ids; an empty list is an off-map query (no reference is
correct: an answer to it is a false positive); a frame without a ground-truth message is unlabelled
(left out of every figure, and warned of). The bags come read (`inputs.BagInput`)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from vpr_msgs_py.ballot import validate_ballot
from vpr_msgs_py.dataset import BALLOT_TOPIC, query_index
from vpr_msgs_py.errors import InvalidBallotError
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.evaluation.errors import EvaluationError
from vpr_voter.evaluation.inputs import BagInput, Reads, read_bag


@dataclass(frozen=True)
class DamagedImage:
    """An image used as it decoded although its JPEG structure is broken (`vpr_msgs_py.images.jpeg_damage`):
    a query (index: its place in header-stamp order) or a reference (index: its reference id)."""

    bag: Path
    image: str
    index: int
    stamp_ns: int | None
    problem: str

    def name(self) -> str:
        return f"{self.image} {self.index}" + (f" (frame {self.stamp_ns} ns)" if self.stamp_ns is not None else "")

    def as_json(self) -> dict[str, object]:
        return {"bag": str(self.bag), "image": self.image, "index": self.index, "stamp_ns": self.stamp_ns,
                "problem": self.problem}


@dataclass
class BallotTable:
    techniques: list[str]
    stamps: np.ndarray  # (F,) int64, ascending
    ids: np.ndarray  # (F, N, K) int64, -1 padded
    scores: np.ndarray  # (F, N, K) float64
    reference_set: str
    reference_count: int
    truth: list[set[int]] | None  # per frame (empty: off-map, or unlabelled), or None without ground truth
    warnings: list[str]
    damaged_images: list[DamagedImage] = field(default_factory=list)
    labelled: np.ndarray | None = None  # (F,) bool: the frame has a ground-truth message (None: every frame has)

    def __post_init__(self) -> None:
        if self.labelled is None:
            self.labelled = np.full(len(self.stamps), self.truth is not None)

    @property
    def on_map(self) -> np.ndarray:
        """(F,) bool: labelled frames with a correct reference (the positives of accuracy and recall)."""
        return self.labelled & np.array([bool(t) for t in self.truth or [set()] * len(self.stamps)], bool)

    @property
    def off_map(self) -> np.ndarray:
        """(F,) bool: labelled frames whose ground truth is empty (no reference is correct: negatives)."""
        return self.labelled & ~self.on_map

    def counts(self) -> dict[str, int]:
        """Queries on the map, off it, and without ground truth (report.json `queries`)."""
        return {"on_map": int(self.on_map.sum()), "off_map": int(self.off_map.sum()),
                "without_ground_truth": int((~self.labelled).sum())}

    @property
    def k(self) -> int:
        """Ids kept per ballot (the largest K the table can report)."""
        return int(self.ids.shape[2])

    def top(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.ids[:, :, :k], self.scores[:, :, :k]

    def select(self, techniques: list[str]) -> "BallotTable":
        missing = [t for t in techniques if t not in self.techniques]
        if missing:
            raise EvaluationError(f"no ballots of {missing}; the bags have: {', '.join(self.techniques)}")
        index = [self.techniques.index(t) for t in techniques]
        return BallotTable(techniques, self.stamps, self.ids[:, index], self.scores[:, index], self.reference_set,
                           self.reference_count, self.truth, self.warnings, self.damaged_images, self.labelled)


def frame_name(stamp_ns: int) -> str:
    """A frame as the user can find it: its header stamp and, on the importer's grid, its query index."""
    index = query_index(stamp_ns)
    return f"frame {stamp_ns} ns" + (f" (query {index})" if index is not None else "")


def load_ballot_bags(bags: Sequence[Path], k_max: int, strict: bool = True, short_reads: Reads = None,
                     depth: int = 0) -> BallotTable:
    """`ballot_table` of the ballots bags at `bags`, each read once (`inputs.read_bag`)."""
    return ballot_table([read_bag(bag, short_reads) for bag in bags], k_max, strict, depth)


def ballot_table(bags: Sequence[BagInput], k_max: int, strict: bool = True, depth: int = 0) -> BallotTable:
    """Every Ballot on /vpr/ballots of the bags, frames keyed by header stamp, top max(`k_max`, `depth`) kept
    (`depth`: ids kept beyond the K reported, for recall@N; never refused, lowered to the longest ballot).

    Each ballot passes `validate_ballot` (the live voter's check); one that breaks it stops the load
    with the bag, frame, technique and problem. A technique's first non-empty ballot of a frame counts
    (an empty ballot is an abstention); later ones are reported as warnings. `k_max` beyond the
    longest ballot is refused when `strict` (a report would be labelled with a K the ballots do not
    have), else lowered to it.
    """
    per_frame: dict[int, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    truth: dict[int, set[int]] = {}
    reference_sets, reference_count, warnings = set(), 0, []
    duplicates = 0
    frame_sets = []
    for bag in bags:
        bag_frames = set()
        for msg in bag.ballots:
            stamp = stamp_to_ns(msg.header.stamp)
            ids, scores = np.asarray(msg.ids, np.int64), np.asarray(msg.scores, np.float64)
            try:
                validate_ballot(msg.technique, ids, scores, int(msg.reference_count))
            except InvalidBallotError as error:
                raise EvaluationError(f"{bag.path}: {frame_name(stamp)}: {error}; repair or re-record the bag "
                                      "(vpr-import ballots validates what it writes)") from error
            frame = per_frame.setdefault(stamp, {})
            if msg.technique in frame and (len(frame[msg.technique][0]) or not len(ids)):
                duplicates += 1
            else:
                frame[msg.technique] = (ids, scores)
            reference_sets.add(msg.reference_set)
            reference_count = max(reference_count, int(msg.reference_count))
            bag_frames.add(stamp)
        truth.update(bag.truth)
        frame_sets.append((bag.path, bag_frames))
    paths = ", ".join(str(bag.path) for bag in bags)
    if not per_frame:
        raise EvaluationError(f"no ballots on {BALLOT_TOPIC} in {paths}")
    counts = {len(f) for _, f in frame_sets if f}
    if len(counts) > 1:
        raise EvaluationError("the bags' query counts differ: " + ", ".join(f"{b}: {len(f)}" for b, f in frame_sets))
    if len(reference_sets) > 1:
        raise EvaluationError(f"the ballots name several reference sets: {sorted(reference_sets)}")
    longest = max(len(b[0]) for frame in per_frame.values() for b in frame.values())
    if not longest:
        raise EvaluationError(f"every ballot in {paths} is empty (an abstention): nothing to evaluate")
    if k_max > longest and strict:
        raise EvaluationError(f"--top-k {k_max} is beyond the ballots: the longest ballot in "
                              f"{paths} holds {longest} ids (K = {longest}); "
                              f"choose K from 1 to {longest}")
    if duplicates:
        warnings.append(f"{duplicates} ballots repeat a technique's ballot of the same frame; the first was used")
    k, reported = min(max(k_max, depth), longest), min(k_max, longest)
    techniques = sorted({t for frame in per_frame.values() for t in frame})
    for technique in techniques:
        own = max(len(frame[technique][0]) for frame in per_frame.values() if technique in frame)
        if own < reported:
            warnings.append(f"the ballots of {technique} hold at most {own} ids: at K = {reported} they rank only those")
    stamps = np.array(sorted(per_frame), np.int64)
    ids = np.full((len(stamps), len(techniques), k), -1, np.int64)
    scores = np.zeros(ids.shape)
    for f, stamp in enumerate(stamps):
        for n, technique in enumerate(techniques):
            if technique in per_frame[stamp]:
                b_ids, b_scores = per_frame[stamp][technique]
                ids[f, n, : min(k, len(b_ids))] = b_ids[:k]
                scores[f, n, : min(k, len(b_ids))] = b_scores[:k]
            else:
                warnings.append(f"{frame_name(int(stamp))}: no ballot of {technique}")
    frame_truth, labelled, more = labelled_truth(truth, stamps)
    return BallotTable(techniques, stamps, ids, scores, reference_sets.pop(), reference_count, frame_truth,
                       warnings + more, labelled=labelled)


def labelled_truth(truth: dict[int, set[int]], stamps: np.ndarray) -> tuple[list[set[int]] | None, np.ndarray, list[str]]:
    """Per frame: its ground truth (empty when it has none), whether it has a ground-truth message, and the
    warning for frames without one (None and no warning when no frame has ground truth)."""
    labelled = np.array([int(s) in truth for s in stamps], bool)
    if not truth:
        return None, labelled, []
    missing = int((~labelled).sum())
    warning = [f"{missing} frames have no ground truth message; they are left out of every figure (an empty "
               "ground truth is an off-map query: a negative)"] if missing else []
    return [truth.get(int(s), set()) for s in stamps], labelled, warning
