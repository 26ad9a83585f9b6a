"""A robot's recording, read with rosbags (rosbag2 MCAP or sqlite3, ROS 1 .bag; no ROS install).

Images: sensor_msgs/Image or CompressedImage. Poses: nav_msgs/Odometry, geometry_msgs/PoseStamped,
geometry_msgs/PoseWithCovarianceStamped, or sensor_msgs/NavSatFix (converted to a local ENU frame,
see `poses`). A message's stamp is its header stamp (its log time when the header stamp is zero).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.importers.errors import DatasetImportError
from vpr_voter.importers.poses import PoseStream, enu_from_geodetic, poses_from_fixes

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped",
              "geometry_msgs/msg/PoseWithCovarianceStamped", "sensor_msgs/msg/NavSatFix")
NAVSAT = "sensor_msgs/msg/NavSatFix"


class RobotBag:
    """An open recording: `with RobotBag(path) as bag: bag.check(topic, IMAGE_TYPES, "--images")`."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise DatasetImportError(f"{self.path} does not exist; name a rosbag2 folder or a ROS 1 .bag file")
        self._reader: Any = None

    def __enter__(self) -> "RobotBag":
        try:
            self._reader = AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
            self._reader.open()
        except Exception as error:  # rosbags raises several types for unreadable bags
            raise DatasetImportError(f"cannot read bag {self.path}: {type(error).__name__}: {error}") from error
        self.topics = {c.topic: c.msgtype for c in self._reader.connections}
        return self

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            self._reader.close()

    def check(self, topic: str, types: tuple[str, ...], flag: str) -> str:
        """The topic's message type; an error naming the bag's topics of fitting types when it is absent or
        of another type."""
        fitting = ", ".join(f"{t} ({m})" for t, m in sorted(self.topics.items()) if m in types) or "none"
        if topic not in self.topics:
            raise DatasetImportError(f"{self.path} has no topic {topic} ({flag}); its topics of a fitting type: {fitting}")
        if self.topics[topic] not in types:
            raise DatasetImportError(f"{flag} {topic} is {self.topics[topic]} in {self.path}; it must be one of "
                                     f"{', '.join(types)}; topics of a fitting type: {fitting}")
        return self.topics[topic]

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(stamp ns, message) of every message on `topic`, in log order."""
        connections = [c for c in self._reader.connections if c.topic == topic]
        if not connections:  # rosbags reads an empty selection as "every connection"
            return
        try:
            for connection, log_ns, raw in self._reader.messages(connections=connections):
                msg = self._reader.deserialize(raw, connection.msgtype)
                stamp = stamp_to_ns(msg.header.stamp)
                yield (stamp if stamp > 0 else int(log_ns)), msg
        except DatasetImportError:
            raise
        except Exception as error:  # noqa: BLE001 - truncated or corrupt bags
            raise DatasetImportError(f"cannot read {topic} of {self.path}: {type(error).__name__}: {error}") from error


def _pose_values(msgtype: str, msg: Any) -> tuple[float, ...]:
    pose = msg.pose.pose if msgtype in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseWithCovarianceStamped") else msg.pose
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def read_pose_stream(bag: RobotBag, topic: str, origin: tuple[float, float, float] | None = None,
                     notes: list[str] | None = None) -> tuple[PoseStream, tuple[float, float, float] | None]:
    """The pose stream of `topic`, and the geodetic origin of its ENU frame (NavSatFix only: `origin`, or
    the first fix). Raises DatasetImportError on an empty stream or a NaN / zero-quaternion pose."""
    msgtype = bag.check(topic, POSE_TYPES, "--poses")
    notes = [] if notes is None else notes
    stamps, values, frame_id = [], [], ""
    no_fix = nan_altitude = 0
    for index, (stamp, msg) in enumerate(bag.messages(topic)):
        if msgtype == NAVSAT:
            if int(msg.status.status) < 0:
                no_fix += 1
                continue
            altitude = float(msg.altitude)
            if math.isnan(altitude):
                nan_altitude += 1
                altitude = 0.0
            row = (float(msg.latitude), float(msg.longitude), altitude)
        else:
            row = tuple(float(v) for v in _pose_values(msgtype, msg))
            frame_id = frame_id or msg.header.frame_id
        if not all(math.isfinite(v) for v in row):
            raise DatasetImportError(f"{topic} message {index} (stamp {stamp} ns) of {bag.path} holds NaN or infinity: "
                                     f"{row}; repair the pose source or choose another --poses topic")
        if msgtype != NAVSAT and math.hypot(*row[3:]) < 1e-9:
            raise DatasetImportError(f"{topic} message {index} (stamp {stamp} ns) of {bag.path} has a zero quaternion "
                                     "(no orientation); choose a --poses topic with orientations")
        stamps.append(stamp)
        values.append(row)
    if no_fix:
        notes.append(f"{no_fix} fixes of {topic} without a fix (status NO_FIX) were dropped")
    if nan_altitude:
        notes.append(f"{nan_altitude} fixes of {topic} have no altitude (NaN); taken as 0 m")
    if not stamps:
        raise DatasetImportError(f"{topic} of {bag.path} holds no usable pose; choose another --poses topic")
    if msgtype != NAVSAT:
        return PoseStream.from_unsorted(np.array(stamps), np.array(values), frame_id.lstrip("/") or "map"), None
    # latitude, longitude, altitude in the position columns, sorted by stamp like any pose stream
    unit = np.tile([0.0, 0.0, 0.0, 1.0], (len(values), 1))
    fixes = PoseStream.from_unsorted(np.array(stamps), np.hstack([np.array(values), unit]))
    origin = origin or tuple(float(v) for v in fixes.poses[0, :3])
    enu = enu_from_geodetic(fixes.poses[:, 0], fixes.poses[:, 1], fixes.poses[:, 2], origin)
    notes.append(f"poses from GNSS fixes: east-north-up metres around latitude {origin[0]:.7f}, longitude "
                 f"{origin[1]:.7f}, altitude {origin[2]:.2f} m; headings are the direction of travel")
    return PoseStream(fixes.stamps, poses_from_fixes(enu), "map"), origin
