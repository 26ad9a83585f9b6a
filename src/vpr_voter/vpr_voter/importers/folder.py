"""A folder of images, with an optional CSV of their poses, into a map bag; with --map, into a query bag.

Images are numbered in natural order (the last integer or decimal in their names, `files.image_files`). The CSV has one
row per image, `name,x,y,yaw` (metres, radians: a planar pose) or `name,x,y,z,qx,qy,qz,qw` (normalised); a header
row, blank lines and `#` comments are skipped. Every row must name an image of the folder and every
image must have a row.

Map (`vpr-import folder DIR MAP [--poses CSV]`): image i is reference i, stamped `reference_stamp_ns`.
Queries (`... DIR QUERIES --poses CSV --map MAP --gt-radius R [--gt-angle DEG]`): folder images have no
stamps, so image i is the query stamped on a fixed grid, the dataset layout's `query_stamp_ns(i)` (10 Hz
from QUERY_START_NS, header and log time), with its CSV pose on /vpr/query/pose and its ground truth: the
map's references within R m (and DEG degrees) of that pose, empty for a query off the map (`queries.QueryWriter`,
shared with `vpr-import route`). The CSV's poses are taken to be in the map's frame; a map of GNSS fixes
(an ENU frame) is refused.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from vpr_msgs_py.bags import BagWriter
from vpr_msgs_py.dataset import REFERENCE_TOPIC, query_stamp_ns, reference_stamp_ns
from vpr_voter.stages.geometry import quaternion_from_yaw
from vpr_voter.importers import messages
from vpr_voter.importers.errors import DatasetImportError, ImportSummary
from vpr_voter.importers.files import check_images, image_files, image_format
from vpr_voter.importers.output import check_new_output, staged_bag
from vpr_voter.importers.queries import COMPRESSED, QueryWriter, check_query_options, load_map

Pose = tuple[float, float, float, float, float, float, float]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_pose_csv(path: Path) -> dict[str, Pose]:
    """{file name: (x, y, z, qx, qy, qz, qw)} of a poses CSV (see the module's format)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetImportError(f"--poses {path} does not exist")
    poses: dict[str, Pose] = {}
    with open(path, newline="") as f:
        rows = [(n, [c.strip() for c in row]) for n, row in enumerate(csv.reader(f), start=1)]
    rows = [(n, row) for n, row in rows if row and any(row) and not row[0].startswith("#")]
    if rows and not all(_is_number(c) for c in rows[0][1][1:]):
        rows = rows[1:]  # a header row
    for line, row in rows:
        if len(row) not in (4, 8):
            raise DatasetImportError(f"{path} line {line} has {len(row)} fields; a row is name,x,y,yaw or "
                                     "name,x,y,z,qx,qy,qz,qw")
        try:
            values = [float(c) for c in row[1:]]
        except ValueError as error:
            raise DatasetImportError(f"{path} line {line}: {error}") from error
        if not all(math.isfinite(v) for v in values):
            raise DatasetImportError(f"{path} line {line} holds NaN or infinity: {row}")
        if len(values) == 3:
            x, y, yaw = values
            pose = (x, y, 0.0, *(float(q) for q in quaternion_from_yaw(yaw)[0]))
        else:
            norm = math.sqrt(sum(v * v for v in values[3:]))
            if norm < 1e-9:
                raise DatasetImportError(f"{path} line {line}: the quaternion is zero; use 0,0,0,1 for no rotation")
            pose = (*values[:3], *(v / norm for v in values[3:]))  # stored as a unit quaternion
        name = Path(row[0]).name
        if name in poses:
            raise DatasetImportError(f"{path} line {line} repeats {name}; give each image one row")
        poses[name] = pose
    if not poses:
        raise DatasetImportError(f"{path} holds no pose rows")
    return poses


def import_folder(folder: Path, out: Path, poses_csv: Path | None = None, name: str = "", map_bag: Path | None = None,
                  gt_radius: float | None = None, gt_angle: float | None = None) -> ImportSummary:
    """Image folder (+ poses CSV) -> map bag: one ReferenceImage per image, posed when the CSV is given; with
    `map_bag`, a query bag instead: one query per image, ground truth against `map_bag` (module docstring)."""
    folder, out = Path(folder), Path(out)
    check_query_options(map_bag, gt_radius, gt_angle)
    if map_bag is not None and poses_csv is None:
        raise DatasetImportError("--map needs --poses poses.csv: each query's ground truth comes from its pose")
    check_new_output(out)
    the_map = load_map(Path(map_bag)) if map_bag is not None else None
    if the_map is not None and the_map.origin is not None:
        raise DatasetImportError(f"the map {map_bag} is in an ENU frame of GNSS fixes, but {poses_csv} holds x, y in a "
                                 "map frame: the two runs' poses cannot be compared; import the later run with "
                                 "vpr-import route --poses and its NavSatFix topic")
    queries = QueryWriter(the_map, gt_radius, gt_angle) if the_map is not None else None
    summary = ImportSummary()
    files = image_files(folder, summary.notes)
    poses = read_pose_csv(poses_csv) if poses_csv is not None else None
    if poses is not None:
        names = {f.name for f in files}
        stray = [n for n in poses if n not in names]
        if stray:
            raise DatasetImportError(f"{poses_csv} has a row for {stray[0]}, which is not an image of {folder}"
                                     + (f" (and {len(stray) - 1} more)" if len(stray) > 1 else ""))
        unposed = [f.name for f in files if f.name not in poses]
        if unposed:
            raise DatasetImportError(f"{folder / unposed[0]} has no row in {poses_csv}"
                                     + (f" (and {len(unposed) - 1} more images)" if len(unposed) > 1 else "")
                                     + "; give every image a pose, or move it out of the folder")
    check_images(files)
    reference_set = f"{name or folder.name}/ref"
    with staged_bag(out) as target, BagWriter(target) as bag:
        t = bag.types
        for index, path in enumerate(files):
            stamp = reference_stamp_ns(index, len(files)) if queries is None else query_stamp_ns(index)
            camera = messages.header(t, stamp, "camera")
            image = messages.compressed_image(t, camera, image_format(path), path.read_bytes())
            if queries is not None:
                queries.write(bag, stamp, COMPRESSED, image, poses[path.name])
                continue
            msg = messages.reference_image(t, messages.header(t, stamp, "map"), reference_set, index, compressed=image,
                                           place=None if poses is None else poses[path.name])
            bag.write(REFERENCE_TOPIC, "vpr_msgs/msg/ReferenceImage", msg, stamp)
    if queries is not None:
        queries.report(summary.counts, summary.notes)
    else:
        summary.counts.update(references=len(files), posed=0 if poses is None else len(files))
    return summary
