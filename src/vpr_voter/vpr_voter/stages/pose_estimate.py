"""The pose of a decided place, with a covariance an EKF can weigh: from the map's place spacing around
the place and the probability that the decision is right.

Definitions (all computed by `estimate_pose`, no ROS import):
- candidates: the first `candidates` ids of the fused ranking (best first) that have a pose in the map;
  ids without a pose, out of range or negative (padding) are passed over.
- weights: each candidate's support above the best place left out: its score minus the baseline, the
  score of the first finite-scored id ranked after the last candidate (when every ranked id is a
  candidate: min(0, lowest candidate score), as an unranked id scores 0 under most rules), clipped at
  0; non-finite scores weigh 0; then divided by their sum (every candidate weighs the same when they
  sum to 0). Rule scores have arbitrary offsets (an IRV score of 2 means little by itself), so the
  weights do not change when a constant is added to every score (whenever some ranked id is left out)
  or when the scores are multiplied by a positive factor.
- the pose: the top candidate's pose (the place the rule decided, the one PlaceMatch names). A weighted
  mean of two distant candidates would be a place between them that nobody voted for.
- spacing d of a place (`place_spacing`): the mean horizontal (x, y) distance from it to the two nearest
  other posed places of the map (along a route: the places before and after it, whatever the ids' order);
  the distance to the one other place in a map of two, 0 in a map of one.
- p: the probability that the decision is right, PlaceMatch.confidence (the calibrated P(correct) when
  the voter has a calibration, else the rule's or the stage's confidence), clipped to [0, 1].
- covariance of (x, y, yaw), a mixture of two cases:
  - right (p): the truth lies within about one spacing of the decided place, per axis with an RMS error
    of s d: R = diag(s^2 d^2 + position_sigma_floor^2 (twice), yaw_sigma_floor^2); the floors are the map
    poses' own errors. s, the position scale, is the calibration's (`calibration.Calibration.
    position_scale`, learned from the right decisions of a run with poses), else DEFAULT_POSITION_SCALE,
    1/2: the truth uniform over the disc of radius d.
  - wrong (1 - p): the truth is anywhere plausible, at candidate i with probability weight i:
    W = R + the weighted second moment of the candidates' (x, y, yaw) differences from the reported pose
    (headings wrapped into [-pi, pi)); agreeing neighbours keep W near R, candidates at two ends of the
    map make it wide.
  - the covariance is the inverse of the mixture's expected information, (p R^-1 + (1 - p) W^-1)^-1
    (computed as W (p W + (1 - p) R)^+ R): R when the decision is surely right, W when it is surely
    wrong, about R / p in between when the candidates disagree, so an EKF weighs a decision in proportion
    to its probability. Not the mixture's second moment p R + (1 - p) W: with W tens of metres wide, a
    5 % chance of being wrong would make every right match's sigma metres wide (the EKF learns little
    from it) and a wrong one's so wide that a Mahalanobis gate passes it.
- z, roll, pitch are not observed: variance UNOBSERVED_VARIANCE each, uncorrelated with the rest
  (robot_localization should not fuse them: docs/localisation.md). Order and units of the 6 x 6 matrix:
  x y z roll pitch yaw as PoseWithCovarianceStamped holds it; m^2, rad^2, m rad.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from vpr_voter.stages.geometry import as_poses, euler, wrap


UNOBSERVED_VARIANCE = 1e6  # z, roll, pitch: m^2 / rad^2 that no VPR match measures
DEFAULT_POSITION_SCALE = 0.5  # s without a calibration: a uniform disc of radius d has per-axis variance d^2 / 4
PLANAR = (0, 1, 5)  # x, y, yaw: the axes a match observes, in the 6 x 6 covariance


@dataclass(frozen=True, eq=False)
class PoseEstimate:
    """A pose in the map frame and its 6 x 6 covariance; which candidates it came from, with weights."""

    position: np.ndarray  # (3,) x, y, z in metres
    orientation: np.ndarray  # (4,) unit quaternion x, y, z, w
    covariance: np.ndarray  # (6, 6) x y z roll pitch yaw
    reference_id: int  # the reported (top) candidate
    candidates: tuple[int, ...]
    weights: tuple[float, ...]

    @property
    def covariance_row_major(self) -> list[float]:
        """The 36 values of PoseWithCovarianceStamped.pose.covariance."""
        return [float(v) for v in self.covariance.ravel()]


def candidate_weights(scores: np.ndarray, baseline: float | None = None) -> np.ndarray:
    """Non-negative weights summing to 1 from the candidates' rule scores and the baseline (the score of
    the best place left out; None: min(0, lowest finite score)), as the module defines them."""
    scores = np.asarray(scores, dtype=np.float64)
    finite = np.isfinite(scores)
    if baseline is None or not np.isfinite(baseline):
        baseline = min(0.0, float(scores[finite].min())) if finite.any() else 0.0
    weights = np.where(finite, np.maximum(scores - baseline, 0.0), 0.0)
    total = weights.sum()
    return weights / total if total > 0 else np.full(len(scores), 1.0 / len(scores))


def place_spacing(poses: Sequence[Sequence[float] | None]) -> np.ndarray:
    """Per reference id, the spacing of the map around it (the module defines it); NaN for an id without a pose."""
    from scipy.spatial import cKDTree

    posed = [i for i, p in enumerate(poses) if p is not None]
    spacing = np.full(len(poses), np.nan)
    if len(posed) < 2:
        spacing[posed] = 0.0
        return spacing
    xy = as_poses([poses[i] for i in posed])[:, :2]
    distances, _ = cKDTree(xy).query(xy, k=min(3, len(posed)))
    spacing[posed] = distances[:, 1:].mean(axis=1)
    return spacing


def estimate_pose(ids: Sequence[int] | np.ndarray, scores: Sequence[float] | np.ndarray,
                  poses: Sequence[Sequence[float] | None], candidates: int = 5,
                  position_sigma_floor: float = 0.5, yaw_sigma_floor: float = 0.05, probability: float = 1.0,
                  spacing: Sequence[float] | np.ndarray | None = None,
                  position_scale: float = DEFAULT_POSITION_SCALE) -> PoseEstimate | None:
    """The pose of the fused ranking's best posed place and its covariance; None when no ranked id has a pose.

    `ids`, `scores`: the fused ranking and the rule's score of each (same length, best first).
    `poses`: per reference id, (x, y, z, qx, qy, qz, qw) or None (as `read_reference_poses` gives).
    `probability`: p, that the decision is right. `spacing`: `place_spacing(poses)`, computed here when None
    (pass it when estimating many poses on one map). `position_scale`: s of the module's definition.
    """
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if len(ids) != len(scores):
        raise ValueError(f"the ranking has {len(ids)} ids but {len(scores)} scores")
    if candidates < 1:
        raise ValueError(f"candidates must be >= 1, got {candidates}")
    if position_sigma_floor < 0 or yaw_sigma_floor < 0:
        raise ValueError("the sigma floors must be >= 0")
    if not (np.isfinite(position_scale) and position_scale > 0):
        raise ValueError(f"the position scale must be a positive number, got {position_scale}")
    if not 0.0 <= probability <= 1.0:
        raise ValueError(f"the probability must be in [0, 1], got {probability}")
    chosen = [f for f, i in enumerate(ids) if 0 <= i < len(poses) and poses[i] is not None][:candidates]
    if not chosen:
        return None
    chosen_ids = ids[chosen]
    left_out = scores[chosen[-1] + 1:]
    left_out = left_out[np.isfinite(left_out)]
    weights = candidate_weights(scores[chosen], float(left_out[0]) if len(left_out) else None)
    places = as_poses([poses[i] for i in chosen_ids])
    angles = euler(places[:, 3:])
    differences = np.hstack([places[:, :2] - places[0, :2], wrap(angles[:, 2:] - angles[0, 2:])])  # (k, 3): x y yaw
    d = float((place_spacing(poses) if spacing is None else np.asarray(spacing, dtype=np.float64))[chosen_ids[0]])
    right = np.diag([(position_scale * d) ** 2 + position_sigma_floor ** 2] * 2 + [yaw_sigma_floor ** 2])
    wrong = right + (differences * weights[:, None]).T @ differences
    planar = wrong @ np.linalg.pinv(probability * wrong + (1 - probability) * right) @ right
    covariance = np.diag(np.full(6, UNOBSERVED_VARIANCE))
    covariance[np.ix_(PLANAR, PLANAR)] = (planar + planar.T) / 2
    return PoseEstimate(places[0, :3].copy(), places[0, 3:].copy(), covariance, int(chosen_ids[0]),
                        tuple(int(i) for i in chosen_ids), tuple(float(w) for w in weights))
