"""Poses as numpy arrays: quaternions (x, y, z, w), their Euler angles, headings and planar distances.

A pose array is (N, 7): x, y, z in metres and the unit quaternion qx, qy, qz, qw (ROS order, the order
scipy.spatial.transform.Rotation takes). Angles are radians; `wrap` maps them into [-pi, pi). Roll, pitch,
yaw are the fixed-axis rotations about x, y, z that ROS's 6x6 pose covariance orders after x, y, z
(scipy's extrinsic "xyz" Euler angles); at gimbal lock (pitch within about 1e-7 rad of pi/2 or -pi/2,
where only yaw - roll or yaw + roll is defined) yaw is 0 and roll carries the rest. The functions that
read quaternions read each one's rotation: q and -q are one rotation, and any non-zero length will do.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation


def as_poses(poses: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """(N, 7) float64 array of poses, each quaternion normalised; raises ValueError on a bad shape,
    a non-finite value or a zero quaternion."""
    array = np.asarray(poses, dtype=np.float64).reshape(-1, 7) if len(poses) else np.zeros((0, 7))
    if not np.isfinite(array).all():
        raise ValueError("a pose holds NaN or infinity")
    norms = np.linalg.norm(array[:, 3:], axis=1)
    if (norms < 1e-9).any():
        raise ValueError("a pose's quaternion is zero (no orientation); use (0, 0, 0, 1) for none")
    out = array.copy()
    out[:, 3:] /= norms[:, None]
    return out


def wrap(angle: np.ndarray | float) -> np.ndarray | float:
    """The angle in [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def _rotations(quaternions: np.ndarray) -> Rotation:
    """The rotations of (N, 4) or (4,) quaternions (x, y, z, w)."""
    return Rotation.from_quat(np.asarray(quaternions, dtype=np.float64).reshape(-1, 4))


def euler(quaternions: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw of (N, 4) quaternions (x, y, z, w)."""
    return _rotations(quaternions).as_euler("xyz")


def yaw_of(quaternions: np.ndarray) -> np.ndarray:
    """(N,) heading (rotation about z) of (N, 4) quaternions."""
    return euler(quaternions)[:, 2]


def quaternion_from_yaw(yaw: np.ndarray | float) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) of rotations by `yaw` about z: (0, 0, sin(yaw / 2), cos(yaw / 2))."""
    return Rotation.from_euler("z", np.atleast_1d(np.asarray(yaw, dtype=np.float64))[:, None]).as_quat()


def rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) angle in [0, pi] of the rotation from quaternions a to b (both (N, 4), or one of them (4,))."""
    return (_rotations(a).inv() * _rotations(b)).magnitude()


def planar_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Horizontal (x, y) distance in metres between poses or positions a (N, >=2) and b (N or 1, >=2)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    return np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1])


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 4) spherical linear interpolation from quaternions a to b (N, 4) at fractions t (N,) in [0, 1]:
    a (a^-1 b)^t, the shorter way round (whatever the sign of b), on a's side of the sphere (the result's
    dot product with a is >= 0), a unit quaternion."""
    start = _rotations(a)
    step = (start.inv() * _rotations(b)).as_rotvec()  # the relative rotation, angle in [0, pi]
    return (start * Rotation.from_rotvec(np.asarray(t, dtype=np.float64).reshape(-1, 1) * step)).as_quat()
