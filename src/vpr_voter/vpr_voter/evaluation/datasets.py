"""Which of the bags given to vpr-evaluate form one dataset, and how one dataset's sources combine.

A bag carries frames (the header stamps of its ballots, or of its query images) and names a
reference set (its ballots', its map's, or, for a query bag, the map's of --map). Bags are one
dataset when they name the same reference set and carry the same frames: several ballots bags of
one dataset (their techniques are combined), or a dataset bag whose images the named techniques
run on beside ballots bags of the same queries. Bags naming different reference sets are different
datasets; so are bags of one map with disjoint frames (two query runs against the same map). Bags
of one reference set whose frames partly overlap are refused: nothing says which frames count.
The bags come read (`inputs.BagInput`); `load` gives one dataset's ballot table.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.evaluation.ballots import BallotTable, ballot_table
from vpr_voter.evaluation.compute import compute_ballots
from vpr_voter.evaluation.errors import EvaluationError
from vpr_voter.evaluation.inputs import BagInput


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


def scan(bag: BagInput, map_bag: BagInput | None = None) -> BagContents:
    """The ballots or query frames of `bag` and the reference set they are of (no image is decoded)."""
    if bag.has_ballots:
        stamps = {stamp_to_ns(msg.header.stamp) for msg in bag.ballots}
        sets = {str(msg.reference_set) for msg in bag.ballots}
        return BagContents(bag.path, True, False, ",".join(sorted(sets)), frozenset(stamps))
    reference_set = bag.first_reference_set() or (map_bag.first_reference_set() if map_bag is not None else "")
    return BagContents(bag.path, False, bag.has_images, reference_set,
                       frozenset(stamp_to_ns(msg.header.stamp) for _, _, msg in bag.images))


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


def plan(bags: Sequence[BagInput], map_bag: BagInput | None = None) -> list[Dataset] | None:
    """The datasets of `bags` when there are several; None when they form one dataset."""
    if len(bags) < 2:
        return None
    datasets = group([scan(b, map_bag) for b in bags])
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


def load(bags: Sequence[BagInput], techniques: list[str], k_max: int, progress: bool, strict: bool = True,
         reference: BagInput | None = None, params: dict[str, dict] | None = None,
         cache_dir: str | Path | None = None, depth: int = 0) -> BallotTable:
    """One dataset's ballots: those of its ballots bags (`ballots.ballot_table`), or those of `techniques`
    run on its dataset or query bag against its own map or `reference`, a map bag (`compute.compute_ballots`);
    with both, the named techniques the ballots lack are run on the first dataset bag and merged in
    (`merge`). `depth`: ids kept beyond K (see `ballots`)."""
    with_ballots = [b for b in bags if b.has_ballots]
    with_images = [b for b in bags if not b.has_ballots]
    if not with_ballots:
        if not techniques:
            raise EvaluationError(f"{bags[0].path} holds no ballots: name image techniques to run with --techniques "
                                  "(hog,sad,...)")
        return compute_ballots(bags[0], techniques, k_max, progress, strict, reference, params, cache_dir, depth=depth)
    table = ballot_table(with_ballots, k_max, strict, depth)
    if not techniques:
        return table
    missing = [t for t in techniques if t not in table.techniques]
    if not with_images or not missing:
        return table.select(techniques)
    computed = compute_ballots(with_images[0], missing, k_max, progress, strict, reference, params, cache_dir,
                               depth=depth)
    return merge(table.select([t for t in techniques if t in table.techniques]), computed, techniques)
