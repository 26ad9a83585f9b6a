"""Query bags with ground truth from poses: the one writer of `vpr-import route --map` and `folder --map`.

A query bag (layout: `vpr_msgs_py.dataset`) holds per query its image, its pose on /vpr/query/pose in the
map's frame and its ground truth: the map's references within R m (and DEG degrees) of that pose
(`ground_truth.PlacesNear`), empty for a query off the map. `check_query_options` and `load_map` refuse
what cannot give a ground truth before anything is read.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from vpr_msgs_py.bags import BagError, BagWriter
from vpr_msgs_py.dataset import QUERY_COMPRESSED_TOPIC, QUERY_POSE_TOPIC, QUERY_TOPIC
from vpr_msgs_py.dataset_bags import MapPoses, read_map_poses
from vpr_voter.importers import messages
from vpr_voter.importers.errors import DatasetImportError
from vpr_voter.importers.ground_truth import PlacesNear
from vpr_voter.importers.vprbench import write_truth

COMPRESSED = "sensor_msgs/msg/CompressedImage"


def check_query_options(map_bag: Path | None, gt_radius: float | None, gt_angle: float | None) -> None:
    """Refuse --map without --gt-radius (or the reverse), a radius <= 0 and an angle outside (0, 180]."""
    if map_bag is None and (gt_radius is not None or gt_angle is not None):
        raise DatasetImportError("--gt-radius and --gt-angle need --map MAP_BAG (the map the ground truth indexes)")
    if map_bag is not None and gt_radius is None:
        raise DatasetImportError("--map needs --gt-radius R: the references within R metres count as correct")
    if gt_radius is not None and not gt_radius > 0:
        raise DatasetImportError(f"--gt-radius {gt_radius}: the radius must be > 0 metres (e.g. 5)")
    if gt_angle is not None and not 0 < gt_angle <= 180:
        raise DatasetImportError(f"--gt-angle {gt_angle}: the angle must be in (0, 180] degrees (e.g. 45)")


def load_map(map_bag: Path) -> MapPoses:
    """The poses of the map a query bag's ground truth indexes; a bag that is not a map, or has no poses, is refused."""
    try:
        found = read_map_poses(map_bag)
    except BagError as error:
        raise DatasetImportError(f"--map {map_bag}: {error}") from error
    if not found.posed:
        raise DatasetImportError(f"--map {map_bag} has no poses (pose_valid is false for every reference); import "
                                 "the map with poses (vpr-import route, or vpr-import folder --poses)")
    return found


class QueryWriter:
    """Writes a query bag, one query at a time (module docstring), its image, pose and ground truth all
    stamped (header and log time) alike. The ground truth is the map's references within `radius` m (and
    `angle_deg` degrees) of the pose; a query with none (off the map) gets an empty one: no match exists."""

    def __init__(self, the_map: MapPoses, radius: float, angle_deg: float | None = None) -> None:
        self.map, self.places = the_map, PlacesNear(the_map.poses, radius, angle_deg)
        self.radius, self.angle = radius, angle_deg
        self.count = self.without_match = 0

    def write(self, writer: BagWriter, stamp: int, image_type: str, image: Any, pose: Any) -> None:
        """Query number `count`: `image` a message of `image_type` (Image or CompressedImage) at `pose`
        (x, y, z, qx, qy, qz, qw)."""
        topic = QUERY_COMPRESSED_TOPIC if image_type == COMPRESSED else QUERY_TOPIC
        writer.write(topic, image_type, image, stamp)
        writer.write(QUERY_POSE_TOPIC, "geometry_msgs/msg/PoseStamped",
                     messages.pose_stamped(writer.types, stamp, self.map.frame_id, pose), stamp)
        correct = self.places.correct_ids(pose)
        self.without_match += not correct
        write_truth(writer, stamp, self.count, self.map.reference_set, correct)
        self.count += 1

    def report(self, counts: dict, notes: list[str]) -> None:
        """Add the query counts to `counts`, and to `notes` how many queries have no reference within the radius."""
        counts.update(queries=self.count, queries_without_a_reference_within_radius=self.without_match)
        if self.without_match:
            notes.append(f"{self.without_match} of {self.count} queries have no reference within {self.radius} m"
                         + (f" and {self.angle} degrees" if self.angle else "")
                         + " (empty ground truth: no match exists)")
