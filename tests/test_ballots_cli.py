"""vpr-ballots: techniques run in-process on a dataset bag into a ballots bag the evaluator reads and
combines; the same code as `vpr-evaluate DATASET --techniques`; technique options as --param;
reference descriptors from the descriptor cache; no similarity matrix of all queries; nothing
left behind by an error or Ctrl-C."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import REPO
from helpers.bag_reads import count_bag_reads, once
from vpr_msgs_py.bags import read_messages
from vpr_msgs_py.dataset import BALLOT_TOPIC, GROUND_TRUTH_TOPIC
from vpr_voter.evaluation import ballots_cli
from vpr_voter.evaluation.ballots_cli import main as ballots_main
from vpr_voter.evaluation import compute
from vpr_voter.evaluation.cli import main as evaluate_main

DATASET = REPO / "bags" / "corridor"
BALLOTS = REPO / "bags" / "corridor_ballots"


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    """A descriptor cache of this test's own."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    return tmp_path / "xdg" / "vpr-ensemble" / "descriptors"


def report(tmp_path, name, *args) -> dict:
    out = tmp_path / name
    assert evaluate_main([*map(str, args), "--out", str(out), "--quiet"]) == 0
    return json.loads((out / "report.json").read_text())


def nothing_left(parent) -> bool:
    return not [p for p in parent.iterdir() if ".importing-" in p.name]


@pytest.fixture(scope="module")
def corridor_sad_hog(tmp_path_factory):
    out = tmp_path_factory.mktemp("vpr_ballots") / "sad_hog"
    assert ballots_main([str(DATASET), str(out), "--techniques", "sad,hog", "--top-k", "5", "--quiet",
                         "--cache-dir", "none"]) == 0
    return out


def test_writes_one_ballot_per_technique_per_query_with_the_ground_truth(corridor_sad_hog):
    ballots = [m for _, _, m in read_messages(corridor_sad_hog, [BALLOT_TOPIC])]
    truth = [m for _, _, m in read_messages(corridor_sad_hog, [GROUND_TRUTH_TOPIC])]
    assert len(ballots) == 2 * 111 and len(truth) == 111
    assert {m.technique for m in ballots} == {"sad", "hog"}
    assert {m.reference_set for m in ballots} == {"corridor/ref"} and {m.reference_count for m in ballots} == {111}
    assert all(len(m.ids) == 5 for m in ballots) and all(m.compute_time > 0 for m in ballots)
    source = {int(m.query_index): list(m.correct_ids) for _, _, m in read_messages(DATASET, [GROUND_TRUTH_TOPIC])}
    assert {int(m.query_index): list(m.correct_ids) for m in truth} == source


def test_the_bag_evaluates_as_the_in_process_evaluator_computes_and_combines_with_other_ballots(tmp_path, corridor_sad_hog):
    from_bag = report(tmp_path, "bag", corridor_sad_hog, "--top-k", "5")["by_k"]["5"]
    in_process = report(tmp_path, "images", DATASET, "--techniques", "sad,hog", "--top-k", "5")["by_k"]["5"]
    assert from_bag["rules"] == in_process["rules"]
    for name, technique in in_process["techniques"].items():  # the bag's ballots hold 5 ids, the run's 25 (R@N's N)
        bag = from_bag["techniques"][name]
        assert {key: v for key, v in bag.items() if key != "recall_at_n"} == \
               {key: v for key, v in technique.items() if key != "recall_at_n"}
        assert {n: v for n, v in technique["recall_at_n"].items() if int(n) <= 5} == bag["recall_at_n"], name
    combined = report(tmp_path, "both", corridor_sad_hog, BALLOTS, "--top-k", "5")
    assert set(combined["techniques"]) == {"sad", "hog", "AMOSNet", "AlexNet_VPR", "CALC", "CoHOG", "HOG", "HybridNet",
                                           "NetVLAD", "RegionVLAD"}
    assert combined["by_k"]["5"]["techniques"]["sad"] == from_bag["techniques"]["sad"]


def test_params_reach_the_technique(tmp_path, corridor_sad_hog):
    out = tmp_path / "patch4"
    assert ballots_main([str(DATASET), str(out), "--techniques", "sad", "--param", "sad.patch=4", "--param",
                         "sad.width=16", "--param", "sad.height=12", "--top-k", "5", "--quiet", "--cache-dir", "none"]) == 0
    default = {int(np.asarray(m.ids)[0]) for _, _, m in read_messages(corridor_sad_hog, [BALLOT_TOPIC]) if m.technique == "sad"}
    tiny = [m for _, _, m in read_messages(out, [BALLOT_TOPIC])]
    assert len(tiny) == 111 and {int(np.asarray(m.ids)[0]) for m in tiny} != default
    assert compute.parse_params(["cohog.candidates=50", "hog.color=false", "cohog.entropy_threshold=0.3"],
                                ["cohog", "hog"]) == {"cohog": {"candidates": 50, "entropy_threshold": 0.3},
                                                      "hog": {"color": False}}


@pytest.mark.parametrize("args, says", [
    (["--techniques", "sad", "--param", "sad.nope=1"], "sad has no parameter 'nope'; its parameters: width, height, patch"),
    (["--techniques", "sad", "--param", "sadpatch=4"], "write it as technique.name=value"),
    (["--techniques", "hog", "--param", "hog.size=big"], "size takes an integer"),
    (["--techniques", "sad", "--param", "hog.size=64"], "hog is not among the techniques run"),
    (["--techniques", "netvlad2"], "unknown technique(s) ['netvlad2']; valid techniques: hog"),
    (["--techniques", "precomputed"], "vpr-import ballots"),
    (["--techniques", "sad", "--top-k", "0"], "--top-k 0"),
    (["--techniques", "sad", "--top-k", "500"], "choose K from 1 to 111"),
    (["--techniques", "sad", "--map", "nowhere"], "--map nowhere does not exist"),
])
def test_bad_input_is_refused_with_what_to_do(tmp_path, capsys, args, says):
    out = tmp_path / "out"
    assert ballots_main([str(DATASET), str(out), "--quiet", "--cache-dir", "none", *args]) == 2
    assert says in capsys.readouterr().err
    assert not out.exists() and nothing_left(tmp_path)


def test_an_existing_output_is_refused_before_computing(tmp_path, capsys, monkeypatch):
    (tmp_path / "out").mkdir()
    monkeypatch.setattr(compute, "run_techniques", lambda *a, **k: pytest.fail("computed before refusing"))
    assert ballots_main([str(DATASET), str(tmp_path / "out"), "--techniques", "sad", "--quiet"]) == 2
    assert "exists already" in capsys.readouterr().err


def test_the_query_bag_and_the_map_are_each_read_once(tmp_path, monkeypatch):
    reads = count_bag_reads(monkeypatch)
    assert ballots_main([str(REPO / "bags" / "campus" / "queries"), str(tmp_path / "out"), "--map",
                         str(REPO / "bags" / "campus" / "map"), "--techniques", "hog", "--top-k", "5", "--quiet",
                         "--cache-dir", "none"]) == 0
    assert reads == once("queries", "map")


def test_a_bag_without_images_or_map_is_refused(tmp_path, capsys):
    assert ballots_main([str(BALLOTS), str(tmp_path / "out"), "--techniques", "sad", "--quiet"]) == 2
    assert "neither ballots nor query images" in capsys.readouterr().err
    assert ballots_main([str(tmp_path / "missing"), str(tmp_path / "out"), "--techniques", "sad", "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_ctrl_c_while_computing_or_writing_leaves_no_bag(tmp_path, capsys, monkeypatch):
    from vpr_technique_nodes.sad import Sad

    calls = {"n": 0}
    original = Sad.rank

    def interrupted(self, query, k):
        calls["n"] += 1
        if calls["n"] == 40:
            raise KeyboardInterrupt
        return original(self, query, k)

    monkeypatch.setattr(Sad, "rank", interrupted)
    out = tmp_path / "out"
    assert ballots_main([str(DATASET), str(out), "--techniques", "sad", "--quiet", "--cache-dir", "none"]) == 130
    assert "interrupted" in capsys.readouterr().err and not out.exists() and nothing_left(tmp_path)
    monkeypatch.setattr(Sad, "rank", original)

    from vpr_msgs_py.bags import BagWriter

    written = {"n": 0}
    write = BagWriter.write

    def interrupted_write(self, *args, **kwargs):
        written["n"] += 1
        if written["n"] == 50:
            raise KeyboardInterrupt
        return write(self, *args, **kwargs)

    monkeypatch.setattr(BagWriter, "write", interrupted_write)
    assert ballots_main([str(DATASET), str(out), "--techniques", "sad", "--quiet", "--cache-dir", "none"]) == 130
    assert written["n"] == 50 and not out.exists() and nothing_left(tmp_path)


def test_reference_descriptors_come_from_the_descriptor_cache(tmp_path, cache, monkeypatch):
    from vpr_technique_nodes.hog import Hog
    from vpr_technique_nodes.reference import load_reference

    refs = load_reference(DATASET).images[:30]
    assert compute.fit_map(Hog(), refs) is False  # described, then cached in the default folder
    files = list(cache.glob("hog-*.npy"))
    assert len(files) == 1
    described = {"n": 0}
    monkeypatch.setattr(Hog, "describe", lambda self, images: described.update(n=described["n"] + 1) or pytest.fail())
    technique = Hog()
    assert compute.fit_map(technique, refs) is True and described["n"] == 0
    assert np.array_equal(technique.references, np.load(files[0]))


def test_queries_are_compared_in_batches_never_as_one_matrix(monkeypatch):
    from vpr_technique_nodes.hog import Hog
    from vpr_technique_nodes.reference import load_reference
    from vpr_technique_nodes.technique import Query

    refs = load_reference(DATASET).images
    technique = Hog(size=64)
    compute.fit_map(technique, refs, "")
    shapes = []
    similarity = technique.similarity
    monkeypatch.setattr(technique, "similarity", lambda q: shapes.append(q.shape) or similarity(q))
    queries = refs[::-1] * 2  # 222 queries
    ids, scores = compute.rank_queries(technique, queries, list(range(len(queries))), 5, progress=False)
    assert shapes and max(s[0] for s in shapes) <= compute.QUERY_BATCH and sum(s[0] for s in shapes) == len(queries)
    single = technique.rank(Query(queries[7]), 5)  # the node's path gives the same ballot
    assert ids[7].tolist() == single.ids.tolist() and np.allclose(scores[7], single.scores, atol=1e-6)
    assert ids.shape == (len(queries), 5)


def test_help_names_the_command():
    with pytest.raises(SystemExit) as exit_:
        ballots_cli.parser().parse_args(["--help"])
    assert exit_.value.code == 0
