"""Localisation metrics: how far the decided place's pose lies from the query's true pose.

For query q with true pose P_q and decided reference w_q (the rule's winner, or a technique's top-1):
- position error e_q = horizontal (x-y) distance between P_q and the pose of w_q in the map, metres;
  heading error h_q = |yaw difference| wrapped into [0, pi], radians;
- recall within R m = share of the posed queries with e_q <= R; within R m and A degrees = share
  with e_q <= R and h_q <= A. A query without a decision (w_q = -1) or whose winner has no pose counts
  as a miss, so recalls are over every query with a true pose;
- median and 90th-percentile position error over the queries that got a posed decision.
Radii 5, 10 and 25 m; the angle 30 degrees (a forward camera's place seen in roughly its direction).

The position scale a calibration carries (`fit_position_scale`, used by `pose_estimate`): over the
correct decisions of a posed run, s = sqrt(mean(e_q^2 / (2 d_w^2))), with d_w the map's spacing around
the decided place (`pose_estimate.place_spacing`): the per-axis RMS position error of a right decision,
in spacings. It says how this route's queries lie against its map (revisiting the map's own places: s
small; halfway between two places: about 0.5), which no single rule of spacing fits.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vpr_msgs_py.markdown import pipe_table
from vpr_voter.evaluation.inputs import BagInput
from vpr_voter.evaluation.metrics import correct_matches
from vpr_voter.stages.geometry import as_poses, planar_distance, wrap, yaw_of
from vpr_voter.stages.pose_estimate import place_spacing

RADII_M = (5.0, 10.0, 25.0)
ANGLE_DEG = 30.0
DIGITS = 6


def pose_table(poses: Sequence[Sequence[float] | None]) -> np.ndarray:
    """(N, 7) array of poses, NaN rows where a pose is None."""
    out = np.full((len(poses), 7), np.nan)
    posed = [i for i, p in enumerate(poses) if p is not None]
    if posed:
        out[posed] = as_poses([poses[i] for i in posed])
    return out


def decision_errors(winners: np.ndarray, truth: np.ndarray, places: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Q,) position errors (m) and heading errors (rad) of `winners` (Q,) against the true poses `truth`
    (Q, 7) given the map's `places` (N, 7; NaN rows unposed). NaN where no posed decision or no true pose."""
    winners = np.asarray(winners, np.int64)
    valid = (winners >= 0) & (winners < len(places))
    decided = np.full((len(winners), 7), np.nan)
    decided[valid] = places[winners[valid]]
    position = planar_distance(decided, truth) if len(winners) else np.zeros(0)
    known = np.isfinite(decided[:, 3]) & np.isfinite(truth[:, 3])
    heading = np.full(len(winners), np.nan)
    if known.any():
        heading[known] = np.abs(wrap(yaw_of(decided[known, 3:]) - yaw_of(truth[known, 3:])))
    return position, heading


def summarise(position: np.ndarray, heading: np.ndarray, posed_queries: np.ndarray,
              radii: Sequence[float] = RADII_M, angle_deg: float = ANGLE_DEG) -> dict[str, Any]:
    """The metrics of the module's definition over the queries flagged by `posed_queries`."""
    position, heading = position[posed_queries], heading[posed_queries]
    n = int(len(position))
    decided = np.isfinite(position)
    close_heading = np.isfinite(heading) & (heading <= np.radians(angle_deg) + 1e-12)
    rate = lambda hits: round(float(np.sum(hits)) / n, DIGITS) if n else 0.0  # noqa: E731
    errors = position[decided]
    return {
        "queries": n, "decided": int(decided.sum()), "angle_deg": angle_deg,
        "recall_within_m": {f"{r:g}": rate(decided & (np.nan_to_num(position, nan=np.inf) <= r)) for r in radii},
        "recall_within_m_and_angle": {f"{r:g}": rate(decided & (np.nan_to_num(position, nan=np.inf) <= r) & close_heading)
                                      for r in radii},
        "median_error_m": round(float(np.median(errors)), DIGITS) if len(errors) else None,
        "p90_error_m": round(float(np.percentile(errors, 90)), DIGITS) if len(errors) else None,
    }


def evaluate_localisation(stamps: np.ndarray, techniques: list[str], top1: Mapping[int, np.ndarray],
                          winners: Mapping[tuple[int, str], np.ndarray], query_poses: Mapping[int, Sequence[float]],
                          map_poses: Sequence[Sequence[float] | None]) -> dict[str, Any]:
    """Per K, the metrics of every rule (`winners[(k, rule)]`, (F,)) and technique (`top1[k]`, (F, N)).

    `stamps` (F,) key the frames; `query_poses` {stamp: pose} gives the true poses (frames without one
    are left out of every figure)."""
    truth = pose_table([query_poses.get(int(s)) for s in stamps])
    posed = np.isfinite(truth[:, 0])
    places = pose_table(map_poses)
    out: dict[str, Any] = {"radii_m": list(RADII_M), "angle_deg": ANGLE_DEG, "queries_with_pose": int(posed.sum()),
                           "by_k": {}}
    for k in sorted({k for k, _ in winners} | set(top1)):
        entry: dict[str, Any] = {"rules": {}, "techniques": {}}
        for (kk, rule), w in sorted(winners.items()):
            if kk == k:
                entry["rules"][rule] = summarise(*decision_errors(w, truth, places), posed)
        if k in top1:
            for n, technique in enumerate(techniques):
                entry["techniques"][technique] = summarise(*decision_errors(top1[k][:, n], truth, places), posed)
        out["by_k"][str(k)] = entry
    return out


def winners_from_rows(rows: Sequence[Mapping[str, Any]], frames: int) -> dict[tuple[int, str], np.ndarray]:
    """{(k, rule): (F,) winners} from the evaluator's per-frame decision rows."""
    out: dict[tuple[int, str], np.ndarray] = {}
    for row in rows:
        key = (int(row["k"]), str(row["rule"]))
        out.setdefault(key, np.full(frames, -1, np.int64))[int(row["frame"])] = int(row["reference_id"])
    return out


def markdown(section: Mapping[str, Any]) -> list[str]:
    """The summary.md lines of a localisation section."""
    radii = [f"{r:g}" for r in section["radii_m"]]
    angle = section["angle_deg"]
    lines = ["## Localisation (pose of the decided place against the query's true pose)", "",
             f"{section['queries_with_pose']} queries with a true pose. Recall within R m: share of them whose decided "
             f"place lies within R m (horizontal); with {angle:g} degrees: and within {angle:g} degrees of heading. "
             "Errors over the queries with a posed decision.", ""]
    header = ["K", "rule / technique", *(f"≤ {r} m" for r in radii), *(f"≤ {r} m, {angle:g}°" for r in radii),
              "median m", "p90 m"]
    fmt = lambda v: "–" if v is None else f"{v:.2f}"  # noqa: E731
    rows = [[k, f"{kind}{name}", *(f"{m['recall_within_m'][r]:.3f}" for r in radii),
             *(f"{m['recall_within_m_and_angle'][r]:.3f}" for r in radii),
             fmt(m["median_error_m"]), fmt(m["p90_error_m"])]
            for k, entry in section["by_k"].items()
            for kind, items in (("", entry["rules"]), ("technique ", entry["techniques"]))
            for name, m in items.items()]
    return lines + pipe_table(header, rows, "rl" + "r" * (2 * len(radii) + 2)) + [""]


@dataclass(frozen=True, eq=False)
class PosedRun:
    """The poses of an evaluated run: each frame's true pose and the map's."""

    truth: np.ndarray  # (F, 7) per frame of the ballot table, NaN rows without a true pose
    places: np.ndarray  # (N, 7) per reference id, NaN rows unposed
    map_poses: list  # per reference id, the pose or None (as `pose_estimate` takes them)
    query_poses: dict  # {stamp: pose}
    source: Path  # the bag the map's poses came from


def posed_run(bags: Sequence[BagInput], map_bag: BagInput | None, table) -> PosedRun | None:
    """The run's poses, or None when the map (`map_bag`, else the first bag holding references) has no
    poses or no frame has a true pose (/vpr/query/pose in any of `bags`); the bags come read."""
    source = map_bag or next((b for b in bags if b.has_map), None)
    if source is None:
        return None
    places = source.map_poses()
    query_poses: dict[int, Any] = {}
    for bag in bags:
        query_poses.update(bag.query_poses)
    if not places.posed or not any(int(s) in query_poses for s in table.stamps):
        return None
    return PosedRun(pose_table([query_poses.get(int(s)) for s in table.stamps]), pose_table(places.poses),
                    list(places.poses), query_poses, source.path)


def fit_position_scale(winners: np.ndarray, correct: np.ndarray, posed: PosedRun) -> float | None:
    """The position scale s of the module's definition over the frames where `correct` (F,) holds, or None
    when none of them has a posed decision, a true pose and a spacing > 0."""
    winners = np.asarray(winners, np.int64)
    error, _ = decision_errors(winners, posed.truth, posed.places)
    spacing = np.full(len(winners), np.nan)
    valid = (winners >= 0) & (winners < len(posed.places))
    spacing[valid] = place_spacing(posed.map_poses)[winners[valid]]
    use = np.asarray(correct, bool) & np.isfinite(error) & np.isfinite(spacing) & (spacing > 0)
    if not use.any():
        return None
    return float(np.sqrt(np.mean(error[use] ** 2 / (2 * spacing[use] ** 2))))


def for_report(posed: PosedRun | None, table, rows: Sequence[Mapping[str, Any]], ks: Sequence[int]) -> dict[str, Any] | None:
    """The report's localisation section of a posed run (None: no section)."""
    if posed is None:
        return None
    top1 = {int(k): table.ids[:, :, 0] for k in ks}
    section = evaluate_localisation(table.stamps, table.techniques, top1, winners_from_rows(rows, len(table.stamps)),
                                    posed.query_poses, posed.map_poses)
    section["map"] = str(posed.source)
    return section


def figure_data(posed: PosedRun, table, rows: Sequence[Mapping[str, Any]], ks: Sequence[int]) -> dict[str, Any]:
    """What the trajectory and error-CDF figures draw (`figures.write_localisation_figures`): the map's and
    the queries' poses and, per K, each rule's and technique's decided ids, wrong flags (not in the ground
    truth; False for frames without one) and position errors (NaN: no posed decision)."""
    truth_ids = table.truth or [set()] * len(table.stamps)
    labelled = np.asarray(table.labelled, bool)

    def decided(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return ids, labelled & ~correct_matches(ids, truth_ids)

    winners = winners_from_rows(rows, len(table.stamps))
    out: dict[str, Any] = {"places": posed.places, "truth": posed.truth, "radii": RADII_M, "by_k": {}}
    for k in ks:
        entry: dict[str, Any] = {"rules": {rule: decided(w) for (kk, rule), w in winners.items() if kk == int(k)},
                                 "techniques": {t: decided(table.ids[:, n, 0]) for n, t in enumerate(table.techniques)}}
        entry["errors"] = {name: decision_errors(ids, posed.truth, posed.places)[0]
                           for name, (ids, _) in [*entry["rules"].items(), *entry["techniques"].items()]}
        out["by_k"][str(k)] = entry
    return out
