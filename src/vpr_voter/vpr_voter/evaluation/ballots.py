"""Ballots for the evaluator, as (F, N, K) arrays: read from ballots bags, or computed in-process
by running techniques on a dataset bag's images. Ground truth from the bags' /vpr/ground_truth: a
frame's correct reference ids; an empty list is an off-map query (no reference is correct: an answer
to it is a false positive); a frame without a ground-truth message is unlabelled (left out of every
figure, and warned of).
`short_reads` (vpr-evaluate --allow-partial): where bags read short are recorded instead of refused
(see `vpr_msgs_py.bags.read_messages`)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vpr_msgs_py.ballot import validate_ballot
from vpr_msgs_py.bags import BagError, ShortRead, ShortReads, is_bag, read_messages, topics_of
from vpr_msgs_py.dataset import BALLOT_TOPIC, GROUND_TRUTH_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC, query_index
from vpr_msgs_py.errors import InvalidBallotError
from vpr_msgs_py.stamps import stamp_to_ns


class EvaluationError(RuntimeError):
    """Input the evaluator cannot use; the message names the file and the problem."""


Reads = ShortReads | list[ShortRead] | None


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


def read_truth(bag: Path, short_reads: Reads = None) -> dict[int, set[int]]:
    return {stamp_to_ns(m.header.stamp): set(int(i) for i in m.correct_ids)
            for _, _, m in read_messages(bag, [GROUND_TRUTH_TOPIC], short_reads)}


def frame_name(stamp_ns: int) -> str:
    """A frame as the user can find it: its header stamp and, on the importer's grid, its query index."""
    index = query_index(stamp_ns)
    return f"frame {stamp_ns} ns" + (f" (query {index})" if index is not None else "")


def load_ballot_bags(bags: list[Path], k_max: int, strict: bool = True, short_reads: Reads = None,
                     depth: int = 0) -> BallotTable:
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
        try:
            for topic, _, msg in read_messages(bag, [BALLOT_TOPIC, GROUND_TRUTH_TOPIC], short_reads):
                stamp = stamp_to_ns(msg.header.stamp)
                if topic == GROUND_TRUTH_TOPIC:
                    truth[stamp] = set(int(i) for i in msg.correct_ids)
                    continue
                ids, scores = np.asarray(msg.ids, np.int64), np.asarray(msg.scores, np.float64)
                try:
                    validate_ballot(msg.technique, ids, scores, int(msg.reference_count))
                except InvalidBallotError as error:
                    raise EvaluationError(f"{bag}: {frame_name(stamp)}: {error}; repair or re-record the bag "
                                          "(vpr-import ballots validates what it writes)") from error
                frame = per_frame.setdefault(stamp, {})
                if msg.technique in frame and (len(frame[msg.technique][0]) or not len(ids)):
                    duplicates += 1
                else:
                    frame[msg.technique] = (ids, scores)
                reference_sets.add(msg.reference_set)
                reference_count = max(reference_count, int(msg.reference_count))
                bag_frames.add(stamp)
        except BagError as error:
            raise EvaluationError(str(error)) from error
        frame_sets.append((bag, bag_frames))
    if not per_frame:
        raise EvaluationError(f"no ballots on {BALLOT_TOPIC} in {', '.join(map(str, bags))}")
    counts = {len(f) for _, f in frame_sets if f}
    if len(counts) > 1:
        raise EvaluationError("the bags' query counts differ: " + ", ".join(f"{b}: {len(f)}" for b, f in frame_sets))
    if len(reference_sets) > 1:
        raise EvaluationError(f"the ballots name several reference sets: {sorted(reference_sets)}")
    longest = max(len(b[0]) for frame in per_frame.values() for b in frame.values())
    if not longest:
        raise EvaluationError(f"every ballot in {', '.join(map(str, bags))} is empty (an abstention): nothing to evaluate")
    if k_max > longest and strict:
        raise EvaluationError(f"--top-k {k_max} is beyond the ballots: the longest ballot in "
                              f"{', '.join(map(str, bags))} holds {longest} ids (K = {longest}); "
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


def compute_ballots(bag: Path, techniques: list[str], k_max: int, progress: bool = True, strict: bool = True,
                    reference: Path | None = None, params: dict[str, dict] | None = None,
                    cache_dir: str | Path | None = None, timings: dict[str, float] | None = None,
                    short_reads: Reads = None, depth: int = 0) -> BallotTable:
    """Run image techniques in-process on a dataset or query bag (its queries against its own map, or
    against `reference`, a map bag), top max(`k_max`, `depth`) kept; `k_max` beyond the reference count is
    refused when `strict`, else lowered to it (`depth`, ids kept for recall@N, is lowered to it). `params`: {technique: {parameter: value}}; `cache_dir`: the
    descriptor cache (None: the default, "": none); `timings`, when given, receives each technique's
    mean compute time per query (s); see `compute`. Damaged JPEGs (see `DamagedImage`) are used as they
    decode and listed in the table's `damaged_images`."""
    from vpr_msgs_py.images import ImageError
    from vpr_technique_nodes.reference import load_reference
    from vpr_technique_nodes.technique import TechniqueError
    from vpr_voter.evaluation.compute import check_techniques, run_techniques
    from vpr_msgs_py.dataset import REFERENCE_TOPIC
    from vpr_msgs_py.dataset_bags import read_query_frames, read_reference_map

    if not ({QUERY_TOPIC, QUERY_COMPRESSED_TOPIC} & set(topics_of(bag))):
        raise EvaluationError(f"{bag} has neither ballots nor query images")
    if reference is None and REFERENCE_TOPIC not in topics_of(bag):
        raise EvaluationError(f"{bag} holds queries but no map: name the map bag with --map MAP_BAG")
    source = reference or bag
    try:
        if is_bag(source):  # read here rather than by load_reference, which does not name damaged images
            found = read_reference_map(source, short_reads=short_reads)
            refs_name, refs_images = found.reference_set, found.images
            damaged = [DamagedImage(Path(source), "reference", i, None, p) for i, p in found.damaged.items()]
        else:
            refs = load_reference(source)
            refs_name, refs_images, damaged = refs.name, refs.images, []
    except BagError as error:
        raise EvaluationError(f"cannot load the reference set from {source}: {error}") from error
    except TechniqueError as error:
        raise EvaluationError(str(error)) from error
    try:
        queries = read_query_frames(bag, short_reads)
    except (BagError, ImageError) as error:
        raise EvaluationError(str(error)) from error
    frames = [(f.stamp_ns, f.frame_id, f.image) for f in queries]
    damaged += [DamagedImage(bag, "query", i, f.stamp_ns, f.damage) for i, f in enumerate(queries) if f.damage]
    if k_max > len(refs_images) and strict:
        raise EvaluationError(f"--top-k {k_max} is beyond the reference set of {bag}: it has {len(refs_images)} "
                              f"references; choose K from 1 to {len(refs_images)}")
    if not frames:
        raise EvaluationError(f"{bag} has no query images on {QUERY_TOPIC} or {QUERY_COMPRESSED_TOPIC}")
    stamps = np.array([f[0] for f in frames], np.int64)
    images = [f[2] for f in frames]
    k = min(max(k_max, depth), len(refs_images))
    check_techniques(techniques)
    computed = run_techniques(techniques, params or {}, refs_images, images, stamps, k, progress, cache_dir)
    ids = np.stack([c.ids for c in computed], axis=1)
    if timings is not None:
        timings.update({name: c.seconds_per_query for name, c in zip(techniques, computed)})
    scores = np.stack([c.scores for c in computed], axis=1)
    truth, labelled, warnings = labelled_truth(read_truth(bag, short_reads), stamps)
    return BallotTable(techniques, stamps, ids, scores, refs_name, len(refs_images), truth, warnings, damaged, labelled)
