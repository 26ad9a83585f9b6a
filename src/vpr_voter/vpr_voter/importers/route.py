"""A robot's run (images + poses in a rosbag) into a map bag, or into a query bag with ground truth.

Map (`vpr-import route BAG MAP --images T --poses T`): each kept image becomes a posed ReferenceImage
(pose interpolated to the image's stamp, see `poses`), header stamps kept, logged 1 ms apart.
Queries (`... QUERIES --map MAP --gt-radius R [--gt-angle DEG]`): each kept image is a query with its
original stamp (header and log time), its pose on /vpr/query/pose and its ground truth: the map's
references within R m (and DEG degrees) of that pose (`queries`). Both runs' poses must be in one
frame: the same map frame (e.g. both localised in one SLAM map) or GNSS fixes (then the query run is
converted around the map's ENU origin). Images outside the pose stream's span are dropped and counted.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from vpr_msgs_py.bags import BagWriter
from vpr_msgs_py.dataset import MAP_ORIGIN_TOPIC, REFERENCE_PERIOD_NS, REFERENCE_TOPIC
from vpr_msgs_py.images import ImageError, decode_compressed, decode_image
from vpr_voter.importers import messages
from vpr_voter.importers.errors import DatasetImportError, ImportSummary
from vpr_voter.importers.output import check_new_output, staged_bag
from vpr_voter.importers.poses import KeyframeSelector, PoseStream, interpolate
from vpr_voter.importers.queries import COMPRESSED, QueryWriter, check_query_options, load_map
from vpr_voter.importers.robot_bag import IMAGE_TYPES, NAVSAT, POSE_TYPES, RobotBag, read_pose_stream


def check_decodes(msgtype: str, msg: Any, topic: str, index: int, stamp: int) -> None:
    try:
        if msgtype == COMPRESSED:
            decode_compressed(msg.format, msg.data)
        else:
            decode_image(msg.encoding, msg.height, msg.width, msg.step, msg.data, msg.is_bigendian)
    except ImageError as error:
        raise DatasetImportError(f"image {index} on {topic} (stamp {stamp} ns) does not decode: {error}; "
                                 "nothing was written") from error


def image_message(types: Any, msgtype: str, msg: Any, stamp: int) -> Any:
    """The image `msg` (of `msgtype`) in the output bag's typestore `types`, stamped `stamp`, in its camera's
    frame ("camera" when it names none)."""
    hdr = messages.header(types, stamp, msg.header.frame_id or "camera")
    if msgtype == COMPRESSED:
        return messages.compressed_image(types, hdr, msg.format, msg.data)
    return messages.raw_image(types, hdr, msg.encoding, msg.height, msg.width, msg.step, msg.data, msg.is_bigendian)


@dataclass(eq=False)
class RunImages:
    """The images on `topic` of a run that become map or query entries, in log order, each with its pose:
    those inside the pose stream's span (interpolated there), of a stamp not kept before (`unique_stamps`,
    queries), and at a keyframe of `selector`. Each kept one must decode, else the import stops naming it;
    the others are counted in `counts` by why they were left out."""

    robot: RobotBag
    topic: str
    image_type: str
    poses_topic: str
    stream: PoseStream
    selector: KeyframeSelector
    unique_stamps: bool
    counts: dict[str, int] = field(default_factory=lambda: dict(images=0, before_poses=0, after_poses=0,
                                                                 between_keyframes=0, repeated_stamps=0))
    kept: int = 0
    first: int | None = None  # the stamp span of every image on the topic
    last: int | None = None

    def __iter__(self) -> Iterator[tuple[int, Any, np.ndarray]]:
        """(stamp ns, message, pose) of each kept image; `kept` counts those the caller has written."""
        counts, stream, seen = self.counts, self.stream, set()
        for index, (stamp, msg) in enumerate(self.robot.messages(self.topic)):
            counts["images"] += 1
            self.first = stamp if self.first is None else min(self.first, stamp)
            self.last = stamp if self.last is None else max(self.last, stamp)
            pose, inside = interpolate(stream, np.array([stamp]))
            if not inside[0]:
                counts["before_poses" if stamp < stream.stamps[0] else "after_poses"] += 1
                continue
            if self.unique_stamps and stamp in seen:
                counts["repeated_stamps"] += 1
                continue
            if not self.selector.keep(pose[0]):
                counts["between_keyframes"] += 1
                continue
            check_decodes(self.image_type, msg, self.topic, index, stamp)
            seen.add(stamp)
            yield stamp, msg, pose[0]
            self.kept += 1

    @property
    def outside_poses(self) -> int:
        """Images dropped outside the pose stream's span, before or after."""
        return self.counts["before_poses"] + self.counts["after_poses"]

    def check(self) -> None:
        """Refuse a topic without images, or one none of whose images lies within the poses."""
        if self.counts["images"] == 0:
            raise DatasetImportError(f"{self.topic} of {self.robot.path} holds no images")
        if self.kept == 0 and self.outside_poses == self.counts["images"]:
            raise DatasetImportError(
                f"no image of {self.topic} lies within the poses of {self.poses_topic}: images from {self.first} to "
                f"{self.last} ns, poses from {self.stream.span[0]} to {self.stream.span[1]} ns; record poses before "
                "and after the images (or check that both topics use one clock)")

    def report(self, summary: ImportSummary) -> ImportSummary:
        """`summary` with the counts, and a note of the images dropped outside the poses' span."""
        if self.outside_poses:
            before, after = self.counts["before_poses"], self.counts["after_poses"]
            summary.notes.append(f"{self.outside_poses} images outside the poses' span were dropped ({before} before "
                                 f"the first pose, {after} after the last)")
        summary.counts.update(self.counts)
        return summary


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
    if map_bag is None:
        return import_map_run(bag, out, images_topic, poses_topic, selector, name or bag.stem)
    return import_query_run(bag, out, images_topic, poses_topic, selector, Path(map_bag), gt_radius, gt_angle)


def import_map_run(bag: Path, out: Path, images_topic: str, poses_topic: str, selector: KeyframeSelector,
                   name: str) -> ImportSummary:
    """Robot bag -> map bag: kept image i is the posed reference i of `name`/ref, its header stamp kept,
    logged REFERENCE_PERIOD_NS after the one before; a run of GNSS fixes gets its ENU origin first."""
    summary = ImportSummary()
    with RobotBag(bag) as robot:
        image_type = robot.check(images_topic, IMAGE_TYPES, "--images")
        robot.check(poses_topic, POSE_TYPES, "--poses")
        stream, origin = read_pose_stream(robot, poses_topic, None, summary.notes)
        images = RunImages(robot, images_topic, image_type, poses_topic, stream, selector, unique_stamps=False)
        with staged_bag(out) as target, BagWriter(target) as writer:
            t, first = writer.types, 0  # first: the stamp of the first kept image
            for kept, (stamp, msg, pose) in enumerate(images):
                if kept == 0:
                    first = stamp
                    if origin is not None:
                        writer.write(MAP_ORIGIN_TOPIC, "sensor_msgs/msg/NavSatFix",
                                     messages.geodetic_origin(t, stamp, *origin), first)
                image = image_message(t, image_type, msg, stamp)
                fields = {"compressed": image} if image_type == COMPRESSED else {"image": image}
                reference = messages.reference_image(t, messages.header(t, stamp, stream.frame_id), f"{name}/ref",
                                                     kept, place=pose, **fields)
                writer.write(REFERENCE_TOPIC, "vpr_msgs/msg/ReferenceImage", reference,
                             first + kept * REFERENCE_PERIOD_NS)
            images.check()
    images.counts["references"] = images.kept
    return images.report(summary)


def import_query_run(bag: Path, out: Path, images_topic: str, poses_topic: str, selector: KeyframeSelector,
                     map_bag: Path, gt_radius: float, gt_angle: float | None) -> ImportSummary:
    """Robot bag -> query bag: each kept image a query at its own stamp, with its pose and its ground truth
    against `map_bag` (`queries.QueryWriter`); of images sharing a stamp the first is kept."""
    the_map = load_map(map_bag)
    queries = QueryWriter(the_map, gt_radius, gt_angle)
    summary = ImportSummary()
    with RobotBag(bag) as robot:
        image_type = robot.check(images_topic, IMAGE_TYPES, "--images")
        pose_type = robot.check(poses_topic, POSE_TYPES, "--poses")
        if the_map.origin is not None and pose_type != NAVSAT:
            raise DatasetImportError(f"the map {map_bag} is in an ENU frame of GNSS fixes, but {poses_topic} is "
                                     f"{pose_type}: the two runs' poses cannot be compared; use the run's NavSatFix topic")
        if the_map.origin is None and pose_type == NAVSAT:
            raise DatasetImportError(f"{poses_topic} holds GNSS fixes, but the map {map_bag} has poses in frame "
                                     f"'{the_map.frame_id}', not GNSS: the two runs' poses cannot be compared")
        stream, _ = read_pose_stream(robot, poses_topic, the_map.origin, summary.notes)
        if the_map.frame_id.lstrip("/") != stream.frame_id:
            summary.notes.append(f"the query poses are in frame '{stream.frame_id}', the map's in '{the_map.frame_id}': "
                                 "the ground truth assumes they are one frame")
        images = RunImages(robot, images_topic, image_type, poses_topic, stream, selector, unique_stamps=True)
        with staged_bag(out) as target, BagWriter(target) as writer:
            for stamp, msg, pose in images:
                queries.write(writer, stamp, image_type, image_message(writer.types, image_type, msg, stamp), pose)
            images.check()
    queries.report(images.counts, summary.notes)
    return images.report(summary)
