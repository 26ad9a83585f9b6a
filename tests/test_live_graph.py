"""The live graph across processes on the Corridor bag: player -> hog, sad, precomputed -> voter.

Each test has its own ROS_DOMAIN_ID with discovery on localhost only (the `in_domain` fixture).
"""
from __future__ import annotations

import signal
from collections import defaultdict

import numpy as np
import pytest

from helpers.graph import BAG, BALLOTS_BAG, Graph, Recorder, reported, wait_until_matched
from vpr_msgs_py.diagnostics import BALLOT_READERS, DECISIONS, MATCH_READERS, TECHNIQUE, status_name
from vpr_msgs_py.dataset import query_stamp_ns
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.voting.rules import PAPER_RULES
from vpr_voter.voting.vote import vote_batch

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.extended]
TECHNIQUES = ["HybridNet", "hog", "sad"]  # sorted, as the voter orders ballots
TECHNIQUE_STATUSES = tuple(status_name(f"/{node}", TECHNIQUE, label) for node, label in (("hybridnet", "HybridNet"), ("hog", "hog"), ("sad", "sad")))


@pytest.fixture
def graph(in_domain, tmp_path):
    g = Graph(in_domain, tmp_path)
    yield g
    g.stop_all()


def start_techniques(graph: Graph) -> None:
    """Reliable image subscriptions: with sensor-data QoS (best effort) Fast DDS can lose a frame to every
    subscriber at once, e.g. while a technique process joins mid-run, and these tests count frames."""
    graph.technique("hog", technique="hog", reference=str(BAG), top_k=10, image_qos="reliable")
    graph.technique("sad", technique="sad", reference=str(BAG), top_k=10, image_qos="reliable")
    graph.technique("hybridnet", technique="precomputed", label="HybridNet", matrix_path=str(BALLOTS_BAG),
                    reference_set="corridor/ref", top_k=10, image_qos="reliable")


def by_stamp(messages) -> dict[int, list]:
    out = defaultdict(list)
    for m in messages:
        out[stamp_to_ns(m.header.stamp)].append(m)
    return out


def test_every_frame_gets_one_match_and_live_equals_offline_for_every_paper_rule(graph):
    from diagnostic_msgs.msg import DiagnosticArray
    from vpr_msgs.msg import Ballot, PlaceMatch

    frames = 30
    topics = {f"/vpr/match/{rule}": PlaceMatch for rule in PAPER_RULES}
    recorder = Recorder({"/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray, **topics})
    try:
        for rule in PAPER_RULES:
            graph.voter(f"voter_{rule}", rule=rule, voters=TECHNIQUES, timeout=5.0, ranking_size=0, match_topic=f"/vpr/match/{rule}",
                        record=str(graph.logs / f"{rule}.jsonl"))
        start_techniques(graph)
        wait_until_matched(recorder, {**{status: (BALLOT_READERS, 1 + len(PAPER_RULES)) for status in TECHNIQUE_STATUSES},
                                      **{status_name(f"/voter_{rule}", DECISIONS): (MATCH_READERS, 1) for rule in PAPER_RULES}})
        graph.start("player", "vpr_voter.graph.player", str(BAG), "--rate", "10", "--count", str(frames), "--wait-for", "3")
        try:
            recorder.wait_for(lambda: all(len(recorder.get(t)) >= frames for t in topics), 120, "a match for every frame")
        except AssertionError as error:
            counts = {t: len(recorder.get(t)) for t in topics}
            counts.update({f"recorded by voter_{rule}": len((graph.logs / f"{rule}.jsonl").read_text().splitlines())
                           for rule in PAPER_RULES if (graph.logs / f"{rule}.jsonl").exists()})
            short = min(topics, key=lambda t: len(recorder.get(t)))
            raise AssertionError(f"{error}: {counts}\n{what_is_missing(graph, recorder, frames, short)}") from None
        recorder.wait_for(lambda: len(recorder.get("/vpr/ballots")) >= frames * len(TECHNIQUES), 30, "every ballot")
        ballots = by_stamp(recorder.get("/vpr/ballots"))
        stamps = sorted(ballots)
        assert stamps == [query_stamp_ns(i) for i in range(frames)]
        ids = np.full((frames, 3, 10), -1)
        scores = np.zeros((frames, 3, 10))
        for f, stamp in enumerate(stamps):
            assert sorted(b.technique for b in ballots[stamp]) == TECHNIQUES
            for b in ballots[stamp]:
                n = TECHNIQUES.index(b.technique)
                ids[f, n, : len(b.ids)] = b.ids
                scores[f, n, : len(b.scores)] = b.scores
        for rule in PAPER_RULES:
            matches = by_stamp(recorder.get(f"/vpr/match/{rule}"))
            assert sorted(matches) == stamps and all(len(m) == 1 for m in matches.values())  # exactly one each
            offline = vote_batch(rule, ids, scores)
            for f, stamp in enumerate(stamps):
                live = matches[stamp][0]
                voted = sorted(b.technique for b in ballots[stamp] if len(b.ids))  # not those that abstained
                assert live.rule == rule and live.missing == [] and sorted(live.voters) == voted
                assert live.reference_id == offline.winners[f], (rule, f)
                assert live.confidence == pytest.approx(np.float32(offline.confidence[f]))
                assert list(live.ranking) == offline.frame(f).ranking.tolist()
    finally:
        recorder.close()


def what_is_missing(graph: Graph, recorder: Recorder, frames: int, topic: str = "/vpr/place_match") -> str:
    """For a failure message: the frames without a match, whose ballots came for them, the logs' tails."""
    decided = set(by_stamp(recorder.get(topic)))
    ballots = by_stamp(recorder.get("/vpr/ballots"))
    lines = []
    for i in range(frames):
        stamp = query_stamp_ns(i)
        if stamp not in decided:
            lines.append(f"frame {i}: no match; ballots from {sorted(b.technique for b in ballots.get(stamp, []))}")
    for name in graph.procs:
        lines.append(f"--- {name} (rc {graph.procs[name].poll()}):\n" + "\n".join(graph.log(name).splitlines()[-15:]))
    return "\n".join(lines)


def set_parameter(recorder: Recorder, node: str, name: str, value: str):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = recorder.node.create_client(SetParameters, f"/{node}/set_parameters")
    assert client.wait_for_service(timeout_sec=10)
    request = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=value))])
    future = client.call_async(request)
    recorder.wait_for(future.done, 10, f"set_parameters on {node}")
    return future.result().results[0]


def test_a_killed_technique_is_named_missing_then_counted_back_in_and_the_rule_switches_at_run_time(graph):
    from diagnostic_msgs.msg import DiagnosticArray
    from vpr_msgs.msg import Ballot, PlaceMatch

    frames = 60
    recorder = Recorder({"/vpr/place_match": PlaceMatch, "/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray})
    try:
        graph.voter("voter", rule="condorcet", voters=TECHNIQUES, timeout=1.0)
        start_techniques(graph)
        wait_until_matched(recorder, {**{status: (BALLOT_READERS, 2) for status in TECHNIQUE_STATUSES},
                                      status_name("/voter", DECISIONS): (MATCH_READERS, 1)})
        graph.start("player", "vpr_voter.graph.player", str(BAG), "--rate", "4", "--count", str(frames), "--wait-for", "3")
        matches = lambda: recorder.get("/vpr/place_match")  # noqa: E731
        recorder.wait_for(lambda: len(matches()) >= 10, 60, "the first decisions")
        graph.procs["sad"].send_signal(signal.SIGKILL)
        graph.procs["sad"].wait()
        recorder.wait_for(lambda: sum(m.missing == ["sad"] for m in matches()) >= 3, 30, "decisions without sad")
        graph.technique("sad", technique="sad", reference=str(BAG), top_k=10, image_qos="reliable")  # restarted
        recorder.wait_for(lambda: sum(m.missing == [] for m in matches()[-3:]) == 3 and
                          any(m.missing == ["sad"] for m in matches()), 60, "sad counted back in")
        rejected = set_parameter(recorder, "voter", "rule", "majority")
        assert not rejected.successful and "valid rules: plurality, borda" in rejected.reason
        accepted = set_parameter(recorder, "voter", "rule", "borda")
        assert accepted.successful
        switched_at = len(matches())
        try:
            recorder.wait_for(lambda: len(matches()) >= frames, 120, "a match for every frame")
        except AssertionError as error:
            raise AssertionError(f"{error}\n{what_is_missing(graph, recorder, frames)}") from None
        recorder.wait_for(lambda: reported(recorder, status_name("/voter", DECISIONS), "decided") >= frames, 30,
                          "the voter's count of its decisions")  # all it published: no later duplicate can come
        decided = by_stamp(matches())
        assert sorted(decided) == [query_stamp_ns(i) for i in range(frames)]
        assert all(len(m) == 1 for m in decided.values())
        ordered = [decided[s][0] for s in sorted(decided)]
        assert all(m.rule == "borda" for m in ordered[switched_at + 1:])  # from the next frame on
        assert all(m.rule == "condorcet" for m in ordered[:10])
        outage = [m for m in ordered if m.missing == ["sad"]]
        assert outage and all(sorted(m.voters) == ["HybridNet", "hog"] and m.reference_id >= 0 for m in outage)
        assert ordered[-1].missing == []
        diagnostics = [s for a in recorder.get("/diagnostics") for s in a.status if s.hardware_id == "sad"]
        assert diagnostics and int(dict((v.key, v.value) for v in diagnostics[-1].values)["missing"]) == len(outage)
    finally:
        recorder.close()

