"""Quaternions, Euler angles, slerp and rotation angles (vpr_voter.stages.geometry) against hand-computed cases."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vpr_voter.stages.geometry import euler, quaternion_from_yaw, rotation_angle, slerp, yaw_of


def about(axis: str, angle: float) -> np.ndarray:
    """The quaternion (x, y, z, w) of a rotation by `angle` about the x, y or z axis, by hand."""
    q = np.zeros(4)
    q["xyz".index(axis)], q[3] = math.sin(angle / 2), math.cos(angle / 2)
    return q


def product(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The Hamilton product p q of two quaternions (x, y, z, w): the rotation q, then p."""
    (px, py, pz, pw), (qx, qy, qz, qw) = p, q
    return np.array([pw * qx + px * qw + py * qz - pz * qy, pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw, pw * qw - px * qx - py * qy - pz * qz])


def rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The quaternion of fixed-axis roll, then pitch, then yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    return product(about("z", yaw), product(about("y", pitch), about("x", roll)))


def test_euler_angles_of_known_rotations():
    assert euler(about("x", 0.3))[0] == pytest.approx([0.3, 0.0, 0.0], abs=1e-12)
    assert euler(about("y", -0.4))[0] == pytest.approx([0.0, -0.4, 0.0], abs=1e-12)
    angles = euler(np.stack([rpy(0.1, -0.2, 2.5), -rpy(-3.0, 1.2, -1.0)]))  # q and -q: one rotation
    assert np.abs(angles - [[0.1, -0.2, 2.5], [-3.0, 1.2, -1.0]]).max() < 1e-12


def test_yaw_of_known_quaternions_and_its_inverse():
    yaws = np.array([0.0, 0.5, -2.0, math.pi / 2, 3.0])
    q = np.stack([about("z", y) for y in yaws])
    assert np.abs(yaw_of(q) - yaws).max() < 1e-12 and np.abs(yaw_of(-q) - yaws).max() < 1e-12
    assert np.array_equal(quaternion_from_yaw(yaws), q)
    assert quaternion_from_yaw(4.0)[0] == pytest.approx([0, 0, math.sin(2.0), math.cos(2.0)], abs=1e-15)  # w < 0 kept
    assert yaw_of(about("z", 0.7) * 3.0)[0] == pytest.approx(0.7, abs=1e-12)  # not normalised (was 1.76)
    assert yaw_of(np.array([0.0, 0.0, 1.0, 1.0]))[0] == pytest.approx(math.pi / 2, abs=1e-12)  # (was 2.03)


@pytest.mark.filterwarnings("ignore:Gimbal lock")
def test_pitch_near_gimbal_lock_is_exact():
    pitch = math.pi / 2 - 1e-8
    assert euler(rpy(0.2, pitch, 0.3))[0, 1] == pytest.approx(pitch, abs=1e-12)  # arcsin gave pi/2: off by 1e-8


@pytest.mark.filterwarnings("ignore:Gimbal lock")
@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2])
def test_euler_angles_at_gimbal_lock_make_the_rotation_again(pitch):
    """Only yaw - roll (pitch pi/2) or yaw + roll (-pi/2) is defined there: yaw is 0 and roll carries it."""
    roll, pitch_found, yaw = euler(rpy(0.2, pitch, 0.3))[0]
    assert yaw == 0.0 and pitch_found == pytest.approx(pitch, abs=1e-12)
    assert rotation_angle(rpy(roll, pitch_found, yaw), rpy(0.2, pitch, 0.3))[0] < 1e-9  # the angles were noise


def test_slerp_midpoints_ends_and_antipodal_quaternions():
    a, b = about("z", 0.0), about("z", math.pi / 2)
    assert slerp(a, b, np.array([0.5]))[0] == pytest.approx(about("z", math.pi / 4), abs=1e-12)
    assert slerp(a, -b, np.array([0.25]))[0] == pytest.approx(about("z", math.pi / 8), abs=1e-12)  # the short way
    c, d = rpy(0.3, -0.2, 1.0), rpy(-0.1, 0.4, -2.0)
    ends = slerp(np.stack([c, c]), np.stack([d, d]), np.array([0.0, 1.0]))
    assert ends[0] == pytest.approx(c, abs=1e-12) and ends[1] == pytest.approx(d, abs=1e-12)
    # q ~ -q: the same rotation, so every fraction gives a itself (not a turn through 360 degrees)
    assert slerp(np.stack([c] * 3), -np.stack([c] * 3), np.array([0.0, 0.5, 1.0])) == pytest.approx(np.stack([c] * 3),
                                                                                                  abs=1e-12)
    x, y = about("x", 1.0), product(about("y", 0.5), about("x", 1.0))  # one turn about y, from x
    assert slerp(x, y, np.array([0.4]))[0] == pytest.approx(product(about("y", 0.2), x), abs=1e-12)
    assert slerp(-x, y, np.array([0.4]))[0] == pytest.approx(-product(about("y", 0.2), x), abs=1e-12)  # a's side
    assert slerp(x * 2.0, y * 0.5, np.array([0.4]))[0] == pytest.approx(product(about("y", 0.2), x), abs=1e-12)


def test_the_angle_between_two_rotations():
    assert rotation_angle(about("z", 0.1), about("z", 0.7))[0] == pytest.approx(0.6, abs=1e-12)
    assert rotation_angle(about("x", 0.5), -about("x", -0.5))[0] == pytest.approx(1.0, abs=1e-12)
    assert rotation_angle(about("y", 0.0), about("y", math.pi))[0] == pytest.approx(math.pi, abs=1e-12)
    q = about("z", 0.5)
    assert rotation_angle(np.stack([q, q]), np.stack([q, -q])).tolist() == [0.0, 0.0]  # q ~ -q (arccos gave 3e-8)
    c = rpy(0.3, -0.2, 1.0)
    assert rotation_angle(c, product(c, about("x", 1e-9)))[0] == pytest.approx(1e-9, rel=1e-6)  # (arccos gave 0)
    assert rotation_angle(about("z", 0.0) * 0.5, about("z", 0.0))[0] == 0.0  # not normalised (was 2.09)
    assert rotation_angle(c, np.stack([c, product(about("z", 0.25), c)])).tolist() == pytest.approx([0.0, 0.25],
                                                                                                  abs=1e-12)
