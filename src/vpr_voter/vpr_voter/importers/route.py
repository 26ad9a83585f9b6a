"""A robot's run (images + poses in a rosbag) into a map bag, or into a query bag with ground truth.

Map (`vpr-import route BAG MAP --images T --poses T`): each kept image becomes a posed ReferenceImage
(pose interpolated to the image's stamp, see `poses`), header stamps kept, logged 1 ms apart.
Queries (`... QUERIES --map MAP --gt-radius R [--gt-angle DEG]`): each kept image is a query with its
original stamp (header and log time), its pose on /vpr/query/pose and its ground truth: the map's
references within R m (and DEG degrees) of that pose (`ground_truth`). Both runs' poses must be in one
frame: the same map frame (e.g. both localised in one SLAM map) or GNSS fixes (then the query run is
converted around the map's ENU origin). Images outside the pose stream's span are dropped and counted.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagError, BagWriter
from vpr_msgs_py.dataset import (MAP_ORIGIN_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_POSE_TOPIC, QUERY_TOPIC,
                                 REFERENCE_PERIOD_NS, REFERENCE_TOPIC)
from vpr_msgs_py.dataset_bags import MapPoses, read_map_poses
from vpr_msgs_py.images import ImageError, decode_compressed, decode_image
from vpr_voter.importers import messages
from vpr_voter.importers.errors import DatasetImportError, ImportSummary
from vpr_voter.importers.ground_truth import PlacesNear
from vpr_voter.importers.output import check_new_output, staged_bag
from vpr_voter.importers.poses import KeyframeSelector, interpolate
from vpr_voter.importers.robot_bag import IMAGE_TYPES, NAVSAT, POSE_TYPES, RobotBag, read_pose_stream
from vpr_voter.importers.vprbench import write_truth

COMPRESSED = "sensor_msgs/msg/CompressedImage"


def check_decodes(msgtype: str, msg, topic: str, index: int, stamp: int) -> None:
    try:
        if msgtype == COMPRESSED:
            decode_compressed(msg.format, msg.data)
        else:
            decode_image(msg.encoding, msg.height, msg.width, msg.step, msg.data, msg.is_bigendian)
    except ImageError as error:
        raise DatasetImportError(f"image {index} on {topic} (stamp {stamp} ns) does not decode: {error}; "
                                 "nothing was written") from error


def image_message(types, msgtype: str, msg, hdr):
    if msgtype == COMPRESSED:
        return messages.compressed_image(types, hdr, msg.format, msg.data)
    return messages.raw_image(types, hdr, msg.encoding, msg.height, msg.width, msg.step, msg.data, msg.is_bigendian)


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
    """Writes a query bag, one query at a time (layout: `vpr_msgs_py.dataset`): its image, its pose on
    /vpr/query/pose in the map's frame and its ground truth, all stamped (header and log time) alike. The
    ground truth is the map's references within `radius` m (and `angle_deg` degrees) of the pose
    (`ground_truth.PlacesNear`); a query with none (off the map) gets an empty one: no match exists."""

    def __init__(self, the_map: MapPoses, radius: float, angle_deg: float | None = None) -> None:
        self.map, self.places = the_map, PlacesNear(the_map.poses, radius, angle_deg)
        self.radius, self.angle = radius, angle_deg
        self.count = self.without_match = 0

    def write(self, writer: BagWriter, stamp: int, image_type: str, image, pose) -> None:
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


def import_route(bag: Path, out: Path, images_topic: str, poses_topic: str, keyframe_distance: float = 0.0,
                 keyframe_angle: float = 0.0, name: str = "", map_bag: Path | None = None,
                 gt_radius: float | None = None, gt_angle: float | None = None) -> ImportSummary:
    """Robot bag -> map bag (no `map_bag`) or query bag with ground truth against `map_bag`."""
    bag, out = Path(bag), Path(out)
    check_query_options(map_bag, gt_radius, gt_angle)
    try:
        selector = KeyframeSelector(keyframe_distance, keyframe_angle)
    except ValueError as error:
        raise DatasetImportError(f"--keyframe-distance / --keyframe-angle: {error}") from error
    check_new_output(out)
    the_map = load_map(Path(map_bag)) if map_bag is not None else None
    queries = QueryWriter(the_map, gt_radius, gt_angle) if the_map is not None else None
    summary = ImportSummary()
    counts = dict(images=0, before_poses=0, after_poses=0, between_keyframes=0, repeated_stamps=0)
    kept, seen = 0, set()
    with RobotBag(bag) as robot:
        image_type = robot.check(images_topic, IMAGE_TYPES, "--images")
        pose_type = robot.check(poses_topic, POSE_TYPES, "--poses")
        if the_map is not None:
            if the_map.origin is not None and pose_type != NAVSAT:
                raise DatasetImportError(f"the map {map_bag} is in an ENU frame of GNSS fixes, but {poses_topic} is "
                                         f"{pose_type}: the two runs' poses cannot be compared; use the run's NavSatFix topic")
            if the_map.origin is None and pose_type == NAVSAT:
                raise DatasetImportError(f"{poses_topic} holds GNSS fixes, but the map {map_bag} has poses in frame "
                                         f"'{the_map.frame_id}', not GNSS: the two runs' poses cannot be compared")
        stream, origin = read_pose_stream(robot, poses_topic, the_map.origin if the_map else None, summary.notes)
        if the_map is not None and the_map.frame_id.lstrip("/") != stream.frame_id:
            summary.notes.append(f"the query poses are in frame '{stream.frame_id}', the map's in '{the_map.frame_id}': "
                                 "the ground truth assumes they are one frame")
        first_image = last_image = None
        with staged_bag(out) as target, BagWriter(target) as writer:
            t = writer.types
            first_kept = None
            for index, (stamp, msg) in enumerate(robot.messages(images_topic)):
                counts["images"] += 1
                first_image = stamp if first_image is None else min(first_image, stamp)
                last_image = stamp if last_image is None else max(last_image, stamp)
                pose, inside = interpolate(stream, np.array([stamp]))
                if not inside[0]:
                    counts["before_poses" if stamp < stream.stamps[0] else "after_poses"] += 1
                    continue
                if the_map is not None and stamp in seen:
                    counts["repeated_stamps"] += 1
                    continue
                if not selector.keep(pose[0]):
                    counts["between_keyframes"] += 1
                    continue
                check_decodes(image_type, msg, images_topic, index, stamp)
                camera = msg.header.frame_id or "camera"
                if the_map is None:
                    first_kept = stamp if first_kept is None else first_kept
                    log_ns = first_kept + kept * REFERENCE_PERIOD_NS
                    if kept == 0 and origin is not None:
                        writer.write(MAP_ORIGIN_TOPIC, "sensor_msgs/msg/NavSatFix",
                                     messages.geodetic_origin(t, stamp, *origin), log_ns)
                    image = image_message(t, image_type, msg, messages.header(t, stamp, camera))
                    fields = {"compressed": image} if image_type == COMPRESSED else {"image": image}
                    reference = messages.reference_image(t, messages.header(t, stamp, stream.frame_id),
                                                         f"{name or bag.stem}/ref", kept, place=pose[0], **fields)
                    writer.write(REFERENCE_TOPIC, "vpr_msgs/msg/ReferenceImage", reference, log_ns)
                else:
                    seen.add(stamp)
                    queries.write(writer, stamp, image_type,
                                  image_message(t, image_type, msg, messages.header(t, stamp, camera)), pose[0])
                kept += 1
            if counts["images"] == 0:
                raise DatasetImportError(f"{images_topic} of {bag} holds no images")
            if kept == 0 and counts["before_poses"] + counts["after_poses"] == counts["images"]:
                raise DatasetImportError(
                    f"no image of {images_topic} lies within the poses of {poses_topic}: images from {first_image} to "
                    f"{last_image} ns, poses from {stream.span[0]} to {stream.span[1]} ns; record poses before and "
                    "after the images (or check that both topics use one clock)")
    if queries is None:
        counts["references"] = kept
    else:
        queries.report(counts, summary.notes)
    dropped = counts["before_poses"] + counts["after_poses"]
    if dropped:
        summary.notes.append(f"{dropped} images outside the poses' span were dropped ({counts['before_poses']} before "
                             f"the first pose, {counts['after_poses']} after the last)")
    summary.counts.update(counts)
    return summary

