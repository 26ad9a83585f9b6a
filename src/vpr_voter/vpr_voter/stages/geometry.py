"""Poses as numpy arrays: quaternions (x, y, z, w), their Euler angles, headings and planar distances.

A pose array is (N, 7): x, y, z in metres and the unit quaternion qx, qy, qz, qw (ROS order).
Angles are radians; `wrap` maps them into [-pi, pi). Roll, pitch, yaw are the fixed-axis rotations
about x, y, z that ROS's 6x6 pose covariance orders after x, y, z.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np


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


def euler(quaternions: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw of (N, 4) quaternions (x, y, z, w)."""
    q = np.asarray(quaternions, dtype=np.float64).reshape(-1, 4)
    x, y, z, w = q.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def yaw_of(quaternions: np.ndarray) -> np.ndarray:
    """(N,) heading (rotation about z) of (N, 4) quaternions."""
    return euler(quaternions)[:, 2]


def quaternion_from_yaw(yaw: np.ndarray | float) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) of rotations by `yaw` about z."""
    yaw = np.atleast_1d(np.asarray(yaw, dtype=np.float64))
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) angle in [0, pi] of the rotation from quaternions a to b (both (N, 4), unit)."""
    dot = np.abs(np.sum(np.asarray(a).reshape(-1, 4) * np.asarray(b).reshape(-1, 4), axis=1))
    return 2 * np.arccos(np.clip(dot, 0.0, 1.0))


def planar_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Horizontal (x, y) distance in metres between poses or positions a (N, >=2) and b (N or 1, >=2)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    return np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1])


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 4) spherical linear interpolation from unit quaternions a to b (N, 4) at fractions t (N,)."""
    a, b = np.asarray(a, np.float64).reshape(-1, 4), np.asarray(b, np.float64).reshape(-1, 4).copy()
    t = np.asarray(t, np.float64).reshape(-1, 1)
    dot = np.sum(a * b, axis=1, keepdims=True)
    b[dot[:, 0] < 0] *= -1  # the shorter way round
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin[:, 0] < 1e-6
    wa = np.where(near[:, None], 1 - t, np.sin((1 - t) * theta) / np.where(near[:, None], 1.0, sin))
    wb = np.where(near[:, None], t, np.sin(t * theta) / np.where(near[:, None], 1.0, sin))
    out = wa * a + wb * b
    return out / np.linalg.norm(out, axis=1, keepdims=True)
