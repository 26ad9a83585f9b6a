"""`vpr-import`: turn a VPR-Bench dataset into a rosbag2 MCAP bag (the layout of `vpr_msgs_py.dataset`).

    vpr-import dataset DATASET_DIR OUT_BAG [--name corridor] [--raw]
        query/*.jpg -> /vpr/query/image/compressed (or /vpr/query/image, rgb8, with --raw),
        ref/*.jpg -> /vpr/reference/image, ground_truth_new.npy -> /vpr/ground_truth
    vpr-import ballots PRECOMPUTED_DIR OUT_BAG --top-k 20 [--techniques A,B] [--ground-truth GT.npy]
        each technique's similarity matrix -> one vpr_msgs/Ballot per technique per query on /vpr/ballots
        (no images needed), with the same stamps as the dataset bag's queries.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagError, BagWriter
from vpr_msgs_py.dataset import (BALLOT_TOPIC, GROUND_TRUTH_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC,
                                 REFERENCE_START_NS, REFERENCE_TOPIC, query_stamp_ns)
from vpr_msgs_py.images import encode_rgb8
from vpr_msgs_py.stamps import ns_to_stamp

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


class ImportError_(RuntimeError):
    """The dataset cannot be imported; the message names the file and the problem."""


def load_ground_truth(path: Path) -> list[list[int]]:
    """Per query, the correct reference ids of a VPR-Bench ground_truth_new.npy."""
    try:
        rows = np.load(path, allow_pickle=True, encoding="latin1")
        return [[int(i) for i in np.atleast_1d(row[1])] for row in rows]
    except Exception as error:  # noqa: BLE001
        raise ImportError_(f"cannot read ground truth {path}: {error}") from error


def image_files(folder: Path) -> list[Path]:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES) if folder.is_dir() else []
    if not files:
        raise ImportError_(f"{folder} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    return files


def header(types, stamp_ns: int, frame_id: str):
    sec, nanosec = ns_to_stamp(stamp_ns)
    return types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                        frame_id=frame_id)


def raw_image(types, hdr, image_bgr):
    encoding, height, width, step, data = encode_rgb8(image_bgr)
    return types["sensor_msgs/msg/Image"](header=hdr, height=height, width=width, encoding=encoding,
                                          is_bigendian=0, step=step, data=data)


def compressed_image(types, hdr, path: Path):
    fmt = "jpeg" if path.suffix.lower() in (".jpg", ".jpeg") else "png"
    return types["sensor_msgs/msg/CompressedImage"](header=hdr, format=fmt,
                                                    data=np.frombuffer(path.read_bytes(), np.uint8))


def empty_image(types, hdr):
    return types["sensor_msgs/msg/Image"](header=hdr, height=0, width=0, encoding="", is_bigendian=0, step=0,
                                          data=np.zeros(0, np.uint8))


def import_dataset(dataset: Path, out: Path, name: str, raw: bool = False) -> dict[str, int]:
    import cv2

    queries, refs = image_files(dataset / "query"), image_files(dataset / "ref")
    truth = load_ground_truth(dataset / "ground_truth_new.npy") if (dataset / "ground_truth_new.npy").exists() else None
    if truth is not None and len(truth) != len(queries):
        raise ImportError_(f"{dataset}/ground_truth_new.npy has {len(truth)} rows but {len(queries)} query images")
    reference_set = f"{name}/ref"
    with BagWriter(out) as bag:
        t = bag.types
        for ref_id, path in enumerate(refs):
            stamp = REFERENCE_START_NS + ref_id * 1_000_000
            hdr = header(t, stamp, "map")
            pose = t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                               orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
            if raw:
                image, packed = raw_image(t, hdr, cv2.imread(str(path))), compressed_image(t, hdr, path)
                packed.data, packed.format = np.zeros(0, np.uint8), ""
            else:
                image, packed = empty_image(t, hdr), compressed_image(t, hdr, path)
            msg = t["vpr_msgs/msg/ReferenceImage"](header=hdr, reference_set=reference_set, reference_id=ref_id,
                                                   image=image, compressed_image=packed, pose_valid=False, pose=pose)
            bag.write(REFERENCE_TOPIC, "vpr_msgs/msg/ReferenceImage", msg, stamp)
        for index, path in enumerate(queries):
            stamp = query_stamp_ns(index)
            hdr = header(t, stamp, "camera")
            if raw:
                bag.write(QUERY_TOPIC, "sensor_msgs/msg/Image", raw_image(t, hdr, cv2.imread(str(path))), stamp)
            else:
                bag.write(QUERY_COMPRESSED_TOPIC, "sensor_msgs/msg/CompressedImage", compressed_image(t, hdr, path), stamp)
            if truth is not None:
                write_truth(bag, stamp, index, reference_set, truth[index])
    return {"queries": len(queries), "references": len(refs), "ground_truth": 0 if truth is None else len(truth)}


def write_truth(bag: BagWriter, stamp: int, index: int, reference_set: str, correct: list[int]) -> None:
    t = bag.types
    msg = t["vpr_msgs/msg/GroundTruth"](header=header(t, stamp, "camera"), query_index=index,
                                        reference_set=reference_set, correct_ids=np.asarray(correct, np.uint32))
    bag.write(GROUND_TRUTH_TOPIC, "vpr_msgs/msg/GroundTruth", msg, stamp)


def import_ballots(precomputed: Path, out: Path, top_k: int, techniques: list[str] | None,
                   ground_truth: Path | None, name: str) -> dict[str, int]:
    from vpr_msgs_py.ballot import BallotData
    from vpr_msgs_py.convert import ballot_to_bag
    from vpr_technique_nodes.precomputed import load_vpr_bench_matrix
    from vpr_technique_nodes.technique import top_k as rank_top_k

    available = sorted(p.name for p in precomputed.iterdir() if (p / "precomputed_data_corrected.npy").is_file()) \
        if precomputed.is_dir() else []
    chosen = techniques or available
    missing = [t for t in chosen if t not in available]
    if missing or not chosen:
        raise ImportError_(f"{precomputed}: no precomputed matrix for {missing or 'any technique'}; found: {', '.join(available) or 'none'}")
    matrices = {t: load_vpr_bench_matrix(precomputed / t / "precomputed_data_corrected.npy") for t in chosen}
    shapes = {m.shape for m in matrices.values()}
    if len(shapes) != 1:
        raise ImportError_(f"{precomputed}: the techniques' matrices differ in shape: { {t: m.shape for t, m in matrices.items()} }")
    queries, references = shapes.pop()
    truth = load_ground_truth(ground_truth) if ground_truth else None
    if truth is not None and len(truth) != queries:
        raise ImportError_(f"{ground_truth} has {len(truth)} rows but the matrices have {queries} queries")
    reference_set = f"{name}/ref"
    with BagWriter(out) as bag:
        for index in range(queries):
            stamp = query_stamp_ns(index)
            for technique in chosen:
                ranking = rank_top_k(matrices[technique][index], top_k)
                ballot = BallotData(stamp, technique, reference_set, ranking.ids, ranking.scores,
                                    reference_count=references, frame_id="camera")
                bag.write(BALLOT_TOPIC, "vpr_msgs/msg/Ballot", ballot_to_bag(ballot, bag.store), stamp)
            if truth is not None:
                write_truth(bag, stamp, index, reference_set, truth[index])
    return {"queries": queries, "techniques": len(chosen), "top_k": top_k}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vpr-import", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    sub = parser.add_subparsers(dest="mode", required=True)
    d = sub.add_parser("dataset", help="images and ground truth -> dataset bag")
    d.add_argument("dataset", type=Path)
    d.add_argument("out", type=Path)
    d.add_argument("--name", default="", help="dataset name (default: the folder's name)")
    d.add_argument("--raw", action="store_true", help="store sensor_msgs/Image rgb8 instead of the JPEG files")
    b = sub.add_parser("ballots", help="VPR-Bench precomputed matrices -> ballots bag")
    b.add_argument("precomputed", type=Path, help="folder with one <TECHNIQUE>/precomputed_data_corrected.npy each")
    b.add_argument("out", type=Path)
    b.add_argument("--top-k", type=int, default=20)
    b.add_argument("--techniques", default="", help="comma-separated (default: all found)")
    b.add_argument("--ground-truth", type=Path, default=None)
    b.add_argument("--name", default="", help="dataset name (default: the folder's name)")
    args = parser.parse_args(argv)
    try:
        if args.mode == "dataset":
            counts = import_dataset(args.dataset, args.out, args.name or args.dataset.name, args.raw)
        else:
            counts = import_ballots(args.precomputed, args.out, args.top_k,
                                    [t for t in args.techniques.split(",") if t] or None, args.ground_truth,
                                    args.name or args.precomputed.name)
    except (ImportError_, BagError) as error:
        print(f"vpr-import: {error}", file=sys.stderr)
        return 1
    print(f"vpr-import: wrote {args.out} ({', '.join(f'{k} {v}' for k, v in counts.items())})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
