"""Ballots for the evaluator, as (F, N, K) arrays: read from ballots bags, or computed in-process
by running techniques on a dataset bag's images. Ground truth from the bags' /vpr/ground_truth."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagError, read_messages, topics_of
from vpr_msgs_py.dataset import BALLOT_TOPIC, GROUND_TRUTH_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC
from vpr_msgs_py.stamps import stamp_to_ns


class EvaluationError(RuntimeError):
    """Input the evaluator cannot use; the message names the file and the problem."""


@dataclass
class BallotTable:
    techniques: list[str]
    stamps: np.ndarray  # (F,) int64, ascending
    ids: np.ndarray  # (F, N, K) int64, -1 padded
    scores: np.ndarray  # (F, N, K) float64
    reference_set: str
    reference_count: int
    truth: list[set[int]] | None  # per frame, or None without ground truth
    warnings: list[str]

    def top(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.ids[:, :, :k], self.scores[:, :, :k]

    def select(self, techniques: list[str]) -> "BallotTable":
        missing = [t for t in techniques if t not in self.techniques]
        if missing:
            raise EvaluationError(f"no ballots of {missing}; the bags have: {', '.join(self.techniques)}")
        index = [self.techniques.index(t) for t in techniques]
        return BallotTable(techniques, self.stamps, self.ids[:, index], self.scores[:, index], self.reference_set,
                           self.reference_count, self.truth, self.warnings)


def read_truth(bag: Path) -> dict[int, set[int]]:
    return {stamp_to_ns(m.header.stamp): set(int(i) for i in m.correct_ids)
            for _, _, m in read_messages(bag, [GROUND_TRUTH_TOPIC])}


def load_ballot_bags(bags: list[Path], k_max: int) -> BallotTable:
    """Every Ballot on /vpr/ballots of the bags, frames keyed by header stamp."""
    per_frame: dict[int, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    truth: dict[int, set[int]] = {}
    reference_sets, reference_count, warnings = set(), 0, []
    frame_sets = []
    for bag in bags:
        bag_frames = set()
        try:
            for topic, _, msg in read_messages(bag, [BALLOT_TOPIC, GROUND_TRUTH_TOPIC]):
                stamp = stamp_to_ns(msg.header.stamp)
                if topic == GROUND_TRUTH_TOPIC:
                    truth[stamp] = set(int(i) for i in msg.correct_ids)
                    continue
                ids = np.asarray(msg.ids, np.int64)
                if msg.reference_count and len(ids) and ids.max() >= msg.reference_count:
                    raise EvaluationError(f"{bag}: a ballot of {msg.technique} names reference id {int(ids.max())}, "
                                          f"outside its reference set of {msg.reference_count}")
                per_frame.setdefault(stamp, {})[msg.technique] = (ids, np.asarray(msg.scores, np.float64))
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
    techniques = sorted({t for frame in per_frame.values() for t in frame})
    stamps = np.array(sorted(per_frame), np.int64)
    k = min(k_max, max(len(b[0]) for frame in per_frame.values() for b in frame.values()))
    ids = np.full((len(stamps), len(techniques), k), -1, np.int64)
    scores = np.zeros(ids.shape)
    for f, stamp in enumerate(stamps):
        for n, technique in enumerate(techniques):
            if technique in per_frame[stamp]:
                b_ids, b_scores = per_frame[stamp][technique]
                ids[f, n, : min(k, len(b_ids))] = b_ids[:k]
                scores[f, n, : min(k, len(b_ids))] = b_scores[:k]
            else:
                warnings.append(f"frame {stamp}: no ballot of {technique}")
    frame_truth = None
    if truth:
        missing = [s for s in stamps if s not in truth]
        if missing:
            warnings.append(f"{len(missing)} frames have no ground truth; they count as unmatched")
        frame_truth = [truth.get(int(s), set()) for s in stamps]
    return BallotTable(techniques, stamps, ids, scores, reference_sets.pop(), reference_count, frame_truth, warnings)


def compute_ballots(bag: Path, techniques: list[str], k_max: int, progress: bool = True) -> BallotTable:
    """Run image techniques in-process on a dataset bag (its queries against its reference map)."""
    from tqdm import tqdm

    from vpr_technique_nodes import registry
    from vpr_technique_nodes.reference import load_reference
    from vpr_technique_nodes.technique import Query, TechniqueError
    from vpr_voter.player import query_frames

    if not ({QUERY_TOPIC, QUERY_COMPRESSED_TOPIC} & set(topics_of(bag))):
        raise EvaluationError(f"{bag} has neither ballots nor query images")
    try:
        refs = load_reference(bag)
        frames = query_frames(bag)
    except (TechniqueError, BagError) as error:
        raise EvaluationError(str(error)) from error
    stamps = np.array([f[0] for f in frames], np.int64)
    images = [f[2] for f in frames]
    k = min(k_max, len(refs.images))
    ids = np.full((len(frames), len(techniques), k), -1, np.int64)
    scores = np.zeros(ids.shape)
    for n, name in enumerate(techniques):
        if name == "precomputed":
            raise EvaluationError("precomputed replays recorded results: evaluate its ballots bag instead")
        try:
            technique = registry.create(name)
        except TechniqueError as error:
            raise EvaluationError(f"cannot run {name} in-process: {error}") from error
        technique.fit(refs.images)
        for f, image in enumerate(tqdm(images, desc=name, disable=not progress, leave=False)):
            ranking = technique.rank(Query(image, int(stamps[f])), k)
            ids[f, n, : len(ranking.ids)] = ranking.ids
            scores[f, n, : len(ranking.ids)] = ranking.scores
    truth_map = read_truth(bag)
    truth = [truth_map.get(int(s), set()) for s in stamps] if truth_map else None
    return BallotTable(techniques, stamps, ids, scores, refs.name, len(refs.images), truth, [])
