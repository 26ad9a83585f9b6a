"""Your own route, end to end: a robot's mapping run -> `vpr-import route` (map) -> a later run's query bag
with ground truth from poses -> technique nodes on the map + voter with reference:=MAP -> a pose on
/vpr/pose (geometry_msgs/PoseWithCovarianceStamped, frame `map`) near each query's true position, with
the covariance `vpr_voter.stages.pose_estimate` defines; and the flow with a calibration: step 3 learns it offline on
the query run (`vpr-evaluate --calibrate --sequence hmm`), step 4's voter loads it (`sequence:=hmm`,
`calibration:=FILE`), and each frame's PlaceMatch.confidence is the evaluator's `probability` of that frame
(`vpr-evaluate --calibration FILE` on the same query bag)."""
from __future__ import annotations

import csv
import math
import time

import numpy as np
import pytest

from helpers.graph import Graph, Recorder, wait_until_matched
from helpers.robot_bag import campus_run
from vpr_msgs_py.diagnostics import BALLOT_READERS, DECISIONS, MATCH_READERS, TECHNIQUE, status_name
from vpr_msgs_py.dataset_bags import read_query_poses, read_reference_poses
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.stages.calibration import load_calibration
from vpr_voter.importers.cli import main as import_main
from vpr_voter.evaluation.cli import main as evaluate_main
from vpr_voter.stages.pose_estimate import estimate_pose

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.extended]
ROUTE = ["--images", "/camera/image/compressed", "--poses", "/odom"]
POSE_PARAMETERS = dict(map_frame="map", min_confidence=0.0, pose_candidates=5, position_sigma_floor=0.5,
                       yaw_sigma_floor=0.05)


@pytest.fixture
def graph(in_domain, tmp_path):
    g = Graph(in_domain, tmp_path)
    yield g
    g.stop_all()


def test_a_robot_bag_becomes_a_map_and_a_later_run_gets_poses_near_its_true_positions(graph, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from vpr_msgs.msg import PlaceMatch

    campus_run(range(0, 36), image_topic="/camera/image/compressed").write(tmp_path / "mapping_run")
    campus_run(range(1, 36, 3), second_visit=True, offset=(0.8, -0.4), image_topic="/camera/image/compressed",
               start_ns=1_800_000_000 * 10**9).write(tmp_path / "later_run")
    map_bag, query_bag = tmp_path / "map", tmp_path / "queries"
    assert import_main(["route", str(tmp_path / "mapping_run"), str(map_bag), *ROUTE, "--name", "campus"]) == 0
    assert import_main(["route", str(tmp_path / "later_run"), str(query_bag), *ROUTE, "--map", str(map_bag),
                        "--gt-radius", "5"]) == 0
    truth = read_query_poses(query_bag)
    places = read_reference_poses(map_bag)

    recorder = Recorder({"/vpr/pose": PoseWithCovarianceStamped, "/vpr/place_match": PlaceMatch,
                         "/diagnostics": DiagnosticArray})
    try:
        graph.voter("voter", reference=str(map_bag), voters=["hog", "sad"], timeout=5.0, ranking_size=10, **POSE_PARAMETERS)
        for name in ("hog", "sad"):
            graph.technique(name, technique=name, reference=str(map_bag), top_k=10, image_qos="reliable")
        try:
            wait_until_matched(recorder, {status_name("/hog", TECHNIQUE, "hog"): (BALLOT_READERS, 1),
                                          status_name("/sad", TECHNIQUE, "sad"): (BALLOT_READERS, 1),
                                          status_name("/voter", DECISIONS): (MATCH_READERS, 1)})
            graph.start("player", "vpr_voter.graph.player", str(query_bag), "--rate", "4", "--wait-for", "2")
            recorder.wait_for(lambda: len(recorder.get("/vpr/pose")) >= len(truth), 90, "a pose for every query")
        except AssertionError as error:
            logs = "\n".join(f"--- {n} (rc {graph.procs[n].poll()}):\n" + "\n".join(graph.log(n).splitlines()[-10:])
                             for n in graph.procs)
            raise AssertionError(f"{error}: {len(recorder.get('/vpr/pose'))} poses, "
                                 f"{len(recorder.get('/vpr/place_match'))} matches of {len(truth)} queries\n{logs}") from None
        time.sleep(0.5)
        poses = {stamp_to_ns(m.header.stamp): m for m in recorder.get("/vpr/pose")}
        matches = {stamp_to_ns(m.header.stamp): m for m in recorder.get("/vpr/place_match")}
    finally:
        recorder.close()
    assert sorted(poses) == sorted(truth)
    errors = []
    for stamp, msg in poses.items():
        assert msg.header.frame_id == "map" and matches[stamp].header.frame_id == "camera"
        p = msg.pose.pose.position
        errors.append(math.hypot(p.x - truth[stamp][0], p.y - truth[stamp][1]))
        match = matches[stamp]
        expected = estimate_pose(list(match.ranking), list(match.ranking_scores), places, candidates=5,
                                 position_sigma_floor=0.5, yaw_sigma_floor=0.05, probability=match.confidence)
        assert [p.x, p.y, p.z] == pytest.approx(expected.position.tolist(), abs=1e-6)
        assert np.allclose(np.array(msg.pose.covariance), expected.covariance.ravel(), rtol=1e-4, atol=1e-6)
    assert np.median(errors) < 3.0 and np.mean(np.array(errors) < 5.0) >= 0.8, errors


def _run_graph(graph: Graph, recorder: Recorder, query_bag, frames: int, voter: dict, technique: dict) -> None:
    """Start the voter and the techniques hog and sad, wait until they are matched, play the query bag and wait
    for a PlaceMatch of each of its `frames` frames; an AssertionError carries the nodes' last log lines."""
    graph.voter("voter", **voter)
    for name in ("hog", "sad"):
        graph.technique(name, technique=name, **technique)
    try:
        wait_until_matched(recorder, {status_name("/hog", TECHNIQUE, "hog"): (BALLOT_READERS, 1),
                                      status_name("/sad", TECHNIQUE, "sad"): (BALLOT_READERS, 1),
                                      status_name("/voter", DECISIONS): (MATCH_READERS, 1)})
        graph.start("player", "vpr_voter.graph.player", str(query_bag), "--rate", "4", "--wait-for", "2")
        recorder.wait_for(lambda: len(recorder.get("/vpr/place_match")) >= frames, 90, "a match for every query")
    except AssertionError as error:
        logs = "\n".join(f"--- {n} (rc {graph.procs[n].poll()}):\n" + "\n".join(graph.log(n).splitlines()[-10:])
                         for n in graph.procs)
        raise AssertionError(f"{error}: {len(recorder.get('/vpr/place_match'))} matches of {frames} queries\n{logs}") \
            from None


def test_a_calibration_learned_offline_on_the_query_run_gives_the_live_voter_the_evaluators_probabilities(
        graph, tmp_path):
    """README steps 1-4 with a calibration: the later run visits every second place of the mapping run, so the
    hmm's velocities are centred on 2 places per frame, offline and live alike (the calibration records them)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from vpr_msgs.msg import PlaceMatch

    step, k, min_confidence = 2, 20, 0.5
    stage = ["--sequence", "hmm", "--velocity-min", str(step - 0.4), "--velocity-max", str(step + 0.4)]
    campus_run(image_topic="/camera/image/compressed").write(tmp_path / "mapping_run")
    campus_run(range(0, 72, step), second_visit=True, offset=(0.8, -0.4), image_topic="/camera/image/compressed",
               start_ns=1_700_000_600 * 10**9).write(tmp_path / "later_run")
    map_bag, query_bag = tmp_path / "map", tmp_path / "queries"
    assert import_main(["route", str(tmp_path / "mapping_run"), str(map_bag), *ROUTE, "--name", "campus"]) == 0
    assert import_main(["route", str(tmp_path / "later_run"), str(query_bag), *ROUTE, "--map", str(map_bag),
                        "--gt-radius", "5"]) == 0
    offline = [str(query_bag), "--map", str(map_bag), "--techniques", "hog,sad", "--rules", "condorcet",
               "--top-k", str(k), *stage, "--cache-dir", "none", "--quiet"]
    assert evaluate_main([*offline, "--out", str(tmp_path / "learned"), "--calibrate"]) == 0
    calibration = tmp_path / "learned" / "calibration.json"
    learned = load_calibration(calibration, rule="condorcet", sequence="hmm", k=k)  # the entry the voter asks for
    assert learned.configuration["techniques"] == ["hog", "sad"]
    assert 0 < learned.position_scale < 0.5  # the later run revisits the map's places, 0.9 m aside
    frames = len(read_query_poses(query_bag))

    recorder = Recorder({"/vpr/pose": PoseWithCovarianceStamped, "/vpr/place_match": PlaceMatch,
                         "/diagnostics": DiagnosticArray})
    try:
        _run_graph(graph, recorder, query_bag, frames,
                   voter=dict(reference=str(map_bag), voters=["hog", "sad"], timeout=5.0, sequence="hmm",
                              velocity_min=step - 0.4, velocity_max=step + 0.4, calibration=str(calibration),
                              ballot_depth=k, map_frame="map", min_confidence=min_confidence),
                   technique=dict(reference=str(map_bag), top_k=k, image_qos="reliable"))
        recorder.wait_for(lambda: len(recorder.get("/vpr/pose")) >= sum(m.confidence >= min_confidence for m in
                                                                         recorder.get("/vpr/place_match")),
                          10, "a pose for every match at or above min_confidence")
        matches = {stamp_to_ns(m.header.stamp): m for m in recorder.get("/vpr/place_match")}
        poses = {stamp_to_ns(m.header.stamp): m for m in recorder.get("/vpr/pose")}
        posed = set(poses)
    finally:
        recorder.close()
    graph.stop_all()
    warnings = [line for line in graph.log("voter").splitlines() if "WARN" in line]
    assert not warnings, warnings

    assert evaluate_main([*offline, "--out", str(tmp_path / "applied"), "--calibration", str(calibration)]) == 0
    with open(tmp_path / "applied" / "decisions.csv", newline="") as file:
        rows = {int(row["stamp_ns"]): row for row in csv.DictReader(file)}
    assert sorted(matches) == sorted(rows) and len(rows) == frames
    for stamp, row in rows.items():
        match = matches[stamp]
        assert (match.reference_id, match.sequence) == (int(row["stage_reference_id"]), "hmm"), row
        # decisions.csv rounds to 6 decimals (<= 5e-7), PlaceMatch.confidence is a float32 (<= 6e-8 below 1)
        assert match.confidence == pytest.approx(float(row["probability"]), abs=1e-6), row
    assert posed == {s for s, m in matches.items() if m.confidence >= min_confidence}
    assert 0 < len(posed) < frames  # the threshold was met by some frames and missed by others
    places = read_reference_poses(map_bag)
    for stamp, msg in poses.items():  # the covariance of a right decision: the calibration's position scale
        match = matches[stamp]
        expected = estimate_pose(list(match.sequence_ranking), list(match.sequence_scores), places, candidates=5,
                                 probability=float(match.confidence), position_scale=learned.position_scale)
        assert np.allclose(np.array(msg.pose.covariance), expected.covariance.ravel(), rtol=1e-4, atol=1e-6)
