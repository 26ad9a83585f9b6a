"""Read the dataset bags of `vpr_msgs_py.dataset`: reference maps, their poses, query frames and poses.

Every reader takes either layout: a dataset bag (map and queries together) or a map bag and a query
bag apart. A pose is (x, y, z, qx, qy, qz, qw) in the map's frame, metres; None where unknown.
`read_reference_poses` decodes no image, so the voter reads poses without OpenCV work. Each reader is
a `..._of` function over the messages `bags.read_messages` yields, for a caller that has read them.
Compressed images are used as they decode; one whose JPEG structure is broken (`images.jpeg_damage`)
is named in `ReferenceMap.damaged` or `QueryFrame.damage`. `short_reads`: see `bags.read_messages`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from vpr_msgs_py.bags import BagError, ShortRead, ShortReads, read_messages, topics_of
from vpr_msgs_py.dataset import (MAP_ORIGIN_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_POSE_TOPIC, QUERY_TOPIC,
                                 REFERENCE_TOPIC)
from vpr_msgs_py.images import ImageError, decode_compressed, decode_image, jpeg_damage
from vpr_msgs_py.stamps import stamp_to_ns

Pose = tuple[float, float, float, float, float, float, float]
Reads = ShortReads | list[ShortRead] | None  # where short reads are recorded instead of raised (bags.read_messages)
Messages = Iterable[tuple[str, int, Any]]  # (topic, receive time ns, message), as `bags.read_messages` yields them


class DatasetBagError(BagError):
    """A bag that does not hold what the reader needs; the message says what is missing and what to do."""


@dataclass(frozen=True)
class MapPoses:
    """The poses of a reference map, indexed by reference id, and what frames them."""

    reference_set: str
    frame_id: str
    poses: list[Pose | None]
    origin: tuple[float, float, float] | None = None  # (latitude, longitude, altitude) of a local ENU frame

    @property
    def posed(self) -> int:
        return sum(p is not None for p in self.poses)


@dataclass
class ReferenceMap:
    """The images of a reference map (uint8 BGR or gray, by reference id) and their poses."""

    reference_set: str
    images: list[np.ndarray]
    poses: list[Pose | None] = field(default_factory=list)
    damaged: dict[int, str] = field(default_factory=dict)  # reference id -> why its JPEG is broken


@dataclass(frozen=True, eq=False)
class QueryFrame:
    """One query image: its header stamp (the frame's identity), camera frame id and BGR/gray pixels;
    `damage`: why its JPEG's structure is broken ("" when it is whole, or not a JPEG)."""

    stamp_ns: int
    frame_id: str
    image: np.ndarray
    damage: str = ""


def pose_of(msg_pose) -> Pose:
    """The (x, y, z, qx, qy, qz, qw) tuple of a geometry_msgs/Pose."""
    p, q = msg_pose.position, msg_pose.orientation
    return (float(p.x), float(p.y), float(p.z), float(q.x), float(q.y), float(q.z), float(q.w))


def _dense(path: Path, found: dict[int, object]) -> list:
    if not found:
        raise DatasetBagError(f"bag {path} has no reference images on {REFERENCE_TOPIC}: it is not a map; "
                              "make one with vpr-import (dataset, route or folder)")
    if sorted(found) != list(range(len(found))):
        missing = sorted(set(range(max(found) + 1)) - set(found))[:5]
        raise DatasetBagError(f"bag {path}: reference ids are not 0..{len(found) - 1} (missing e.g. {missing})")
    return [found[i] for i in range(len(found))]


def read_map_poses(bag: str | Path, short_reads: Reads = None) -> MapPoses:
    """The poses of a map's references (no image is decoded), its reference set, frame and ENU origin."""
    path = Path(bag)
    return map_poses_of(path, read_messages(path, [REFERENCE_TOPIC, MAP_ORIGIN_TOPIC], short_reads))


def map_poses_of(path: Path, messages: Messages) -> MapPoses:
    """`read_map_poses` of the messages on REFERENCE_TOPIC and MAP_ORIGIN_TOPIC read from `path`."""
    found: dict[int, Pose | None] = {}
    reference_set, frame_id, origin = "", "", None
    for topic, _, msg in messages:
        if topic == MAP_ORIGIN_TOPIC:
            origin = (float(msg.latitude), float(msg.longitude), float(msg.altitude))
            continue
        found[int(msg.reference_id)] = pose_of(msg.pose) if msg.pose_valid else None
        reference_set = reference_set or msg.reference_set
        frame_id = frame_id or msg.header.frame_id
    return MapPoses(reference_set, frame_id or "map", _dense(path, found), origin)


def read_reference_poses(bag: str | Path) -> list[Pose | None]:
    """Per reference id, its pose (x, y, z, qx, qy, qz, qw), or None where the map has none."""
    return read_map_poses(bag).poses


def read_reference_map(bag: str | Path, name: str = "", short_reads: Reads = None) -> ReferenceMap:
    """The decoded reference images and poses of a map (or dataset) bag; `name` overrides its set's name."""
    path = Path(bag)
    return reference_map_of(path, read_messages(path, [REFERENCE_TOPIC], short_reads), name)


def reference_map_of(path: Path, messages: Messages, name: str = "") -> ReferenceMap:
    """`read_reference_map` of the messages on REFERENCE_TOPIC read from `path`."""
    found: dict[int, tuple[np.ndarray, Pose | None]] = {}
    damaged: dict[int, str] = {}
    reference_set = name
    for _, _, msg in messages:
        try:
            if len(msg.compressed_image.data):
                image = decode_compressed(msg.compressed_image.format, msg.compressed_image.data)
                if damage := jpeg_damage(msg.compressed_image.data):
                    damaged[int(msg.reference_id)] = damage
            else:
                img = msg.image
                image = decode_image(img.encoding, img.height, img.width, img.step, img.data, img.is_bigendian)
        except ImageError as error:
            raise DatasetBagError(f"bag {path}: reference {msg.reference_id} does not decode: {error}") from error
        found[int(msg.reference_id)] = (image, pose_of(msg.pose) if msg.pose_valid else None)
        reference_set = reference_set or msg.reference_set
    entries = _dense(path, found)
    return ReferenceMap(reference_set, [e[0] for e in entries], [e[1] for e in entries], dict(sorted(damaged.items())))


def read_query_frames(bag: str | Path, short_reads: Reads = None) -> list[QueryFrame]:
    """Every query image of a dataset or query bag, decoded, in header-stamp order.

    A map bag (references, no queries) is refused with advice; a bag with neither gives []."""
    path = Path(bag)
    frames = query_frames_of(path, read_messages(path, [QUERY_TOPIC, QUERY_COMPRESSED_TOPIC], short_reads))
    if not frames and REFERENCE_TOPIC in topics_of(path):
        raise DatasetBagError(f"{path} is a map bag (reference images, no queries); play or evaluate a query bag "
                              f"(vpr-import route RUN_BAG QUERIES --map {path} ... writes one) and pass this map "
                              "as the reference")
    return frames


def query_frames_of(path: Path, messages: Messages) -> list[QueryFrame]:
    """The query frames, decoded, in header-stamp order, of the messages on QUERY_TOPIC and
    QUERY_COMPRESSED_TOPIC read from `path`."""
    frames = []
    for topic, _, msg in messages:
        stamp, damage = stamp_to_ns(msg.header.stamp), ""
        try:
            if topic == QUERY_TOPIC:
                image = decode_image(msg.encoding, msg.height, msg.width, msg.step, msg.data, msg.is_bigendian)
            else:
                image, damage = decode_compressed(msg.format, msg.data), jpeg_damage(msg.data)
        except ImageError as error:
            raise DatasetBagError(f"bag {path}: the query image stamped {stamp} ns does not decode: {error}") from error
        frames.append(QueryFrame(stamp, msg.header.frame_id, image, damage))
    return sorted(frames, key=lambda f: f.stamp_ns)


def read_query_poses(bag: str | Path, short_reads: Reads = None) -> dict[int, Pose]:
    """The true pose of each query frame of a query bag ({header stamp ns: pose}); {} when it has none."""
    return {stamp_to_ns(msg.header.stamp): pose_of(msg.pose)
            for _, _, msg in read_messages(Path(bag), [QUERY_POSE_TOPIC], short_reads)}
