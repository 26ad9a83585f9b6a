"""Localisation metrics: values against hand computations, and the evaluator on a posed map and query bag."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from helpers.robot_bag import campus_run
from vpr_voter.evaluation.localisation import (PosedRun, decision_errors, evaluate_localisation, fit_position_scale,
                                               pose_table, summarise, winners_from_rows)


def planar(x, y, yaw=0.0):
    return (x, y, 0.0, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


MAP = [planar(0, 0), planar(4, 0), planar(8, 0, math.pi), planar(30, 0), None]


def test_errors_are_horizontal_distances_and_wrapped_heading_differences_of_the_decided_places():
    truth = pose_table([planar(0, 3), planar(8, 0, -math.pi + 0.1), planar(0, 0), planar(1, 1)])
    position, heading = decision_errors(np.array([1, 2, -1, 4]), truth, pose_table(MAP))
    assert position[:2].tolist() == pytest.approx([5.0, 0.0])
    assert heading[:2].tolist() == pytest.approx([0.0, 0.1])
    assert np.isnan(position[2:]).all()  # no decision; a winner without a pose


def test_the_position_scale_is_the_rms_per_axis_error_of_right_decisions_in_spacings():
    places = [planar(0, 0), planar(10, 0), planar(20, 0), planar(30, 0), None]  # spacings 15, 10, 10, 15
    truth = pose_table([planar(10, 3), planar(20, 0), planar(-2, 0), planar(0, 0), planar(5, 5)])
    posed = PosedRun(truth, pose_table(places), places, {}, Path("map"))
    winners = np.array([1, 2, 0, 3, 4])  # errors 3, 0, 2 (right), 30 (wrong), a winner without a pose
    correct = np.array([True, True, True, False, True])
    expected = math.sqrt((3 ** 2 / (2 * 10 ** 2) + 0 + 2 ** 2 / (2 * 15 ** 2)) / 3)
    assert fit_position_scale(winners, correct, posed) == pytest.approx(expected)
    assert fit_position_scale(winners, np.array([False, False, False, False, True]), posed) is None


def test_recalls_count_every_posed_query_and_errors_only_the_decided_ones():
    position = np.array([1.0, 6.0, 12.0, np.nan, 30.0, 2.0])
    heading = np.array([0.1, 0.2, 0.1, np.nan, 0.0, math.radians(40)])
    posed = np.array([True, True, True, True, True, False])
    m = summarise(position, heading, posed, radii=(5.0, 10.0, 25.0), angle_deg=30.0)
    assert m["queries"] == 5 and m["decided"] == 4
    assert m["recall_within_m"] == {"5": 0.2, "10": 0.4, "25": 0.6}
    assert m["recall_within_m_and_angle"] == {"5": 0.2, "10": 0.4, "25": 0.6}
    assert m["median_error_m"] == pytest.approx(9.0) and m["p90_error_m"] == pytest.approx(np.percentile([1, 6, 12, 30], 90))
    wide_turn = summarise(np.array([1.0]), np.array([math.radians(40)]), np.array([True]), angle_deg=30.0)
    assert wide_turn["recall_within_m"]["5"] == 1.0 and wide_turn["recall_within_m_and_angle"]["5"] == 0.0
    assert summarise(np.array([np.nan]), np.array([np.nan]), np.array([True]))["median_error_m"] is None


def test_per_rule_and_technique_at_each_k_from_the_evaluators_rows():
    stamps = np.array([10, 20, 30])
    rows = [{"frame": f, "k": 5, "rule": "borda", "reference_id": w} for f, w in enumerate([0, 1, 3])]
    winners = winners_from_rows(rows, 3)
    assert winners[(5, "borda")].tolist() == [0, 1, 3]
    top1 = {5: np.array([[0, 3], [1, 3], [-1, 3]])}
    poses = {10: planar(0, 1), 20: planar(4, 1), 30: planar(29, 0)}  # frame 30's decision by borda is 1 m off
    section = evaluate_localisation(stamps, ["a", "b"], top1, winners, poses, MAP)
    entry = section["by_k"]["5"]
    assert entry["rules"]["borda"]["recall_within_m"]["5"] == 1.0
    assert entry["techniques"]["a"]["recall_within_m"]["5"] == pytest.approx(2 / 3)
    assert entry["techniques"]["b"]["recall_within_m"]["25"] == pytest.approx(1 / 3)
    assert section["queries_with_pose"] == 3


@pytest.mark.slow
def test_the_evaluator_runs_techniques_on_a_query_bag_against_a_map_and_reports_localisation(tmp_path):
    from vpr_voter.importers.cli import main as import_main
    from vpr_voter.evaluation.cli import main as evaluate_main

    campus_run(range(0, 30)).write(tmp_path / "run1")
    campus_run(range(0, 30, 2), second_visit=True, offset=(0.8, -0.4), start_ns=1_800_000_000 * 10**9).write(tmp_path / "run2")
    route = ["--images", "/camera/image", "--poses", "/odom"]
    assert import_main(["route", str(tmp_path / "run1"), str(tmp_path / "map"), *route]) == 0
    assert import_main(["route", str(tmp_path / "run2"), str(tmp_path / "queries"), *route, "--map", str(tmp_path / "map"),
                        "--gt-radius", "5"]) == 0
    out = tmp_path / "report"
    assert evaluate_main([str(tmp_path / "queries"), "--map", str(tmp_path / "map"), "--techniques", "hog,sad",
                          "--top-k", "1,5", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert set(report["by_k"]["5"]["techniques"]) == {"hog", "sad"}
    located = report["localisation"]["by_k"]["5"]
    assert located["techniques"]["hog"]["recall_within_m"]["5"] >= 0.8  # a darker, shifted view of the same places
    assert set(located["rules"]) == set(report["rules"]) and located["rules"]["borda"]["median_error_m"] < 5.0
    assert report["by_k"]["5"]["techniques"]["hog"]["accuracy"] >= located["techniques"]["hog"]["recall_within_m"]["5"] - 0.2
    summary = (out / "summary.md").read_text()
    assert "## Localisation" in summary and "technique hog" in summary


def test_a_query_bag_without_a_map_is_refused_with_the_remedy(tmp_path, capsys):
    from vpr_voter.importers.cli import main as import_main
    from vpr_voter.evaluation.cli import main as evaluate_main

    campus_run(range(0, 6)).write(tmp_path / "run1")
    route = ["--images", "/camera/image", "--poses", "/odom"]
    assert import_main(["route", str(tmp_path / "run1"), str(tmp_path / "map"), *route]) == 0
    assert import_main(["route", str(tmp_path / "run1"), str(tmp_path / "queries"), *route, "--map", str(tmp_path / "map"),
                        "--gt-radius", "5"]) == 0
    capsys.readouterr()
    assert evaluate_main([str(tmp_path / "queries"), "--techniques", "sad", "--top-k", "1", "--out", str(tmp_path / "r"),
                          "--quiet"]) == 2
    assert "holds queries but no map: name the map bag with --map MAP_BAG" in capsys.readouterr().err
