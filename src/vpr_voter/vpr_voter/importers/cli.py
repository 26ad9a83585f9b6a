"""`vpr-import`: datasets, robot bags and image folders into rosbag2 MCAP bags (layouts: `vpr_msgs_py.dataset`).

    vpr-import route BAG MAP_OUT --images TOPIC --poses TOPIC [--keyframe-distance M] [--keyframe-angle DEG] [--name NAME]
        a robot's run (rosbag2 MCAP/sqlite3 or ROS 1 bag; Image or CompressedImage; poses from Odometry,
        PoseStamped, PoseWithCovarianceStamped or NavSatFix) -> a map bag of posed references
    vpr-import route BAG QUERY_OUT --images TOPIC --poses TOPIC --map MAP_BAG --gt-radius R [--gt-angle DEG]
        a later run -> a query bag: its images, their poses, and as ground truth the map's references
        within R metres (and DEG degrees) of each
    vpr-import folder DIR MAP_OUT [--poses poses.csv] [--name NAME]
        a folder of images (natural order) with a CSV name,x,y,yaw or name,x,y,z,qx,qy,qz,qw -> a map bag
    vpr-import folder DIR QUERY_OUT --poses poses.csv --map MAP_BAG --gt-radius R [--gt-angle DEG]
        a later run's posed folder -> a query bag as route makes; folder images have no stamps, so the
        queries are stamped on a fixed grid (the dataset layout's query stamps, 10 Hz)
    vpr-import dataset DATASET_DIR OUT_BAG [--name corridor] [--raw]
        a VPR-Bench folder (query/, ref/, ground_truth_new.npy) -> a dataset bag (map, then queries)
    vpr-import ballots PRECOMPUTED_DIR OUT_BAG --top-k 20 [--techniques A,B] [--ground-truth GT.npy]
        VPR-Bench similarity matrices -> one vpr_msgs/Ballot per technique per query (same stamps as
        the dataset bag's queries)

Every import checks its input first and writes atomically: on any error (a full disk included) nothing is
written and the error is one line; a staging folder left by a killed import is removed by the next import
into the same output (`importers.output`). Pickled .npy files are read as arrays of numbers only
(`vpr_msgs_py.numeric_pickle`): no code a file names is run.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vpr_msgs_py.bags import BagError
from vpr_voter.importers.errors import DatasetImportError, ImportSummary
from vpr_voter.importers.folder import import_folder
from vpr_voter.importers.route import import_route
from vpr_voter.importers.vprbench import import_ballots, import_dataset, load_ground_truth, write_truth

__all__ = ["import_ballots", "import_dataset", "import_folder", "import_route", "load_ground_truth", "main",
           "write_truth"]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vpr-import", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    sub = p.add_subparsers(dest="mode", required=True)
    r = sub.add_parser("route", help="robot bag (images + poses) -> map bag, or query bag with --map")
    r.add_argument("bag", type=Path, help="the run: a rosbag2 folder (MCAP or sqlite3) or a ROS 1 .bag file")
    r.add_argument("out", type=Path, help="the map or query bag to write (a new folder)")
    r.add_argument("--images", required=True, help="sensor_msgs/Image or CompressedImage topic")
    r.add_argument("--poses", required=True, help="Odometry, PoseStamped, PoseWithCovarianceStamped or NavSatFix topic")
    r.add_argument("--keyframe-distance", type=float, default=0.0, metavar="M",
                   help="keep an image every M metres of travel (default 0: every image)")
    r.add_argument("--keyframe-angle", type=float, default=0.0, metavar="DEG",
                   help="... or every DEG degrees of rotation (default 0: off)")
    r.add_argument("--name", default="", help="the map's name; its reference set is NAME/ref (default: the bag's name)")
    r.add_argument("--map", type=Path, default=None, dest="map_bag",
                   help="write a query bag with ground truth against this map bag")
    r.add_argument("--gt-radius", type=float, default=None, metavar="R", help="with --map: correct within R metres")
    r.add_argument("--gt-angle", type=float, default=None, metavar="DEG", help="with --map: and within DEG degrees of heading")
    f = sub.add_parser("folder", help="image folder (+ poses CSV) -> map bag, or query bag with --map",
                       description="A folder of images (+ poses CSV) -> a map bag, or with --map a query bag whose "
                       "ground truth is the map's references within --gt-radius; folder images have no stamps, so "
                       "the queries are stamped on a fixed grid (the dataset layout's query stamps, 10 Hz).")
    f.add_argument("folder", type=Path,
                   help="a folder of .jpg/.png images, numbered by the last integer or decimal in their names")
    f.add_argument("out", type=Path, help="the map or query bag to write (a new folder)")
    f.add_argument("--poses", type=Path, default=None, help="CSV: name,x,y,yaw or name,x,y,z,qx,qy,qz,qw")
    f.add_argument("--name", default="", help="the map's name (default: the folder's name; unused with --map)")
    f.add_argument("--map", type=Path, default=None, dest="map_bag",
                   help="write a query bag (needs --poses) with ground truth against this map bag; query i is "
                   "stamped on a fixed grid (folder images have no stamps)")
    f.add_argument("--gt-radius", type=float, default=None, metavar="R", help="with --map: correct within R metres")
    f.add_argument("--gt-angle", type=float, default=None, metavar="DEG",
                   help="with --map: and within DEG degrees of heading")
    d = sub.add_parser("dataset", help="VPR-Bench images and ground truth -> dataset bag")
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
    return p


def run(args: argparse.Namespace) -> ImportSummary:
    if args.mode == "route":
        return import_route(args.bag, args.out, args.images, args.poses, args.keyframe_distance, args.keyframe_angle,
                            args.name, args.map_bag, args.gt_radius, args.gt_angle)
    if args.mode == "folder":
        return import_folder(args.folder, args.out, args.poses, args.name, args.map_bag, args.gt_radius, args.gt_angle)
    if args.mode == "dataset":
        return import_dataset(args.dataset, args.out, args.name or args.dataset.name, args.raw)
    return import_ballots(args.precomputed, args.out, args.top_k, [t for t in args.techniques.split(",") if t] or None,
                          args.ground_truth, args.name or args.precomputed.name)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        summary = run(args)
    except (DatasetImportError, BagError) as error:
        print(f"vpr-import: {error}", file=sys.stderr)
        return 2
    for note in summary.notes:
        print(f"vpr-import: note: {note}", file=sys.stderr)
    counts = ", ".join(f"{key.replace('_', ' ')} {value}" for key, value in summary.counts.items()
                       if value or key in ("references", "queries"))
    print(f"vpr-import: wrote {args.out} ({counts})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
