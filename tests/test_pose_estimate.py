"""The pose of a decided place and its covariance: values against hand computations of the definitions."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vpr_voter.stages.pose_estimate import UNOBSERVED_VARIANCE, candidate_weights, estimate_pose


def planar(x: float, y: float, yaw: float = 0.0, z: float = 0.0):
    return (x, y, z, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def test_one_candidate_gives_its_pose_the_spacing_and_the_floors_alone():
    poses = [planar(0, 0), planar(3.0, 4.0, 0.5)]  # 5 m apart: spacing 5
    estimate = estimate_pose([1], [2.0], poses, position_sigma_floor=0.5, yaw_sigma_floor=0.05, probability=0.3)
    assert estimate.reference_id == 1 and estimate.candidates == (1,)
    assert estimate.position.tolist() == pytest.approx([3.0, 4.0, 0.0])
    assert estimate.orientation.tolist() == pytest.approx(list(poses[1][3:]))
    big = UNOBSERVED_VARIANCE  # one candidate: W = R, so p does not matter
    assert np.diag(estimate.covariance).tolist() == pytest.approx([5 ** 2 / 4 + 0.25] * 2 + [big, big, big, 0.0025])
    assert np.count_nonzero(estimate.covariance - np.diag(np.diag(estimate.covariance))) == 0


def test_a_surely_wrong_decisions_covariance_is_the_weighted_spread_about_the_reported_place_plus_r():
    poses = [planar(0, 0), planar(10, 0), planar(0, 20)]  # spacing of place 0: (10 + 20) / 2
    scores = [3.0, 1.0, 0.0]  # non-negative: used as they are, weights 0.75, 0.25, 0
    estimate = estimate_pose([0, 1, 2], scores, poses, position_sigma_floor=0.5, probability=0.0)
    assert estimate.weights == pytest.approx((0.75, 0.25, 0.0))
    cov = estimate.covariance
    r = 15.0 ** 2 / 4 + 0.25
    assert cov[0, 0] == pytest.approx(0.25 * 10 ** 2 + r)  # sum w (x - x_top)^2 + R
    assert cov[1, 1] == pytest.approx(r)  # the zero-weight candidate adds nothing
    assert cov[0, 1] == pytest.approx(0.0)
    assert estimate.position.tolist() == pytest.approx([0.0, 0.0, 0.0])  # the top candidate, not the mean


def test_agreeing_neighbours_give_a_tighter_pose_than_candidates_at_two_ends_of_the_map():
    poses = [planar(i * 3.0, 0.0) for i in range(40)]
    tight = estimate_pose([10, 11, 9, 12, 8], [5, 4, 3, 2, 1], poses, probability=0.0)
    wide = estimate_pose([10, 39, 0, 25, 30], [5, 4, 3, 2, 1], poses, probability=0.0)
    assert np.trace(tight.covariance[:2, :2]) < np.trace(wide.covariance[:2, :2]) / 20
    unsure = [estimate_pose(ids, [5, 4, 3, 2, 1], poses, probability=0.5)
              for ids in ([10, 11, 9, 12, 8], [10, 39, 0, 25, 30])]
    assert np.trace(unsure[0].covariance[:2, :2]) < np.trace(unsure[1].covariance[:2, :2])


def test_yaw_variance_is_the_weighted_circular_spread_of_headings_across_the_wrap():
    # headings +179 and -179 degrees are 2 degrees apart, not 358
    poses = [planar(0, 0, math.radians(179)), planar(0, 0, math.radians(-179))]
    estimate = estimate_pose([0, 1], [1.0, 1.0], poses, yaw_sigma_floor=0.05, probability=0.0)
    assert estimate.covariance[5, 5] == pytest.approx(0.5 * math.radians(2) ** 2 + 0.05 ** 2)
    assert estimate.covariance[3, 3] == UNOBSERVED_VARIANCE  # roll: not observed


def test_weights_are_support_above_the_best_place_left_out_so_offsets_and_scales_do_not_matter():
    poses = [planar(3.0 * i, 0) for i in range(8)]
    ids = [2, 3, 1, 7, 0, 5]
    estimate = estimate_pose(ids, [2.5, 2.25, 2.0, 2.0, 2.0, 2.0], poses, candidates=3)  # IRV-like: 2 is the floor
    assert estimate.weights == pytest.approx((2 / 3, 1 / 3, 0.0))  # baseline 2.0, the score of id 7 (left out)
    shifted = estimate_pose(ids, [102.5, 102.25, 102.0, 102.0, 102.0, 102.0], poses, candidates=3)
    scaled = estimate_pose(ids, [25.0, 22.5, 20.0, 20.0, 20.0, 20.0], poses, candidates=3)
    assert np.allclose(shifted.covariance, estimate.covariance) and np.allclose(scaled.covariance, estimate.covariance)


def test_without_a_place_left_out_unranked_places_count_as_score_0():
    """Top-1 ballots of three techniques: two for place 0, one for place 5, 15 m away: not a certain pose."""
    poses = [planar(3.0 * i, 0) for i in range(8)]
    estimate = estimate_pose([0, 5], [2.0, 1.0], poses, probability=0.0)
    assert estimate.weights == pytest.approx((2 / 3, 1 / 3))
    assert estimate.covariance[0, 0] == pytest.approx(15.0 ** 2 / 3 + 4.5 ** 2 / 4 + 0.25)  # spacing (3 + 6) / 2


def test_negative_and_non_finite_scores_are_shifted_and_zeroed_equal_scores_weigh_the_same():
    assert candidate_weights(np.array([1.0, -1.0, -3.0])).tolist() == pytest.approx([4 / 6, 2 / 6, 0.0])
    assert candidate_weights(np.array([2.0, -np.inf, np.nan])).tolist() == pytest.approx([1.0, 0.0, 0.0])
    assert candidate_weights(np.array([0.0, 0.0])).tolist() == pytest.approx([0.5, 0.5])
    assert candidate_weights(np.array([3.0, 3.0]), baseline=3.0).tolist() == pytest.approx([0.5, 0.5])


def test_only_the_first_candidates_ids_with_poses_count_and_none_without_any():
    poses = [None, planar(1, 0), None, planar(2, 0), planar(3, 0), planar(100, 0)]
    estimate = estimate_pose([-1, 0, 2, 1, 7, 3, 4, 5], [9, 8, 7, 6, 5, 4, 3, 2], poses, candidates=3)
    assert estimate.candidates == (1, 3, 4) and estimate.reference_id == 1
    assert estimate_pose([0, 2], [1.0, 0.5], poses) is None
    assert estimate_pose([], [], poses) is None


def test_the_covariance_is_symmetric_positive_definite_and_row_major():
    rng = np.random.default_rng(4)
    poses = []
    for _ in range(20):
        q = rng.normal(size=4)
        poses.append((*rng.normal(0, 20, 3), *(q / np.linalg.norm(q))))
    for p in (1.0, 0.7, 0.0):
        cov = estimate_pose(rng.permutation(20), rng.random(20), poses, candidates=6, probability=p).covariance
        observed = cov[np.ix_((0, 1, 5), (0, 1, 5))]  # x, y, yaw; the rest: UNOBSERVED_VARIANCE, uncorrelated
        assert np.allclose(cov, cov.T) and np.linalg.eigvalsh(observed).min() >= 0.05 ** 2 - 1e-12
    estimate = estimate_pose(rng.permutation(20), rng.random(20), poses, candidates=6)
    assert estimate.covariance_row_major == pytest.approx(estimate.covariance.ravel().tolist())
    assert len(estimate.covariance_row_major) == 36


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="3 ids but 2 scores"):
        estimate_pose([0, 1, 2], [1, 2], [planar(0, 0)] * 3)
    with pytest.raises(ValueError, match="candidates must be >= 1"):
        estimate_pose([0], [1], [planar(0, 0)], candidates=0)
    with pytest.raises(ValueError, match="NaN"):
        estimate_pose([0], [1], [(np.nan, 0, 0, 0, 0, 0, 1)])


# ---- the covariance an EKF can weigh: spacing x probability (issue 25) ----

def test_place_spacing_is_the_mean_distance_to_the_two_nearest_other_places():
    from vpr_voter.stages.pose_estimate import place_spacing

    poses = [planar(0, 0), planar(3, 0), planar(6, 0), None, planar(12, 0, z=50.0)]  # z does not count
    spacing = place_spacing(poses)
    assert spacing[:3].tolist() == pytest.approx([4.5, 3.0, 4.5]) and spacing[4] == pytest.approx(7.5)
    assert np.isnan(spacing[3])  # no pose, no spacing
    assert place_spacing([planar(1, 1)]).tolist() == [0.0]
    assert place_spacing([planar(0, 0), planar(0, 2)]).tolist() == [2.0, 2.0]


def test_a_right_decision_lies_within_one_spacing_whatever_the_candidates_spread():
    """p = 1: the truth is uniform over the disc of radius one spacing d: d^2 / 4 per horizontal axis, plus the
    position floor^2; the heading the floor's; the candidates' spread (here 60 m) adds nothing."""
    poses = [planar(3.0 * i, 0.0) for i in range(40)]
    estimate = estimate_pose([10, 30, 0], [3.0, 2.0, 1.0], poses, probability=1.0, position_sigma_floor=0.5)
    cov = estimate.covariance
    assert cov[0, 0] == pytest.approx(3.0 ** 2 / 4 + 0.25) and cov[1, 1] == pytest.approx(3.0 ** 2 / 4 + 0.25)
    assert cov[0, 1] == pytest.approx(0.0) and cov[5, 5] == pytest.approx(0.05 ** 2)
    sparse = estimate_pose([10, 30, 0], [3.0, 2.0, 1.0], [planar(9.0 * i, 0.0) for i in range(40)], probability=1.0)
    assert sparse.covariance[0, 0] == pytest.approx(9.0 ** 2 / 4 + 0.25)  # a map 3x sparser: 9x the variance


def test_a_decision_right_with_probability_half_weighs_half_the_information_of_each_component():
    """p = 0.5: the covariance is the inverse of the expected information, (p R^-1 + (1 - p) W^-1)^-1, with R the
    right component (spacing) and W the wrong one (R plus the candidates' spread about the reported place)."""
    poses = [planar(4.0 * i, 0.0) for i in range(10)]
    # candidates 2 (reported) and 5, 12 m along x, weights 2/3 and 1/3: W_xx = R_xx + 12^2 / 3, W_yy = R_yy
    estimate = estimate_pose([2, 5], [2.0, 1.0], poses, probability=0.5, position_sigma_floor=0.0, candidates=2)
    assert estimate.weights == pytest.approx((2 / 3, 1 / 3))  # no place left out: baseline 0
    r, w = 4.0 ** 2 / 4, 4.0 ** 2 / 4 + 12.0 ** 2 / 3
    assert estimate.covariance[0, 0] == pytest.approx(1 / (0.5 / r + 0.5 / w))  # 7.6 m^2, not the mean 26
    assert estimate.covariance[1, 1] == pytest.approx(r)  # the candidates agree across the route: R alone
    right = estimate_pose([2, 5], [2.0, 1.0], poses, probability=1.0, position_sigma_floor=0.0, candidates=2)
    wrong = estimate_pose([2, 5], [2.0, 1.0], poses, probability=0.0, position_sigma_floor=0.0, candidates=2)
    assert right.covariance[0, 0] == pytest.approx(r) and wrong.covariance[0, 0] == pytest.approx(w)
    assert right.covariance[0, 0] < estimate.covariance[0, 0] < wrong.covariance[0, 0]


def test_unobserved_axes_get_a_large_uncorrelated_variance():
    poses = [(3.0 * i, 0.0, 2.0 * i, 0.0, 0.0, 0.0, 1.0) for i in range(10)]  # z varies: still not measured
    for p in (1.0, 0.5, 0.0):
        cov = estimate_pose([4, 8, 1], [3.0, 2.0, 1.0], poses, probability=p).covariance
        assert UNOBSERVED_VARIANCE >= 1e6 and [cov[i, i] for i in (2, 3, 4)] == [UNOBSERVED_VARIANCE] * 3
        for i in (2, 3, 4):
            assert np.count_nonzero(np.delete(cov[i], i)) == 0 and np.count_nonzero(np.delete(cov[:, i], i)) == 0


def test_a_probability_outside_0_1_is_refused():
    with pytest.raises(ValueError, match="probability must be in"):
        estimate_pose([0], [1.0], [planar(0, 0)], probability=1.5)
    with pytest.raises(ValueError, match="probability must be in"):
        estimate_pose([0], [1.0], [planar(0, 0)], probability=float("nan"))


def test_a_calibrations_position_scale_sets_a_right_decisions_position_sigma():
    poses = [planar(0, 0), planar(3.0, 4.0)]  # spacing 5
    estimate = estimate_pose([1], [2.0], poses, position_sigma_floor=0.5, probability=1.0, position_scale=0.2)
    assert np.diag(estimate.covariance)[:2].tolist() == pytest.approx([(0.2 * 5) ** 2 + 0.25] * 2)
    default = estimate_pose([1], [2.0], poses, position_sigma_floor=0.5, probability=1.0)
    assert np.diag(default.covariance)[:2].tolist() == pytest.approx([(0.5 * 5) ** 2 + 0.25] * 2)  # d^2 / 4
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="position scale must be a positive number"):
            estimate_pose([1], [2.0], poses, position_scale=bad)
