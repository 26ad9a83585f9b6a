"""The pure parts of the route importer: interpolation, GNSS to ENU, headings, keyframes, ground truth."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vpr_voter.stages.geometry import quaternion_from_yaw, rotation_angle, slerp, yaw_of
from vpr_voter.importers.ground_truth import PlacesNear
from vpr_voter.importers.poses import (KeyframeSelector, PoseStream, enu_from_geodetic, headings_from_track,
                                       interpolate)


def stream(stamps, xy_yaw):
    xy_yaw = np.asarray(xy_yaw, float)
    poses = np.hstack([xy_yaw[:, :2], np.zeros((len(xy_yaw), 1)), quaternion_from_yaw(xy_yaw[:, 2])])
    return PoseStream.from_unsorted(np.asarray(stamps), poses)


def test_positions_are_linear_and_orientations_slerped_between_the_two_poses_around_a_stamp():
    s = stream([0, 100, 200], [[0, 0, 0.0], [10, 0, math.pi / 2], [10, 10, math.pi / 2]])
    poses, inside = interpolate(s, np.array([25, 100, 150, 200]))
    assert inside.all()
    assert np.allclose(poses[:, :2], [[2.5, 0], [10, 0], [10, 5], [10, 10]])
    assert yaw_of(poses[:, 3:]).tolist() == pytest.approx([math.pi / 8, math.pi / 2, math.pi / 2, math.pi / 2])


def test_stamps_outside_the_span_have_no_pose_and_unsorted_or_repeated_poses_are_ordered():
    s = stream([200, 0, 100, 100], [[2, 0, 0], [0, 0, 0], [9, 9, 0], [1, 0, 0]])
    assert s.stamps.tolist() == [0, 100, 200] and s.poses[1, 0] == 1.0  # the last of the repeated stamp
    poses, inside = interpolate(s, np.array([-1, 0, 201]))
    assert inside.tolist() == [False, True, False] and np.isnan(poses[0]).all()


def test_slerp_takes_the_short_way_round():
    a, b = quaternion_from_yaw(math.radians(170)), -quaternion_from_yaw(math.radians(-170))  # b's sign flipped
    middle = slerp(a, b, np.array([0.5]))
    assert abs(abs(yaw_of(middle)[0]) - math.pi) < 1e-9  # through 180 degrees, not through 0


def test_enu_of_fixes_north_and_east_of_the_origin():
    origin = (48.0, 11.0, 500.0)
    north = enu_from_geodetic(np.array([48.0 + 100 / 111_200]), np.array([11.0]), np.array([500.0]), origin)[0]
    east = enu_from_geodetic(np.array([48.0]), np.array([11.0 + 100 / (111_320 * math.cos(math.radians(48)))]),
                             np.array([510.0]), origin)[0]
    assert north == pytest.approx([0.0, 100.0, 0.0], abs=0.5)
    assert east[:2] == pytest.approx([100.0, 0.0], abs=0.5) and east[2] == pytest.approx(10.0, abs=0.1)


def test_headings_follow_the_direction_of_travel_and_standing_still_keeps_the_next_known():
    track = np.array([[0, 0, 0], [0, 0, 0], [5, 0, 0], [10, 0, 0], [10, 5, 0], [10, 10, 0]], float)
    yaw = headings_from_track(track, min_step=1.0)
    assert yaw[[0, 1, 2]].tolist() == pytest.approx([0.0, 0.0, 0.0])
    assert yaw[3] == pytest.approx(math.pi / 4) and yaw[5] == pytest.approx(math.pi / 2)
    assert headings_from_track(np.zeros((3, 3))).tolist() == [0.0, 0.0, 0.0]


def test_keyframes_every_metres_or_degrees_and_every_image_by_default():
    poses = [np.r_[x, 0, 0, quaternion_from_yaw(yaw)[0]] for x, yaw in [(0, 0), (1, 0), (2.1, 0), (2.2, 0.6), (2.3, 0.7)]]
    assert [KeyframeSelector().keep(p) for p in poses] == [True] * 5
    by_distance = KeyframeSelector(distance=2.0)
    assert [by_distance.keep(p) for p in poses] == [True, False, True, False, False]
    by_both = KeyframeSelector(distance=2.0, angle_deg=30)
    assert [by_both.keep(p) for p in poses] == [True, False, True, True, False]
    with pytest.raises(ValueError):
        KeyframeSelector(distance=-1)
    assert rotation_angle(poses[0][3:], poses[3][3:])[0] == pytest.approx(0.6)


def test_ground_truth_is_the_references_within_the_radius_and_angle():
    refs = [(0, 0, 0, *quaternion_from_yaw(0)[0]), (4, 3, 50, *quaternion_from_yaw(0)[0]), None,
            (6, 0, 0, *quaternion_from_yaw(math.pi)[0])]
    query = (0, 0, 0, *quaternion_from_yaw(0.1)[0])
    assert PlacesNear(refs, radius=5.0).correct_ids(query) == [0, 1]  # horizontal: z of 50 m does not count
    assert PlacesNear(refs, radius=6.0).correct_ids(query) == [0, 1, 3]
    assert PlacesNear(refs, radius=6.0, angle_deg=45).correct_ids(query) == [0, 1]
    with pytest.raises(ValueError, match="radius must be > 0"):
        PlacesNear(refs, radius=0.0)
