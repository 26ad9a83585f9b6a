"""Pose streams of a robot run: interpolation to image stamps, GNSS fixes to a local frame, keyframes.

Pure numpy (no bag, no ROS). A stream is sorted stamps (ns) with (N, 7) poses (x, y, z, qx, qy, qz, qw).
- `interpolate`: the pose at a stamp, linear in position and slerp in orientation between the two
  poses around it; a stamp outside [first, last] pose stamp has none (the importer drops and counts it).
- `enu_from_geodetic`: WGS-84 latitude, longitude, altitude to east-north-up metres around an origin.
- `headings_from_track`: GNSS gives no orientation; the heading of each fix is the direction of travel
  (from the nearest fixes at least `min_step` metres behind and ahead), so a forward-looking camera's
  yaw; where the robot never moved it is 0.
- `KeyframeSelector`: keep an image when the pose moved `distance` metres or turned `angle` degrees
  since the last kept one (0 = that criterion off; both 0 = keep every image).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpr_voter.stages.geometry import planar_distance, quaternion_from_yaw, rotation_angle, slerp

WGS84_A = 6_378_137.0
WGS84_E2 = 6.69437999014e-3


@dataclass(frozen=True, eq=False)
class PoseStream:
    """Poses by stamp: `stamps` (N,) int64 strictly increasing, `poses` (N, 7) with unit quaternions."""

    stamps: np.ndarray
    poses: np.ndarray
    frame_id: str = "map"

    @classmethod
    def from_unsorted(cls, stamps: np.ndarray, poses: np.ndarray, frame_id: str = "map") -> "PoseStream":
        """Sorted by stamp; of poses sharing a stamp the last one counts."""
        stamps = np.asarray(stamps, np.int64)
        poses = np.asarray(poses, np.float64).reshape(-1, 7)
        order = np.argsort(stamps, kind="stable")
        stamps, poses = stamps[order], poses[order]
        last = np.r_[stamps[1:] != stamps[:-1], True] if len(stamps) else np.zeros(0, bool)
        poses = poses[last].copy()
        if len(poses):
            poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
        return cls(stamps[last], poses, frame_id)

    def __len__(self) -> int:
        return len(self.stamps)

    @property
    def span(self) -> tuple[int, int]:
        return int(self.stamps[0]), int(self.stamps[-1])


def interpolate(stream: PoseStream, stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M, 7) poses at `stamps` and an (M,) mask of the stamps inside the stream's span (rows outside are NaN)."""
    stamps = np.atleast_1d(np.asarray(stamps, np.int64))
    out = np.full((len(stamps), 7), np.nan)
    if not len(stream):
        return out, np.zeros(len(stamps), bool)
    inside = (stamps >= stream.stamps[0]) & (stamps <= stream.stamps[-1])
    s = stamps[inside]
    upper = np.clip(np.searchsorted(stream.stamps, s, side="left"), 0, len(stream) - 1)
    lower = np.where(stream.stamps[upper] == s, upper, np.maximum(upper - 1, 0))
    span = (stream.stamps[upper] - stream.stamps[lower]).astype(np.float64)
    t = np.where(span > 0, (s - stream.stamps[lower]) / np.where(span > 0, span, 1.0), 0.0)
    a, b = stream.poses[lower], stream.poses[upper]
    out[inside, :3] = a[:, :3] + t[:, None] * (b[:, :3] - a[:, :3])
    out[inside, 3:] = slerp(a[:, 3:], b[:, 3:], t) if len(s) else np.zeros((0, 4))
    return out, inside


def enu_from_geodetic(latitude: np.ndarray, longitude: np.ndarray, altitude: np.ndarray,
                      origin: tuple[float, float, float]) -> np.ndarray:
    """(N, 3) east, north, up metres of WGS-84 fixes (degrees, metres) around `origin` (lat, lon, alt)."""

    def ecef(lat, lon, alt):
        lat, lon = np.radians(lat), np.radians(lon)
        n = WGS84_A / np.sqrt(1 - WGS84_E2 * np.sin(lat) ** 2)
        return np.stack([(n + alt) * np.cos(lat) * np.cos(lon), (n + alt) * np.cos(lat) * np.sin(lon),
                         (n * (1 - WGS84_E2) + alt) * np.sin(lat)], axis=-1)

    lat0, lon0, alt0 = origin
    d = ecef(np.asarray(latitude, float), np.asarray(longitude, float), np.asarray(altitude, float)) - ecef(lat0, lon0, alt0)
    la, lo = np.radians(lat0), np.radians(lon0)
    east = -np.sin(lo) * d[..., 0] + np.cos(lo) * d[..., 1]
    north = -np.sin(la) * np.cos(lo) * d[..., 0] - np.sin(la) * np.sin(lo) * d[..., 1] + np.cos(la) * d[..., 2]
    up = np.cos(la) * np.cos(lo) * d[..., 0] + np.cos(la) * np.sin(lo) * d[..., 1] + np.sin(la) * d[..., 2]
    return np.stack([east, north, up], axis=-1)


def headings_from_track(positions: np.ndarray, min_step: float = 1.0) -> np.ndarray:
    """(N,) yaw of the direction of travel at each position (see the module's definition)."""
    positions = np.asarray(positions, np.float64).reshape(-1, 3)
    n = len(positions)
    yaw = np.full(n, np.nan)
    for i in range(n):
        behind = next((j for j in range(i - 1, -1, -1) if planar_distance(positions[j], positions[i])[0] >= min_step), i)
        ahead = next((j for j in range(i + 1, n) if planar_distance(positions[j], positions[i])[0] >= min_step), i)
        if ahead != behind:
            d = positions[ahead] - positions[behind]
            yaw[i] = np.arctan2(d[1], d[0])
    known = np.flatnonzero(np.isfinite(yaw))
    if not len(known):
        return np.zeros(n)
    return yaw[known[np.clip(np.searchsorted(known, np.arange(n)), 0, len(known) - 1)]] if len(known) < n else yaw


def poses_from_fixes(enu: np.ndarray, min_step: float = 1.0) -> np.ndarray:
    """(N, 7) poses of ENU positions, oriented along the direction of travel."""
    return np.hstack([enu, quaternion_from_yaw(headings_from_track(enu, min_step))])


class KeyframeSelector:
    """Online keyframe choice along a run (see the module's definition)."""

    def __init__(self, distance: float = 0.0, angle_deg: float = 0.0) -> None:
        if distance < 0 or angle_deg < 0:
            raise ValueError("keyframe distance and angle must be >= 0")
        self.distance, self.angle = float(distance), np.radians(float(angle_deg))
        self.last: np.ndarray | None = None

    def keep(self, pose: np.ndarray) -> bool:
        pose = np.asarray(pose, np.float64)
        if self.last is None or (self.distance == 0 and self.angle == 0):
            self.last = pose
            return True
        moved = self.distance > 0 and np.linalg.norm(pose[:3] - self.last[:3]) >= self.distance
        turned = self.angle > 0 and rotation_angle(pose[3:], self.last[3:])[0] >= self.angle
        if moved or turned:
            self.last = pose
            return True
        return False
