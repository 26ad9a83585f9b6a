"""The offline evaluator on the bundled bags: values checked against an independent computation,
determinism, sweeps, calibration, and bad input."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from conftest import CORRIDOR, PRECOMPUTED, REPO, require_shared
from helpers.bag_reads import count_bag_reads, once
from helpers.ballot_bags import write_ballots
from vpr_voter.evaluation.ballots import load_ballot_bags
from vpr_voter.evaluation.cli import main as evaluate_main
from vpr_voter.evaluation.splits import split_frames
from vpr_voter.voting.weights import parse_weights

BALLOTS = REPO / "bags" / "corridor_ballots"
PAPER_EIGHT = ["AMOSNet", "AlexNet_VPR", "CALC", "CoHOG", "HOG", "HybridNet", "NetVLAD", "RegionVLAD"]


def run(tmp_path, *args) -> dict:
    out = tmp_path / "report"
    assert evaluate_main([*map(str, args), "--out", str(out), "--quiet"]) == 0
    return json.loads((out / "report.json").read_text())


def independent_truth():
    rows = np.load(require_shared(CORRIDOR / "ground_truth_new.npy"), allow_pickle=True, encoding="latin1")
    return [set(int(i) for i in row[1]) for row in rows]


def independent_ballots(k):
    """(Q, N, K) ids and scores straight from VPR-Bench's matrices (argsort, not our code)."""
    ids, scores = [], []
    for name in PAPER_EIGHT:
        m = np.load(require_shared(PRECOMPUTED / name / "precomputed_data_corrected.npy"), allow_pickle=True,
                    encoding="latin1")[3]
        order = np.lexsort((np.arange(m.shape[1])[None, :].repeat(len(m), 0), -m), axis=1)[:, :k]
        ids.append(order)
        scores.append(np.take_along_axis(m, order, axis=1))
    return np.stack(ids, axis=1), np.stack(scores, axis=1)


def independent_vote(ids_q, scores_q, points):
    """Winner by (points, sum of min-max normalised scores, lowest id): the README's definition, in plain Python."""
    tally, total = {}, {}
    for b_ids, b_scores in zip(ids_q, scores_q):
        lo, hi = min(b_scores), max(b_scores)
        for j, (c, s) in enumerate(zip(b_ids, b_scores)):
            tally[int(c)] = tally.get(int(c), 0.0) + points(j)
            total[int(c)] = total.get(int(c), 0.0) + ((s - lo) / (hi - lo) if hi > lo else 1.0)
    return min(tally, key=lambda c: (-round(tally[c], 9), -round(total[c], 9), c))


def test_corridor_k5_against_an_independent_computation(tmp_path):
    report = run(tmp_path, BALLOTS, "--top-k", "5")
    entry = report["by_k"]["5"]
    truth = independent_truth()
    ids, scores = independent_ballots(5)
    assert entry["best_technique"] == {"name": "HybridNet", "names": ["HybridNet"], "correct": 100,
                                       "accuracy": pytest.approx(0.901, abs=1e-3)}
    assert entry["oracle"] == pytest.approx(0.982, abs=1e-3)
    assert entry["oracle"] == pytest.approx(np.mean([bool(set(ids[q, :, 0]) & truth[q]) for q in range(111)]))
    for n, name in enumerate(PAPER_EIGHT):
        expected = np.mean([ids[q, n, 0] in truth[q] for q in range(111)])
        assert entry["techniques"][name]["accuracy"] == pytest.approx(expected, abs=1e-6)
    for rule, points in [("plurality", lambda j: 1.0 if j == 0 else 0.0), ("borda", lambda j: 5.0 - j)]:
        expected = sum(independent_vote(ids[q], scores[q], points) in truth[q] for q in range(111))
        assert entry["rules"][rule]["correct"] == expected, rule
    assert set(entry["rules"]) == {"plurality", "borda", "condorcet", "contingent", "irv"}
    assert sorted(entry["ranking"]) == sorted(entry["rules"])


def test_the_same_inputs_give_byte_identical_json(tmp_path):
    run(tmp_path / "a", BALLOTS, "--top-k", "1,5")
    run(tmp_path / "b", BALLOTS, "--top-k", "1,5")
    assert (tmp_path / "a/report/report.json").read_bytes() == (tmp_path / "b/report/report.json").read_bytes()


@pytest.mark.extended  # every rule at every K: about 16 s
def test_sweep_reports_every_rule_at_every_k_with_all_outputs(tmp_path):
    report = run(tmp_path, BALLOTS, "--top-k", "1,5,10,20", "--rules", "all")
    assert sorted(report["by_k"], key=int) == ["1", "5", "10", "20"]
    for entry in report["by_k"].values():
        assert len(entry["rules"]) == 19
        assert {r for r, e in entry["rules"].items() if e["refused_frames"]} <= {"kemeny"}  # beyond its exact bound
        z = entry["mcnemar"]["borda vs plurality"]
        assert z["z"] == pytest.approx(-entry["mcnemar"]["plurality vs borda"]["z"])
    out = tmp_path / "report"
    for name in ("summary.md", "decisions.csv", "radar_k5.png", "pr_k5.png", "mcnemar_k20.png"):
        assert (out / name).is_file()
    computed = sum(len(e["rules"]) for e in report["by_k"].values())
    assert len((out / "decisions.csv").read_text().splitlines()) == 1 + computed * 111


def test_calibration_learns_on_one_half_and_measures_on_the_other(tmp_path):
    report = run(tmp_path, BALLOTS, "--top-k", "5", "--calibrate")
    calibration = report["calibration"]
    assert calibration["learned_on"] != calibration["measured_on"]
    weights = parse_weights(str(tmp_path / "report" / "weights.yaml"))
    assert weights == pytest.approx(calibration["weights"])
    assert weights["HybridNet"] > weights["CALC"]
    assert {row["rule"] for row in calibration["held_out"]} == set(report["rules"])


@pytest.mark.parametrize("split", ["blocks", "interleaved"])
def test_calibrate_learns_its_weights_on_the_split_its_probabilities_use(tmp_path, split):
    report = run(tmp_path, BALLOTS, "--top-k", "5", "--calibrate", "--split", split)
    table = load_ballot_bags([BALLOTS], 5)
    learn, _ = split_frames(len(table.stamps), split)
    learn = learn[table.on_map[learn]]
    accuracy = np.array([[table.ids[f, n, 0] in table.truth[f] for n in range(len(table.techniques))]
                         for f in learn]).mean(axis=0)  # each technique's top-1 accuracy, by hand
    expected = dict(zip(table.techniques, accuracy / accuracy.mean()))
    assert report["calibration"]["weights"] == pytest.approx(expected, abs=1e-6)
    probabilities = report["probability_calibration"]
    assert (report["calibration"]["learned_on"], report["calibration"]["measured_on"]) == \
           (probabilities["learned_on"], probabilities["measured_on"])
    assert (tmp_path / "report" / "weights.yaml").read_text().startswith(
        f"# vpr-evaluate --calibrate: top-1 accuracy on {probabilities['learned_on']}, mean 1")


def test_a_bag_without_ground_truth_gives_a_report_that_says_so(tmp_path, capsys):
    write_ballots(tmp_path / "plain", 4, truth=False)
    report = run(tmp_path, tmp_path / "plain")
    assert report["has_ground_truth"] is False and "accuracy" not in report["by_k"]["2"]["rules"]["borda"]
    assert "No ground truth" in (tmp_path / "report" / "summary.md").read_text()
    err = capsys.readouterr().err
    assert "carry no ground truth" in err and "reporting K = 2" in err  # the default K = 5, lowered to the ballots'



def test_bad_input_names_the_file_and_the_problem(tmp_path, capsys):
    corrupt = tmp_path / "corrupt"
    shutil.copytree(BALLOTS, corrupt)
    mcap = next(corrupt.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: len(mcap.read_bytes()) // 2])
    assert evaluate_main([str(corrupt), "--out", str(tmp_path / "r1"), "--quiet"]) == 2
    assert "corrupt" in capsys.readouterr().err and not (tmp_path / "r1").exists()

    write_ballots(tmp_path / "outside", 3, ids_of=lambda q, t: [1, 7])
    assert evaluate_main([str(tmp_path / "outside"), "--out", str(tmp_path / "r2"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "reference id 7" in err and "frame 1600000000000000000 ns (query 0)" in err

    write_ballots(tmp_path / "three", 3)
    write_ballots(tmp_path / "four", 4)
    assert evaluate_main([str(tmp_path / "three"), str(tmp_path / "four"), "--out", str(tmp_path / "r3"), "--quiet"]) == 2
    assert "query counts differ" in capsys.readouterr().err

    assert evaluate_main([str(BALLOTS), "--rules", "majority", "--out", str(tmp_path / "r4"), "--quiet"]) == 2
    assert "valid rules" in capsys.readouterr().err


def test_a_failed_report_leaves_no_half_written_folder(tmp_path, monkeypatch):
    from vpr_voter.evaluation import report as report_module

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(report_module, "write_figures", broken)
    with pytest.raises(RuntimeError):
        evaluate_main([str(BALLOTS), "--out", str(tmp_path / "r"), "--quiet"])
    assert not (tmp_path / "r").exists() and not list(tmp_path.glob(".r.*"))


def test_images_run_in_process_through_techniques(tmp_path):
    report = run(tmp_path, REPO / "bags" / "corridor", "--techniques", "sad,hog", "--top-k", "5")
    entry = report["by_k"]["5"]
    assert set(entry["techniques"]) == {"sad", "hog"}
    assert entry["techniques"]["hog"]["accuracy"] > 0.4


@pytest.mark.parametrize("case", ["query bag and map", "ballots and dataset bag", "several datasets"])
def test_each_bag_is_opened_and_read_once(tmp_path, monkeypatch, case):
    write_ballots(tmp_path / "toy", 4)
    args, named = {
        "query bag and map": (["queries", "--map", "map", "--techniques", "hog"], ["queries", "map"]),
        "ballots and dataset bag": (["corridor_ballots", "corridor", "--techniques", "HOG,hog"],
                                    ["corridor_ballots", "corridor"]),
        "several datasets": (["corridor_ballots", "toy", "--top-k", "2"], ["corridor_ballots", "toy"]),
    }[case]
    where = {"queries": REPO / "bags" / "campus" / "queries", "map": REPO / "bags" / "campus" / "map",
             "corridor": REPO / "bags" / "corridor", "corridor_ballots": BALLOTS, "toy": tmp_path / "toy"}
    argv = [str(where.get(a, a)) for a in args]
    reads = count_bag_reads(monkeypatch)
    assert evaluate_main([*argv, "--out", str(tmp_path / "report"), "--quiet", "--cache-dir", "none"]) == 0
    assert reads == once(*named)

