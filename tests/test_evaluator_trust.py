"""vpr-evaluate on input a user can get wrong: an output folder holding other files, a K beyond the
ballots, malformed ballots, a dataset bag without ground truth. Nothing the tool did not write is
deleted; every refusal names what is wrong and comes before any computing."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from helpers.ballot_bags import write_ballots
from vpr_voter.evaluation import cli
from vpr_voter.evaluation.cli import main as evaluate_main
from vpr_voter.evaluation.output import MARKER

BALLOTS = REPO / "bags" / "corridor_ballots"
DATASET = REPO / "bags" / "corridor"


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` (relative path -> bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def no_staging_left(parent: Path) -> bool:
    return not [p for p in parent.iterdir() if ".report." in p.name]


@pytest.fixture
def not_computed(monkeypatch):
    """Fails the test if the evaluator starts reading the bags (a refusal must come first)."""
    def refuse(*args, **kwargs):
        raise AssertionError("the evaluator read the bags before refusing the output folder")

    monkeypatch.setattr(cli, "read_inputs", refuse)


def test_out_dot_in_the_folder_of_the_input_bag_is_refused_and_deletes_nothing(tmp_path, monkeypatch, capsys):
    shutil.copytree(BALLOTS, tmp_path / "ballots")
    (tmp_path / "notes.txt").write_text("mine\n")
    before = snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert evaluate_main(["ballots", "--out", ".", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not an earlier report" in err and "ballots" in err and "notes.txt" in err
    assert snapshot(tmp_path) == before and no_staging_left(tmp_path)


def test_a_non_empty_folder_is_refused_before_computing(tmp_path, not_computed, capsys):
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "paper.tex").write_text("draft\n")
    assert evaluate_main([str(BALLOTS), "--out", str(tmp_path / "results"), "--quiet"]) == 2
    assert "paper.tex" in capsys.readouterr().err
    assert (tmp_path / "results" / "paper.tex").read_text() == "draft\n"


def test_an_unwritable_output_is_refused_before_computing(tmp_path, not_computed, capsys):
    (tmp_path / "a_file").write_text("x")
    assert evaluate_main([str(BALLOTS), "--out", str(tmp_path / "a_file" / "report"), "--quiet"]) == 2
    assert "cannot write the report" in capsys.readouterr().err
    assert evaluate_main([str(BALLOTS), "--out", str(tmp_path / "a_file"), "--quiet"]) == 2
    assert "is a file" in capsys.readouterr().err
    assert (tmp_path / "a_file").read_text() == "x"


def test_an_earlier_report_is_replaced_and_one_with_foreign_files_is_not(tmp_path, capsys):
    bag, out = write_ballots(tmp_path / "bag", 4), tmp_path / "report"
    fast = ["--rules", "borda", "--quiet"]
    assert evaluate_main([str(bag), "--top-k", "1,2", "--calibrate", "--out", str(out), *fast]) == 0
    assert (out / MARKER).is_file() and (out / "weights.yaml").is_file()
    assert evaluate_main([str(bag), "--top-k", "2", "--calibrate", "--out", str(out), *fast]) == 0
    assert sorted(json.loads((out / "report.json").read_text())["by_k"]) == ["2"]
    assert not (out / "radar_k1.png").exists() and no_staging_left(tmp_path)  # replaced, not merged
    (out / "my_notes.md").write_text("keep\n")
    assert evaluate_main([str(bag), "--out", str(out), *fast]) == 2
    assert "my_notes.md" in capsys.readouterr().err and (out / "my_notes.md").read_text() == "keep\n"


def test_an_empty_folder_is_used(tmp_path):
    (tmp_path / "empty").mkdir()
    bag = write_ballots(tmp_path / "bag", 3, truth=False)
    assert evaluate_main([str(bag), "--out", str(tmp_path / "empty"), "--quiet"]) == 0
    assert (tmp_path / "empty" / "summary.md").is_file() and no_staging_left(tmp_path)


def test_stale_staging_folders_are_removed_only_when_marked_and_abandoned(tmp_path):
    dead = subprocess.Popen(["true"])
    dead.wait()
    folders = {"killed": {"written_by": "vpr-evaluate", "files": [], "host": os.uname().nodename, "pid": dead.pid},
               "finished": {"written_by": "vpr-evaluate", "files": ["summary.md"]},
               "running": {"written_by": "vpr-evaluate", "files": [], "host": os.uname().nodename, "pid": os.getpid()},
               "someone_elses": None}
    for name, marker in folders.items():
        folder = tmp_path / f".report.report.{name}"
        folder.mkdir()
        (folder / "summary.md").write_text("half\n")
        if marker:
            (folder / MARKER).write_text(json.dumps(marker))
    bag = write_ballots(tmp_path / "bag", 3, truth=False)
    assert evaluate_main([str(bag), "--out", str(tmp_path / "report"), "--quiet"]) == 0
    left = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("."))
    assert left == [".report.report.running", ".report.report.someone_elses"]


def test_top_k_beyond_the_ballots_is_refused_with_the_bags_k(tmp_path, capsys):
    assert evaluate_main([str(BALLOTS), "--top-k", "5,1000", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--top-k 1000" in err and "K = 20" in err and not (tmp_path / "r").exists()


def test_top_k_beyond_the_reference_set_is_refused_before_running_techniques(tmp_path, capsys):
    assert evaluate_main([str(DATASET), "--techniques", "sad", "--top-k", "500", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert "111 references" in capsys.readouterr().err


@pytest.mark.parametrize("fault, ids_of, scores_of, problem", [
    ("a NaN score", lambda q, t: [q % 5, (q + 1) % 5], lambda q, t: [np.nan, 0.5] if (q, t) == (2, "b") else [1.0, 0.5], "NaN"),
    ("a repeated id", lambda q, t: [3, 3] if (q, t) == (2, "b") else [q % 5, (q + 1) % 5], lambda q, t: [1.0, 0.5], "more than once"),
    ("fewer scores than ids", lambda q, t: [q % 5, (q + 1) % 5], lambda q, t: [1.0] if (q, t) == (2, "b") else [1.0, 0.5], "scores"),
])
def test_a_malformed_ballot_is_an_error_naming_bag_frame_technique_and_problem(tmp_path, capsys, fault, ids_of, scores_of, problem):
    bag = write_ballots(tmp_path / "bad", 4, ids_of=ids_of, scores_of=scores_of)
    assert evaluate_main([str(bag), "--top-k", "2", "--out", str(tmp_path / "r"), "--quiet"]) == 2, fault
    err = capsys.readouterr().err
    assert str(bag) in err and "frame 1600000000200000000 ns (query 2)" in err and "'b'" in err and problem in err


def test_an_abstention_does_not_hide_the_real_ballot_and_repeats_are_warned(tmp_path):
    from vpr_voter.evaluation.ballots import load_ballot_bags

    bag = write_ballots(tmp_path / "bag", 3, techniques=("a", "b", "a", "a"),
                        ids_of=lambda q, t: [q % 5, (q + 1) % 5], scores_of=lambda q, t: [1.0, 0.5])
    table = load_ballot_bags([bag], 2)
    assert table.techniques == ["a", "b"] and any("repeat" in w for w in table.warnings)
    abstaining = write_ballots(tmp_path / "abstaining", 3, techniques=("a", "b", "c"),
                               ids_of=lambda q, t: [] if t == "c" else [q % 5, (q + 1) % 5],
                               scores_of=lambda q, t: [] if t == "c" else [1.0, 0.5])
    assert load_ballot_bags([abstaining], 2).ids[:, 2].tolist() == [[-1, -1]] * 3


def dataset_without_ground_truth(path: Path, queries: int) -> Path:
    from rosbags.rosbag2 import Reader

    from vpr_msgs_py.bags import BagWriter
    from vpr_msgs_py.dataset import GROUND_TRUTH_TOPIC, QUERY_COMPRESSED_TOPIC

    kept = 0
    with BagWriter(path) as bag, Reader(DATASET) as reader:
        for connection, t, raw in reader.messages():
            if connection.topic == GROUND_TRUTH_TOPIC or (connection.topic == QUERY_COMPRESSED_TOPIC and (kept := kept + 1) > queries):
                continue
            bag.write(connection.topic, connection.msgtype, bag.store.deserialize_cdr(raw, connection.msgtype), t)
    return path


def test_a_dataset_bag_without_ground_truth_gives_a_report_that_says_so(tmp_path, capsys):
    bag = dataset_without_ground_truth(tmp_path / "no_truth", 6)
    assert evaluate_main([str(bag), "--techniques", "sad", "--top-k", "5", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["has_ground_truth"] is False and report["frames"] == 6
    assert "carry no ground truth" in capsys.readouterr().err
