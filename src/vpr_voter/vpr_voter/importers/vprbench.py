"""VPR-Bench folders into bags: the dataset (images, ground truth) and precomputed similarity matrices.

A VPR-Bench dataset is `query/`, `ref/` and `ground_truth_new.npy` ((Q, 2) object array, row q =
[q, correct reference ids]); VPR-Bench numbers images by `int(stem)`, so they are read in natural order
(`0.jpg, 1.jpg, ..., 10.jpg`), never text order, or query i would meet another query's ground truth.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vpr_msgs_py.bags import BagWriter
from vpr_msgs_py.ballot import BallotData
from vpr_msgs_py.convert import ballot_to_bag
from vpr_msgs_py.dataset import (BALLOT_TOPIC, GROUND_TRUTH_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC,
                                 REFERENCE_TOPIC, query_stamp_ns, reference_stamp_ns)
from vpr_msgs_py.images import encode_rgb8
from vpr_msgs_py.numeric_pickle import RefusedPickle, load_npy
from vpr_technique_nodes.precomputed import load_vpr_bench_matrix
from vpr_technique_nodes.technique import TechniqueError, top_k as rank_top_k
from vpr_voter.importers import messages
from vpr_voter.importers.errors import DatasetImportError, ImportSummary
from vpr_voter.importers.files import check_images, decoded, image_files, image_format
from vpr_voter.importers.output import check_new_output, staged_bag


def load_ground_truth(path: Path) -> list[list[int]]:
    """Per query, the correct reference ids of a VPR-Bench ground_truth_new.npy (read by
    `vpr_msgs_py.numeric_pickle.load_npy`: arrays of numbers only, no code of the file is run)."""
    try:
        rows = load_npy(path)
        return [[int(i) for i in np.atleast_1d(row[1])] for row in rows]
    except RefusedPickle as error:
        raise DatasetImportError(f"{error}; that is not a VPR-Bench ground truth") from error
    except Exception as error:  # noqa: BLE001 - any unreadable file gets the same advice
        raise DatasetImportError(f"cannot read ground truth {path}: {error}") from error


def check_truth(truth: list[list[int]], references: int, source: Path, queries: int) -> None:
    """One row per query, every id a reference of the map; else the first bad row is named."""
    if len(truth) != queries:
        raise DatasetImportError(f"{source} has {len(truth)} rows but there are {queries} queries")
    for q, row in enumerate(truth):
        bad = [i for i in row if not 0 <= i < references]
        if bad:
            raise DatasetImportError(f"{source}: row {q} names reference id {bad[0]}, but the map has {references} "
                                     f"references (ids 0..{references - 1}); fix the ground truth or the reference folder")


def write_truth(bag: BagWriter, stamp: int, index: int, reference_set: str, correct: list[int]) -> None:
    """One vpr_msgs/GroundTruth of query `index`, stamped (header and log time) like its image."""
    bag.write(GROUND_TRUTH_TOPIC, "vpr_msgs/msg/GroundTruth",
              messages.ground_truth(bag.types, stamp, index, reference_set, correct), stamp)


def import_dataset(dataset: Path, out: Path, name: str, raw: bool = False) -> ImportSummary:
    """VPR-Bench folder -> dataset bag: the references (1 ms apart) just before the queries (10 Hz grid)."""
    dataset, out = Path(dataset), Path(out)
    check_new_output(out)
    summary = ImportSummary()
    queries, refs = image_files(dataset / "query", summary.notes), image_files(dataset / "ref", summary.notes)
    truth_file = dataset / "ground_truth_new.npy"
    truth = load_ground_truth(truth_file) if truth_file.exists() else None
    if truth is not None:
        check_truth(truth, len(refs), truth_file, len(queries))
    check_images(refs + queries)
    reference_set = f"{name}/ref"
    with staged_bag(out) as target, BagWriter(target) as bag:
        t = bag.types
        for ref_id, path in enumerate(refs):
            stamp = reference_stamp_ns(ref_id, len(refs))
            hdr = messages.header(t, stamp, "map")
            if raw:
                msg = messages.reference_image(t, hdr, reference_set, ref_id, image=_raw(t, hdr, path))
            else:
                msg = messages.reference_image(t, hdr, reference_set, ref_id, compressed=_compressed(t, hdr, path))
            bag.write(REFERENCE_TOPIC, "vpr_msgs/msg/ReferenceImage", msg, stamp)
        for index, path in enumerate(queries):
            stamp = query_stamp_ns(index)
            hdr = messages.header(t, stamp, "camera")
            if raw:
                bag.write(QUERY_TOPIC, "sensor_msgs/msg/Image", _raw(t, hdr, path), stamp)
            else:
                bag.write(QUERY_COMPRESSED_TOPIC, "sensor_msgs/msg/CompressedImage", _compressed(t, hdr, path), stamp)
            if truth is not None:
                write_truth(bag, stamp, index, reference_set, truth[index])
    summary.counts.update(queries=len(queries), references=len(refs), ground_truth=0 if truth is None else len(truth))
    return summary


def _raw(types, hdr, path: Path):
    image = decoded(path)
    if image.dtype != np.uint8 or (image.ndim == 3 and image.shape[2] != 3):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    encoding, height, width, step, data = encode_rgb8(image)
    return messages.raw_image(types, hdr, encoding, height, width, step, data)


def _compressed(types, hdr, path: Path):
    return messages.compressed_image(types, hdr, image_format(path), path.read_bytes())


def import_ballots(precomputed: Path, out: Path, top_k: int, techniques: list[str] | None,
                   ground_truth: Path | None, name: str) -> ImportSummary:
    """VPR-Bench precomputed matrices -> ballots bag: each technique's top-K per query, on the query grid."""
    precomputed, out = Path(precomputed), Path(out)
    if top_k < 1:
        raise DatasetImportError(f"--top-k {top_k}: a ballot needs at least one id; choose K >= 1 (e.g. 20)")
    check_new_output(out)
    available = sorted(p.name for p in precomputed.iterdir() if (p / "precomputed_data_corrected.npy").is_file()) \
        if precomputed.is_dir() else []
    chosen = techniques or available
    missing = [t for t in chosen if t not in available]
    if missing or not chosen:
        raise DatasetImportError(f"{precomputed}: no precomputed matrix for {missing or 'any technique'}; "
                                 f"found: {', '.join(available) or 'none'}")
    try:
        matrices = {t: load_vpr_bench_matrix(precomputed / t / "precomputed_data_corrected.npy") for t in chosen}
    except TechniqueError as error:
        raise DatasetImportError(str(error)) from error
    shapes = {m.shape for m in matrices.values()}
    if len(shapes) != 1:
        raise DatasetImportError(f"{precomputed}: the techniques' matrices differ in shape: "
                                 f"{ {t: m.shape for t, m in matrices.items()} }")
    queries, references = shapes.pop()
    truth = load_ground_truth(ground_truth) if ground_truth else None
    if truth is not None:
        check_truth(truth, references, ground_truth, queries)
    reference_set = f"{name}/ref"
    with staged_bag(out) as target, BagWriter(target) as bag:
        for index in range(queries):
            stamp = query_stamp_ns(index)
            for technique in chosen:
                ranking = rank_top_k(matrices[technique][index], top_k)
                ballot = BallotData(stamp, technique, reference_set, ranking.ids, ranking.scores,
                                    reference_count=references, frame_id="camera")
                bag.write(BALLOT_TOPIC, "vpr_msgs/msg/Ballot", ballot_to_bag(ballot, bag.store), stamp)
            if truth is not None:
                write_truth(bag, stamp, index, reference_set, truth[index])
    return ImportSummary({"queries": queries, "techniques": len(chosen), "top_k": top_k})
