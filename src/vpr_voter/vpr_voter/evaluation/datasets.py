"""Which of the bags given to vpr-evaluate form one dataset, and how one dataset's sources combine.

A bag carries frames (the header stamps of its ballots, or of its query images) and names a
reference set (its ballots', its map's, or, for a query bag, the map's of --map). Bags are one
dataset when they name the same reference set and carry the same frames: several ballots bags of
one dataset (their techniques are combined), or a dataset bag whose images the named techniques
run on beside ballots bags of the same queries. Bags naming different reference sets are different
datasets; so are bags of one map with disjoint frames (two query runs against the same map). Bags
of one reference set whose frames partly overlap are refused: nothing says which frames count.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vpr_msgs_py.bags import BagError, read_messages, topics_of
from vpr_msgs_py.dataset import BALLOT_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC, REFERENCE_TOPIC
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.evaluation.ballots import BallotTable, EvaluationError, Reads


@dataclass(frozen=True)
class BagContents:
    """What a bag holds, as far as grouping needs: ballots or query images, its reference set, its frames."""

    path: Path
    ballots: bool
    images: bool
    reference_set: str
    stamps: frozenset[int]


@dataclass
class Dataset:
    """The bags of one dataset and the name its report goes under."""

    name: str
    reference_set: str
    bags: list[Path] = field(default_factory=list)


def _first_reference_set(bag: Path, short_reads: Reads = None) -> str:
    for _, _, msg in read_messages(bag, [REFERENCE_TOPIC], short_reads):
        return str(msg.reference_set)
    return ""


def scan(bag: Path, map_bag: Path | None = None, short_reads: Reads = None) -> BagContents:
    """The ballots or query frames of `bag` and the reference set they are of (no image is decoded)."""
    topics = topics_of(bag)
    if BALLOT_TOPIC in topics:
        stamps, sets = set(), set()
        for _, _, msg in read_messages(bag, [BALLOT_TOPIC], short_reads):
            stamps.add(stamp_to_ns(msg.header.stamp))
            sets.add(str(msg.reference_set))
        return BagContents(bag, True, False, ",".join(sorted(sets)), frozenset(stamps))
    image_topics = [t for t in (QUERY_TOPIC, QUERY_COMPRESSED_TOPIC) if t in topics]
    stamps = ({stamp_to_ns(msg.header.stamp) for _, _, msg in read_messages(bag, image_topics, short_reads)}
              if image_topics else set())
    reference_set = _first_reference_set(bag, short_reads) if REFERENCE_TOPIC in topics else ""
    if not reference_set and map_bag is not None:
        reference_set = _first_reference_set(map_bag, short_reads)
    return BagContents(bag, False, bool(image_topics), reference_set, frozenset(stamps))


def _describe(contents: BagContents) -> str:
    return f"{contents.path}: {len(contents.stamps)} frames"


def group(contents: list[BagContents]) -> list[Dataset]:
    """The datasets the bags form (see the module's rule), in the order of their first bag."""
    groups: list[tuple[Dataset, BagContents]] = []
    for bag in contents:
        home = None
        for dataset, first in groups:
            if first.reference_set != bag.reference_set or not (first.stamps & bag.stamps):
                continue
            if first.stamps != bag.stamps:
                shared = len(first.stamps & bag.stamps)
                raise EvaluationError(
                    f"the bags' query counts differ: {_describe(first)}, {_describe(bag)} ({shared} shared); they "
                    f"name the same reference set {bag.reference_set!r}, so they are taken as one dataset, whose bags "
                    "must carry the same frames (bags of different datasets name different reference sets)")
            home = dataset
        if home is None:
            groups.append((Dataset("", bag.reference_set, [bag.path]), bag))
        else:
            home.bags.append(bag.path)
    datasets = [d for d, _ in groups]
    _name(datasets)
    return datasets


def _name(datasets: list[Dataset]) -> None:
    """Folder names: the reference set's first part ("corridor/ref" -> "corridor"), or the first bag's
    name where several datasets share a reference set; made unique."""
    shared = {d.reference_set for d in datasets if sum(e.reference_set == d.reference_set for e in datasets) > 1}
    used: set[str] = set()
    for d in datasets:
        base = d.bags[0].name if d.reference_set in shared or not d.reference_set else d.reference_set.split("/")[0]
        base = re.sub(r"[^A-Za-z0-9_.-]+", "_", base).strip("._") or "dataset"
        name, n = base, 2
        while name in used:
            name, n = f"{base}-{n}", n + 1
        used.add(name)
        d.name = name


def plan(bags: list[Path], map_bag: Path | None = None, short_reads: Reads = None) -> list[Dataset] | None:
    """The datasets of `bags` when there are several; None when they form one dataset (or a bag cannot
    be read, which the single-dataset path then reports as it always does)."""
    if len(bags) < 2:
        return None
    try:
        contents = [scan(b, map_bag, short_reads) for b in bags]
    except (BagError, OSError):
        return None
    datasets = group(contents)
    return datasets if len(datasets) > 1 else None


def merge(ballots: BallotTable, computed: BallotTable, order: list[str]) -> BallotTable:
    """One dataset's ballots from ballots bags and from techniques computed on its images, techniques
    in `order`; both must be of the same reference set and the same frames."""
    if ballots.reference_set != computed.reference_set:
        raise EvaluationError(f"the ballots bags are of {ballots.reference_set!r} but the dataset bag's map is "
                              f"{computed.reference_set!r}: the techniques would rank different maps")
    if not np.array_equal(ballots.stamps, computed.stamps):
        raise EvaluationError(f"the ballots bags carry {len(ballots.stamps)} frames and the dataset bag {len(computed.stamps)}"
                              f" queries ({len(np.intersect1d(ballots.stamps, computed.stamps))} shared): they must be "
                              "the same frames")
    k = max(ballots.k, computed.k)

    def padded(table: BallotTable) -> tuple[np.ndarray, np.ndarray]:
        extra = k - table.k
        return (np.pad(table.ids, ((0, 0), (0, 0), (0, extra)), constant_values=-1),
                np.pad(table.scores, ((0, 0), (0, 0), (0, extra))))

    (b_ids, b_scores), (c_ids, c_scores) = padded(ballots), padded(computed)
    source: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for n, t in enumerate(ballots.techniques):
        source[t] = (b_ids[:, n], b_scores[:, n])
    for n, t in enumerate(computed.techniques):
        source[t] = (c_ids[:, n], c_scores[:, n])
    ids = np.stack([source[t][0] for t in order], axis=1)
    scores = np.stack([source[t][1] for t in order], axis=1)
    warnings = list(ballots.warnings) + list(computed.warnings)
    truth, labelled = (ballots.truth, ballots.labelled) if ballots.truth is not None else (computed.truth, computed.labelled)
    if ballots.truth is not None and computed.truth is not None and ballots.truth != computed.truth:
        differ = sum(a != b for a, b in zip(ballots.truth, computed.truth))
        warnings.append(f"the ground truth of the ballots bags and of the dataset bag differ on {differ} frames; "
                        "the ballots bags' is used")
    return BallotTable(list(order), ballots.stamps, ids, scores, ballots.reference_set,
                       max(ballots.reference_count, computed.reference_count), truth, warnings,
                       ballots.damaged_images + computed.damaged_images, labelled)


def load_mixed(ballots: BallotTable, image_bag: Path, techniques: list[str], compute: Any) -> BallotTable:
    """The named techniques of one dataset: those in the ballots bags from there, the others computed
    on `image_bag`'s images by `compute(bag, names)` (a BallotTable)."""
    missing = [t for t in techniques if t not in ballots.techniques]
    if not missing:
        return ballots.select(techniques)
    return merge(ballots.select([t for t in techniques if t in ballots.techniques]), compute(image_bag, missing), techniques)
