"""Synthetic robot recordings for the importer tests, written with rosbags (no ROS): a camera topic
(Image or CompressedImage) and a pose topic (Odometry, PoseStamped, PoseWithCovarianceStamped or
NavSatFix) at its own rate, along a route of posed images (route-campus by default: ../shared's, or where
that is missing the same 72 places taken from the bundled map bag bags/campus/map, see `campus_folder`).

The robot passes waypoint i (x, y, yaw) at time start + i * image_period and takes image i there; between
waypoints it moves in a straight line and turns uniformly, and the pose topic samples that motion at
`pose_rate` Hz on a grid offset from the camera's, so image poses must be interpolated.
"""
from __future__ import annotations

import atexit
import csv
import functools
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from conftest import REPO, SHARED

CAMPUS = SHARED / "data" / "route-campus"
CAMPUS_MAP = REPO / "bags" / "campus" / "map"
START_NS = 1_700_000_000 * 1_000_000_000
ORIGIN = (35.6812, 139.7671, 40.0)  # a geodetic origin for NavSatFix runs
EARTH_R = 6_378_137.0


def campus_is_real() -> bool:
    """Whether `campus_folder` is ../shared's route-campus (the original PNGs), not the bag's copy."""
    return CAMPUS.is_dir()


@functools.cache
def campus_folder() -> Path:
    """A folder in route-campus's layout (image_N.png, N = 0..71, and data.csv: name, x, y, yaw per row):
    ../shared's route-campus, or where that is missing one written once per test process to a temporary
    folder from the bundled map bag: its references' JPEGs decoded to PNG (the originals as the bag's JPEG
    re-encoding left them) and their poses (the bag's, interpolated from odometry at each image)."""
    if campus_is_real():
        return CAMPUS
    from vpr_msgs_py.dataset_bags import read_reference_map
    from vpr_voter.stages.geometry import yaw_of

    scratch = Path(tempfile.mkdtemp(prefix="vpr-tests-"))
    atexit.register(shutil.rmtree, scratch, ignore_errors=True)
    folder = scratch / "route-campus"
    folder.mkdir()
    found = read_reference_map(CAMPUS_MAP)
    poses = np.array(found.poses, dtype=np.float64)
    rows = []
    for i, (image, (x, y), yaw) in enumerate(zip(found.images, poses[:, :2], yaw_of(poses[:, 3:]))):
        cv2.imwrite(str(folder / f"image_{i}.png"), image)
        rows.append(f"image_{i}.png,{float(x)!r},{float(y)!r},{float(yaw)!r}")
    (folder / "data.csv").write_text("\n".join(rows) + "\n")
    return folder


def campus_route() -> tuple[list[Path], np.ndarray]:
    """route-campus's image files (`campus_folder`) in natural order and their (N, 3) x, y, yaw."""
    folder = campus_folder()
    rows = list(csv.reader(open(folder / "data.csv")))
    rows.sort(key=lambda r: int(r[0].split("_")[1].split(".")[0]))
    return [folder / r[0] for r in rows], np.array([[float(v) for v in r[1:4]] for r in rows])


def changed(image: np.ndarray, seed: int, shift: int = 4, gain: float = 0.8, bias: float = 12.0) -> np.ndarray:
    """A second visit's view: darker, offset, a few pixels to the side, with sensor noise."""
    rng = np.random.default_rng(seed)
    out = np.roll(image.astype(np.float32), shift, axis=1) * gain + bias + rng.normal(0, 4, image.shape)
    return np.clip(out, 0, 255).astype(np.uint8)


@dataclass
class RobotRun:
    """What to record; `write` returns the images' stamps and true poses."""

    images: list[np.ndarray]
    waypoints: np.ndarray  # (N, 3) x, y, yaw
    image_type: str = "compressed"  # or "raw"
    pose_type: str = "odometry"  # posestamped | posecov | navsat
    image_period: float = 1.0
    pose_rate: float = 20.0
    pose_offset: float = 0.037  # the pose grid's offset from the camera's, seconds
    pose_margin: tuple[float, float] = (1.0, 1.0)  # seconds of poses before the first / after the last image
    storage: str = "mcap"  # or "sqlite3"
    image_topic: str = "/camera/image"
    pose_topic: str = "/odom"
    frame_id: str = "map"
    start_ns: int = START_NS
    jpeg_quality: int = 90
    extra: dict[str, Callable] = field(default_factory=dict)  # hooks: "pose"(i, msg), "image"(i, msg)

    def image_stamps(self) -> np.ndarray:
        return self.start_ns + (np.arange(len(self.images)) * self.image_period * 1e9).astype(np.int64)

    def true_poses(self) -> np.ndarray:
        """(N, 7) pose at each image (the waypoints)."""
        x, y, yaw = self.waypoints.T
        return np.stack([x, y, np.zeros_like(x), np.zeros_like(x), np.zeros_like(x), np.sin(yaw / 2), np.cos(yaw / 2)], 1)

    def pose_at(self, t_ns: np.ndarray) -> np.ndarray:
        """(M, 3) x, y, yaw along the route at times t (held constant before the first / after the last)."""
        u = np.clip((t_ns - self.start_ns) / (self.image_period * 1e9), 0, len(self.waypoints) - 1)
        i = np.minimum(np.floor(u).astype(int), len(self.waypoints) - 2)
        f = u - i
        a, b = self.waypoints[i], self.waypoints[i + 1]
        turn = (b[:, 2] - a[:, 2] + np.pi) % (2 * np.pi) - np.pi
        return np.stack([a[:, 0] + f * (b[:, 0] - a[:, 0]), a[:, 1] + f * (b[:, 1] - a[:, 1]), a[:, 2] + f * turn], 1)

    def pose_stamps(self) -> np.ndarray:
        first = self.start_ns - self.pose_margin[0] * 1e9 + self.pose_offset * 1e9
        last = self.image_stamps()[-1] + self.pose_margin[1] * 1e9
        return np.arange(first, last, 1e9 / self.pose_rate).astype(np.int64)

    def write(self, path: Path) -> tuple[np.ndarray, np.ndarray]:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        T = store.types
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        image_msgtype = "sensor_msgs/msg/CompressedImage" if self.image_type == "compressed" else "sensor_msgs/msg/Image"
        pose_msgtype = {"odometry": "nav_msgs/msg/Odometry", "posestamped": "geometry_msgs/msg/PoseStamped",
                        "posecov": "geometry_msgs/msg/PoseWithCovarianceStamped",
                        "navsat": "sensor_msgs/msg/NavSatFix"}[self.pose_type]

        def header(t, frame):
            stamp = T["builtin_interfaces/msg/Time"](sec=int(t // 10**9), nanosec=int(t % 10**9))
            return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

        def pose(x, y, yaw):
            position = T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)
            turn = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))
            return T["geometry_msgs/msg/Pose"](position=position, orientation=turn)

        def with_covariance(xyyaw):
            return T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(*xyyaw), covariance=np.zeros(36))

        still = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twist = T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](linear=still, angular=still),
                                                            covariance=np.zeros(36))
        messages = []
        for i, (t, xyyaw) in enumerate(zip(self.pose_stamps(), self.pose_at(self.pose_stamps()))):
            h = header(t, self.frame_id)
            if self.pose_type == "odometry":
                msg = T["nav_msgs/msg/Odometry"](header=h, child_frame_id="base_link", pose=with_covariance(xyyaw),
                                                 twist=twist)
            elif self.pose_type == "posestamped":
                msg = T["geometry_msgs/msg/PoseStamped"](header=h, pose=pose(*xyyaw))
            elif self.pose_type == "posecov":
                msg = T["geometry_msgs/msg/PoseWithCovarianceStamped"](header=h, pose=with_covariance(xyyaw))
            else:
                lat0, lon0, alt0 = ORIGIN
                lat = lat0 + np.degrees(xyyaw[1] / EARTH_R)
                lon = lon0 + np.degrees(xyyaw[0] / (EARTH_R * np.cos(np.radians(lat0))))
                msg = T["sensor_msgs/msg/NavSatFix"](header=h, status=T["sensor_msgs/msg/NavSatStatus"](status=0, service=1),
                                                     latitude=float(lat), longitude=float(lon), altitude=alt0,
                                                     position_covariance=np.zeros(9), position_covariance_type=0)
            if "pose" in self.extra:
                msg = self.extra["pose"](i, msg)
            messages.append((int(t), self.pose_topic, pose_msgtype, msg))
        for i, (t, image) in enumerate(zip(self.image_stamps(), self.images)):
            h = header(t, "camera")
            if self.image_type == "compressed":
                encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])[1]
                data = np.frombuffer(encoded.tobytes(), np.uint8)
                msg = T["sensor_msgs/msg/CompressedImage"](header=h, format="jpeg", data=data)
            else:
                rgb = np.ascontiguousarray(image[:, :, ::-1])
                msg = T["sensor_msgs/msg/Image"](header=h, height=rgb.shape[0], width=rgb.shape[1], encoding="rgb8",
                                                 is_bigendian=0, step=rgb.shape[1] * 3, data=rgb.reshape(-1))
            if "image" in self.extra:
                msg = self.extra["image"](i, msg)
            messages.append((int(t), self.image_topic, image_msgtype, msg))
        messages.sort(key=lambda m: m[0])
        with Writer(path, version=8, storage_plugin=plugin) as writer:
            connections = {}
            for t, topic, msgtype, msg in messages:
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
                writer.write(connections[topic], t, store.serialize_cdr(msg, msgtype))
        return self.image_stamps(), self.true_poses()


def campus_run(indices=None, second_visit: bool = False, offset: tuple[float, float] = (0.0, 0.0), **options) -> RobotRun:
    """A run along route-campus (images `indices`, default all); a second visit's images are `changed`
    and its waypoints offset by `offset` metres."""
    files, route = campus_route()
    indices = list(range(len(files))) if indices is None else list(indices)
    images = [cv2.imread(str(files[i]), cv2.IMREAD_COLOR) for i in indices]
    if second_visit:
        images = [changed(im, seed=i) for i, im in zip(indices, images)]
    waypoints = route[indices] + np.array([offset[0], offset[1], 0.0])
    return RobotRun(images=images, waypoints=waypoints, **options)
