"""Several bags in one vpr-evaluate call: one dataset (same reference set and frames: techniques
combined, computed ones mixed with ballots) or several (each its own report, plus the cross-dataset
ranks and mean rank). Made from Corridor (bundled) and the Nordland slice (imported here)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import REPO, SHARED, require_shared
from helpers.ballot_bags import write_ballots
from vpr_voter.evaluation.across import ranks
from vpr_voter.evaluation.errors import EvaluationError
from vpr_voter.evaluation.cli import main as evaluate_main
from vpr_voter.evaluation.datasets import BagContents, group

BALLOTS = REPO / "bags" / "corridor_ballots"
DATASET = REPO / "bags" / "corridor"
NORDLAND = SHARED / "data" / "nordland"


def bag(name: str, reference_set: str, stamps: range, ballots: bool = True) -> BagContents:
    return BagContents(Path(name), ballots, not ballots, reference_set, frozenset(stamps))


def test_bags_of_one_reference_set_and_the_same_frames_are_one_dataset():
    datasets = group([bag("a", "corridor/ref", range(5)), bag("images", "corridor/ref", range(5), ballots=False),
                      bag("b", "corridor/ref", range(5))])
    assert [(d.name, [p.name for p in d.bags]) for d in datasets] == [("corridor", ["a", "images", "b"])]


def test_different_reference_sets_or_disjoint_frames_are_different_datasets():
    datasets = group([bag("c", "corridor/ref", range(5)), bag("n", "nordland/ref", range(5)),
                      bag("run1", "campus/ref", range(10, 15)), bag("run2", "campus/ref", range(20, 25))])
    assert [d.name for d in datasets] == ["corridor", "nordland", "run1", "run2"]


def test_partly_overlapping_frames_of_one_reference_set_are_refused():
    with pytest.raises(EvaluationError, match="query counts differ.*3 shared"):
        group([bag("three", "toy/ref", range(3)), bag("four", "toy/ref", range(4))])


def test_a_dataset_bag_mixes_its_computed_techniques_with_ballots_bags(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    out = tmp_path / "mixed"
    assert evaluate_main([str(BALLOTS), str(DATASET), "--techniques", "HybridNet,sad,CoHOG", "--top-k", "5",
                          "--out", str(out), "--quiet"]) == 0
    mixed = json.loads((out / "report.json").read_text())
    assert mixed["techniques"] == ["HybridNet", "sad", "CoHOG"] and not (out / "corridor").exists()
    alone = tmp_path / "alone"
    assert evaluate_main([str(DATASET), "--techniques", "sad", "--top-k", "5", "--out", str(alone), "--quiet"]) == 0
    sad = json.loads((alone / "report.json").read_text())["by_k"]["5"]["techniques"]["sad"]
    assert mixed["by_k"]["5"]["techniques"]["sad"] == sad
    assert mixed["by_k"]["5"]["techniques"]["HybridNet"]["correct"] == 100  # from the ballots bag


@pytest.fixture(scope="module")
def nordland_ballots(tmp_path_factory):
    """The Nordland slice imported with vpr-import dataset, and its sad ballots from vpr-ballots."""
    from vpr_voter.evaluation.ballots_cli import main as ballots_main
    from vpr_voter.importers.cli import main as import_main

    folder = tmp_path_factory.mktemp("nordland")
    assert import_main(["dataset", str(require_shared(NORDLAND)), str(folder / "dataset"), "--name", "nordland"]) == 0
    assert ballots_main([str(folder / "dataset"), str(folder / "ballots"), "--techniques", "sad", "--top-k", "5",
                         "--quiet", "--cache-dir", "none"]) == 0
    return folder / "ballots"


@pytest.mark.slow
@pytest.mark.extended
def test_corridor_and_nordland_are_evaluated_apart_and_ranked_together(tmp_path, nordland_ballots):
    out = tmp_path / "report"
    assert evaluate_main([str(BALLOTS), str(nordland_ballots), "--top-k", "1,5", "--out", str(out), "--quiet"]) == 0
    for name, frames in (("corridor", 111), ("nordland", 1000)):
        assert (out / name / "summary.md").is_file() and (out / name / "report.html").is_file()
        assert json.loads((out / name / "report.json").read_text())["frames"] == frames
    cross = json.loads((out / "report.json").read_text())
    assert cross["datasets"] == ["corridor", "nordland"]
    for k in ("1", "5"):
        entry = cross["by_k"][k]
        for name in cross["datasets"]:
            own = json.loads((out / name / "report.json").read_text())["by_k"][k]
            correct = {rule: e["correct"] for rule, e in own["rules"].items()}
            best = max(correct.values())
            for rule, c in correct.items():  # rank: 1 + rules with more correct, ties share their places
                expected = 1 + sum(o > c for o in correct.values()) + (sum(o == c for o in correct.values()) - 1) / 2
                assert entry["ranks"][rule][name] == expected
                assert (name in entry["best_on"][rule]) == (c == best)
            assert entry["best_technique"][name] == own["best_technique"]
        for rule in entry["mean_rank"]:
            assert entry["mean_rank"][rule] == pytest.approx(sum(entry["ranks"][rule].values()) / 2)
        assert entry["ranking"] == sorted(entry["mean_rank"], key=lambda r: (entry["mean_rank"][r], -len(entry["best_on"][r]), r))
        assert (out / f"datasets_k{k}.png").is_file()
    summary = (out / "summary.md").read_text()
    assert "| rule | rank on corridor (accuracy) | rank on nordland (accuracy) | mean rank | best on |" in summary
    assert "(best on corridor:" in summary or "best on every dataset" in summary or "tie on every dataset" in summary


def test_ranks_share_places_on_ties():
    assert ranks({"a": 10, "b": 8, "c": 8, "d": 5}) == {"a": 1, "b": 2.5, "c": 2.5, "d": 4}


def test_several_datasets_refuse_one_weights_file_and_keep_no_partial_report(tmp_path, capsys):
    write_ballots(tmp_path / "toy", 6)
    out = tmp_path / "report"
    assert evaluate_main([str(BALLOTS), str(tmp_path / "toy"), "--calibrate", "--weights-out", str(tmp_path / "w.yaml"),
                          "--out", str(out), "--quiet"]) != 0
    assert "several datasets" in capsys.readouterr().err and not out.exists()
    assert evaluate_main([str(BALLOTS), str(tmp_path / "toy"), "--rules", "plurality,borda", "--top-k", "2",
                          "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["corridor", "toy"]
    assert json.loads((out / "toy" / "report.json").read_text())["rules"] == ["plurality", "borda"]  # options forwarded
    assert not [p for p in tmp_path.iterdir() if ".report." in p.name]
