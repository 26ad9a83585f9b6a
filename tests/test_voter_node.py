"""The voter node across processes, fed ballots by the test: the trust catalogue (time, who may vote,
parameters, diagnostics), each case as a robot integrator met it. Each test has its own ROS domain."""
from __future__ import annotations

import time

import numpy as np
import pytest

from vpr_msgs_py.diagnostics import BALLOTS_OF, DECISIONS, MATCH_READERS, parse_status_name

from helpers.graph import Graph, Recorder

pytestmark = [pytest.mark.ros, pytest.mark.slow]
S = 1_000_000_000
START = 1_600_000_000 * S
TECHNIQUES = ["hog", "sad", "cohog"]


@pytest.fixture
def graph(in_domain, tmp_path):
    g = Graph(in_domain, tmp_path)
    yield g
    g.stop_all()


class Feeder:
    """Publishes Ballot messages from the test process and reads what the voter publishes."""

    def __init__(self, topics: dict | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from vpr_msgs.msg import Ballot, PlaceMatch

        self.recorder = Recorder({"/vpr/place_match": PlaceMatch, "/diagnostics": DiagnosticArray, **(topics or {})})
        self.publisher = self.recorder.node.create_publisher(
            Ballot, "/vpr/ballots", QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))

    def wait_for_voter(self, count: int = 1) -> None:
        """Until `count` voters are matched both ways: this publisher's ballots reach them (its matched
        readers) and their decisions reach the recorder (each voter's `match_subscribers`)."""
        def listening() -> int:
            last = {s.name: dict((v.key, v.value) for v in s.values) for a in self.recorder.get("/diagnostics")
                    for s in a.status if (name := parse_status_name(s.name)) and name.kind == DECISIONS}
            return sum(int(v.get(MATCH_READERS, 0)) >= 1 for v in last.values())

        self.recorder.wait_for(lambda: self.publisher.get_subscription_count() >= count and listening() >= count, 180,
                               "the voter")

    def ballot(self, stamp_ns: int, technique: str, ids=(1, 2, 3), reference_set="corridor/ref",
               reference_count=111) -> None:
        from vpr_msgs.msg import Ballot

        msg = Ballot(technique=technique, reference_set=reference_set, ids=[int(i) for i in ids],
                     scores=list(np.linspace(1.0, 0.5, len(ids))), reference_count=reference_count)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), S)
        self.publisher.publish(msg)

    def frames(self, first_ns: int, count: int, techniques=TECHNIQUES, period=0.02, ids=(1, 2, 3)) -> None:
        for i in range(count):
            for technique in techniques:
                self.ballot(first_ns + i * S // 10, technique, ids)
            time.sleep(period)

    def matches(self) -> list:
        return self.recorder.get("/vpr/place_match")

    def statuses(self, kind: str, subject: str = "") -> list:
        """The /diagnostics statuses of this kind (and subject), oldest first."""
        return [s for a in self.recorder.get("/diagnostics") for s in a.status
                if (name := parse_status_name(s.name)) and name.kind == kind and (not subject or name.subject == subject)]

    def close(self) -> None:
        self.recorder.close()


def values(status) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def latest(feeder, kind: str, subject: str = "") -> dict[str, str]:
    """The key values of the newest status of this kind (and subject) ({} before the first)."""
    found = feeder.statuses(kind, subject)
    return values(found[-1]) if found else {}


@pytest.fixture
def feeder(in_domain):
    f = Feeder()
    yield f
    f.close()


def stamps_of(matches) -> list[int]:
    return [m.header.stamp.sec * S + m.header.stamp.nanosec for m in matches]


def test_future_stamps_a_second_play_and_a_clock_reset_do_not_stop_decisions(graph, feeder):
    """Before: one ballot 5 s ahead made every later frame 'late' (0 of 93 decided, level OK); a second
    play of the same bag got 0 decisions; a ballot years ahead did the same."""
    graph.voter("voter", voters=TECHNIQUES, timeout=0.3, use_sim_time=True)  # no /clock: timers still run
    feeder.wait_for_voter()
    feeder.frames(START, 5)
    feeder.ballot(START + 5 * S + S // 20, "hog")  # 5 s ahead, between two frames
    feeder.ballot(START + 3 * 365 * 86400 * S, "sad")  # years ahead
    feeder.frames(START + S // 2, 93)
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 98, 30, "the 98 good frames decided")
    good = [s for s in stamps_of(feeder.matches()) if (s - START) % (S // 10) == 0]
    assert len(good) == 98
    jumps = [values(s) for s in feeder.statuses(BALLOTS_OF, "sad")]
    assert jumps and jumps[-1]["stamp_jump"] == "1"
    from diagnostic_msgs.msg import DiagnosticStatus

    feeder.recorder.wait_for(lambda: any(s.level == DiagnosticStatus.WARN and "stamp_jump" in s.message
                                         for s in feeder.statuses(BALLOTS_OF, "sad")), 5, "a WARN naming the stamp jump")
    before = len(feeder.matches())
    feeder.frames(START, 50)  # the same bag again: stamps jump back by 9.8 s
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= before + 50 - 20, 30, "the second play decided")
    assert "jumped back" in graph.log("voter")
    feeder.frames(START + 5 * S, 10)  # then 10 frames no technique answers (a stalled camera link) ...
    feeder.frames(START + 7 * S, 10)  # ... and the stream goes on
    feeder.recorder.wait_for(lambda: latest(feeder, DECISIONS).get("unseen") == "10", 20, "10 frames counted unseen")
    assert latest(feeder, DECISIONS)["resets"] == "1"  # counted and shown


def test_only_expected_voters_of_the_reference_set_count_and_bad_ballots_are_rejected(graph, feeder):
    """Before: made-up technique names flipped a decision; a rogue ballot of another reference set won the
    frame; ids beyond the map passed when reference_count said 0; an empty ballot blocked the real one; a
    10,000-id ballot froze the voter for 21 s while decision_latency said 1 ms."""
    graph.voter("voter", voters=TECHNIQUES, timeout=1.0, rule="plurality", ranking_size=0)
    feeder.wait_for_voter()
    stamp = START
    for name in ("made", "up", "names", "four"):  # four unexpected voters all for id 7
        feeder.ballot(stamp, name, ids=(7, 8))
    feeder.ballot(stamp, "hog", ids=(1, 7))
    feeder.ballot(stamp, "sad", ids=(1, 8))
    feeder.ballot(stamp, "cohog", ids=(2, 1))
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 1, 20, "the first decision")
    first = feeder.matches()[0]
    assert first.reference_id == 1 and sorted(first.voters) == sorted(TECHNIQUES)
    stamp += S // 10
    feeder.ballot(stamp, "hog", ids=(99,), reference_set="elsewhere")  # rogue first
    feeder.ballot(stamp, "hog", ids=(3, 4))
    feeder.ballot(stamp, "sad", ids=(3, 4), reference_count=0)
    feeder.ballot(stamp, "cohog", ids=(3, 500), reference_count=0)  # beyond the map: rejected
    feeder.ballot(stamp, "cohog", ids=(), reference_count=0)  # an abstention
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 2, 20, "the second decision")
    second = feeder.matches()[1]
    assert second.reference_id == 3 and second.reference_set == "corridor/ref"
    assert sorted(second.voters) == ["hog", "sad"] and list(second.abstained) == ["cohog"]
    stamp += S // 10
    started = time.monotonic()
    feeder.ballot(stamp, "cohog", ids=(), reference_count=0)
    feeder.ballot(stamp, "cohog", ids=(5, 6))  # the real ballot after the abstention still counts
    feeder.ballot(stamp, "hog", ids=range(10_000))  # rejected unread
    feeder.ballot(stamp, "hog", ids=(5,))
    feeder.ballot(stamp, "sad", ids=(5,))
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 3, 20, "the third decision")
    third = feeder.matches()[2]
    assert third.reference_id == 5 and sorted(third.voters) == sorted(TECHNIQUES) and not third.abstained
    assert time.monotonic() - started < 10
    assert 0 < third.decision_latency < time.monotonic() - started
    feeder.recorder.wait_for(lambda: latest(feeder, BALLOTS_OF, "cohog").get("abstained") == "2"
                             and latest(feeder, BALLOTS_OF, "hog").get("oversized") == "1", 20, "the third frame's counts")
    counts = {name: latest(feeder, BALLOTS_OF, name) for name in ("made", "hog", "cohog")}
    assert counts["made"]["unexpected"] == "1"
    assert counts["hog"]["wrong_reference_set"] == "1" and counts["hog"]["oversized"] == "1"
    assert counts["cohog"]["malformed"] == "1" and counts["cohog"]["abstained"] == "2"
    assert counts["cohog"]["duplicate"] == "0"
    voter_statuses = feeder.statuses(BALLOTS_OF) + feeder.statuses(DECISIONS)
    assert voter_statuses and all(parse_status_name(s.name).node == "/voter" for s in voter_statuses)


def test_parameters_apply_from_the_next_frame_or_are_refused_with_the_reason(graph, feeder):
    """Before: timeout, min_voters, voters and ballot_topic were acknowledged at run time and ignored."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    graph.voter("voter", voters=TECHNIQUES, timeout=30.0)
    feeder.wait_for_voter()
    client = feeder.recorder.node.create_client(SetParameters, "/voter/set_parameters")
    assert client.wait_for_service(timeout_sec=20)

    def set_(name, value):
        kind = {str: ParameterType.PARAMETER_STRING, float: ParameterType.PARAMETER_DOUBLE,
                int: ParameterType.PARAMETER_INTEGER, list: ParameterType.PARAMETER_STRING_ARRAY}[type(value)]
        field = {str: "string_value", float: "double_value", int: "integer_value", list: "string_array_value"}
        pv = ParameterValue(type=kind, **{field[type(value)]: value})
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=pv)]))
        feeder.recorder.wait_for(future.done, 10, f"set {name}")
        return future.result().results[0]

    refused = set_("ballot_topic", "other/ballots")
    assert not refused.successful and "read at configure" in refused.reason
    refused = set_("ranking_size", -3)
    assert not refused.successful and "ranking_size out of range. Min: 0, Max: 100000" in refused.reason
    refused = set_("timeout", "soon")
    assert not refused.successful
    assert set_("timeout", 0.2).successful and set_("voters", ["hog", "sad"]).successful
    assert set_("min_voters", 2).successful
    feeder.frames(START, 1, techniques=["hog", "sad"])
    feeder.recorder.wait_for(lambda: feeder.matches(), 10, "a decision with the new voters and timeout")
    assert sorted(feeder.matches()[0].voters) == ["hog", "sad"] and list(feeder.matches()[0].missing) == []
    feeder.frames(START + S, 1, techniques=["hog"])  # one ballot, min_voters 2: dropped after 0.2 s
    feeder.recorder.wait_for(lambda: latest(feeder, DECISIONS).get("dropped") == "1", 20, "the frame dropped")
    assert len(feeder.matches()) == 1  # dropped, never decided


def test_a_bad_start_parameter_ends_with_one_fatal_line_and_exit_code_2(graph):
    """Before: -p rule:=nope ended in a Python traceback; top_k:=-3 at start was taken; toop_k passed; the
    voter's top_k (the length of PlaceMatch's ranking) was taken for the K it votes at."""
    for name, params in (("nope", {"rule": "nope"}), ("negative", {"ranking_size": -3}), ("misspelt", {"toop_k": 3}),
                         ("weights", {"weights": "hog=-1"}), ("renamed", {"top_k": 10})):
        proc = graph.voter(name, **params)
        assert proc.wait(60) == 2, graph.log(name)
        log = graph.log(name)
        assert "Traceback" not in log and sum("FATAL" in line for line in log.splitlines()) == 1, log
    assert "unknown voting rule 'nope'" in graph.log("nope")
    assert "ranking_size must be an integer in [0, 100000], got -3" in graph.log("negative")
    assert "the voter's top_k is now ranking_size" in graph.log("renamed") and "ballot_depth" in graph.log("renamed")
    assert "unknown parameter(s) toop_k" in graph.log("misspelt") and "valid: rule," in graph.log("misspelt")


def test_kemeny_frames_it_refuses_are_decided_by_the_fallback_rule(graph, feeder):
    """Before: -p rule:=kemeny killed the voter on the first frame beyond its exact bound."""
    graph.voter("voter", rule="kemeny", voters=[f"t{i}" for i in range(12)], timeout=1.0)
    feeder.wait_for_voter()
    rng = np.random.default_rng(3)
    for f in range(3):  # 12 voters, each ranking 12 candidates at random: a large majority cycle
        for i in range(12):
            feeder.ballot(START + f * S // 10, f"t{i}", ids=rng.permutation(12))
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 3, 30, "three decisions")
    refused = [m for m in feeder.matches() if m.refused_rule == "kemeny"]
    assert refused and all(m.rule == "schulze" and m.reference_id >= 0 for m in refused)
    assert graph.procs["voter"].poll() is None
    feeder.recorder.wait_for(lambda: latest(feeder, DECISIONS).get("fallback") == str(len(refused)), 20,
                             "the fallback count")
    warnings = [line for line in graph.log("voter").splitlines() if "refused a frame" in line]
    assert len(warnings) == 1 and "repeats at most every 60 s" in warnings[0]  # logged once per minute
    assert "configured: kemeny (fallback schulze," in graph.log("voter")  # compiled at configure: kemeny refuses


def test_a_rule_that_decides_every_frame_leaves_its_fallback_uncompiled(graph, feeder):
    graph.voter("voter", rule="condorcet", voters=["t0", "t1"], timeout=1.0)
    feeder.wait_for_voter()
    assert "configured: condorcet (fallback schulze unused: condorcet decides every frame" in graph.log("voter")


def test_params_file_works_and_two_voters_on_one_match_topic_are_warned_about(graph, feeder, tmp_path):
    params = tmp_path / "voter.yaml"
    params.write_text("voter_a:\n  ros__parameters:\n    rule: borda\n    voters: [hog]\n"
                      "voter_b:\n  ros__parameters:\n    rule: plurality\n    voters: [hog]\n")
    graph.start("voter_a", "vpr_voter.node.voter_node", "--ros-args", "-r", "__node:=voter_a", "--params-file", str(params))
    graph.start("voter_b", "vpr_voter.node.voter_node", "--ros-args", "-r", "__node:=voter_b", "--params-file", str(params))
    feeder.wait_for_voter(2)
    feeder.frames(START, 2, techniques=["hog"])
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 4, 20, "both voters' decisions")
    assert sorted(m.rule for m in feeder.matches()) == ["borda", "borda", "plurality", "plurality"]
    feeder.recorder.wait_for(lambda: "2 publishers on /vpr/place_match" in graph.log("voter_a"), 10,
                             "a warning about the second publisher")


def test_the_sequence_stage_runs_live_and_resets_on_its_service(graph, feeder):
    from std_srvs.srv import Trigger

    graph.voter("voter", voters=TECHNIQUES, timeout=1.0, sequence="path", sequence_length=3, reference_count=111)
    feeder.wait_for_voter()
    assert "sequence path" in graph.log("voter")  # its kernels compiled at configure, not on the first frame
    for i in range(6):  # a route: frame i's best place is 10 + i
        for technique in TECHNIQUES:
            feeder.ballot(START + i * S // 10, technique, ids=(10 + i, 50 + i, 90))
        time.sleep(0.05)
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 6, 20, "six decisions")
    last = feeder.matches()[-1]
    assert last.sequence == "path" and list(last.sequence_ranking)[0] == 15 == last.reference_id
    assert last.ranking[0] == 15 and 0 < last.sequence_confidence <= 1
    client = feeder.recorder.node.create_client(Trigger, "/voter/reset_sequence")
    assert client.wait_for_service(timeout_sec=20)
    future = client.call_async(Trigger.Request())
    feeder.recorder.wait_for(future.done, 10, "the reset")
    assert future.result().success and "reset" in future.result().message


def test_ballot_depth_and_a_calibration_for_other_settings_in_the_live_voter(graph, feeder, tmp_path):
    from vpr_voter.stages.calibration import Calibration, write_calibrations

    calibration = tmp_path / "calibration.json"
    write_calibrations(calibration, [Calibration("constant", (), intercept=0.6, configuration={
        "rule": "borda", "sequence": "none", "k": 1, "techniques": ["hog", "sad"]})])
    graph.voter("voter", rule="borda", voters=TECHNIQUES, timeout=1.0, ballot_depth=1, calibration=str(calibration))
    feeder.wait_for_voter()
    assert "learned for another configuration: voters hog, sad, cohog (learned with hog, sad)" in graph.log("voter")
    for technique, ids in zip(TECHNIQUES, ((7, 5, 6), (8, 5, 6), (9, 5, 6))):  # all ids: 5 would win
        feeder.ballot(START, technique, ids=ids)
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 1, 20, "the decision")
    [match] = feeder.matches()
    assert match.reference_id == 7 and set(match.ranking) == {7, 8, 9}  # only each ballot's first id was read
    assert match.confidence == pytest.approx(0.6)  # the K = 1 calibration's probability
    assert "more ids than the K" not in graph.log("voter")  # read at K = 1, as learned
    graph.stop("voter")
    graph.voter("voter", rule="borda", voters=TECHNIQUES, timeout=1.0, calibration=str(calibration))  # every id
    feeder.wait_for_voter()
    for technique in TECHNIQUES:
        feeder.ballot(START + S, technique, ids=(7, 5, 6))
    feeder.recorder.wait_for(lambda: "more ids than the K = 1 the calibration was learned at" in graph.log("voter"),
                             20, "a warning that the ballots are deeper than the calibration's K")


def test_the_chosen_ensembles_file_applies_to_a_voter_in_a_namespace(graph, tmp_path):
    from vpr_voter.evaluation.selection import Configuration, Selection, write_voter_parameters

    chosen = Selection(Configuration(("hog", "sad"), "borda", 5), 0.9, 0.9, ("hog", 0.8), {}, 1.0, 1, 0.0)
    path = tmp_path / "ensemble.yaml"
    write_voter_parameters(path, chosen, "the first half", "the second half")
    graph.start("voter", "vpr_voter.node.voter_node", "--ros-args", "-r", "__ns:=/robot1", "--params-file", str(path))
    deadline = time.monotonic() + 120
    while "configured:" not in graph.log("voter") and time.monotonic() < deadline:
        time.sleep(0.2)
    assert "configured: borda" in graph.log("voter")  # a plain `voter` key left /robot1/voter at condorcet


def set_parameter(feeder, node: str, name: str, value):
    """Set one parameter of `node` through its set_parameters service; the SetParametersResult."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = feeder.recorder.node.create_client(SetParameters, f"/{node}/set_parameters")
    assert client.wait_for_service(timeout_sec=20)
    kind, field = {str: (ParameterType.PARAMETER_STRING, "string_value"),
                   int: (ParameterType.PARAMETER_INTEGER, "integer_value")}[type(value)]
    future = client.call_async(SetParameters.Request(parameters=[
        Parameter(name=name, value=ParameterValue(type=kind, **{field: value}))]))
    feeder.recorder.wait_for(future.done, 10, f"set {name}")
    return future.result().results[0]


def test_a_full_disk_stops_the_recording_not_the_voter_and_an_abstained_frame_gets_no_match(graph, feeder):
    """Before: record:=FILE on a full disk killed the voter at a write (OSError: No space left on device); a
    voter without `voters` let any node on the domain vote without a word."""
    graph.voter("voter", record="/dev/full", timeout=0.3)  # /dev/full: every write fails with ENOSPC
    feeder.wait_for_voter()
    abstained = START + 2 * S // 10
    for i in range(5):
        for technique in ("hog", "sad"):
            feeder.ballot(START + i * S // 10, technique, ids=() if i == 2 else (1, 2, 3))
    feeder.recorder.wait_for(lambda: any(values(s).get("unrecorded") == "4" for s in feeder.statuses(DECISIONS)),
                             30, "four unrecorded decisions on /diagnostics")
    assert graph.procs["voter"].poll() is None
    assert sorted(stamps_of(feeder.matches())) == [START + i * S // 10 for i in (0, 1, 3, 4)]  # none for `abstained`
    assert abstained not in stamps_of(feeder.matches())
    log = graph.log("voter").splitlines()
    full = [line for line in log if "no space left" in line]
    assert len(full) == 1 and "/dev/full" in full[0] and "Traceback" not in graph.log("voter")
    open_voting = [line for line in log if "any node on the domain may vote" in line]
    assert len(open_voting) == 1 and "-p voters:=[hog,sad]" in open_voting[0]


def test_the_hmm_without_a_reference_count_refuses_frames_until_the_count_is_set(graph, feeder):
    """Before: sequence:=hmm without reference or reference_count, ballots stating no count, killed the voter on
    its first frame (ValueError in the ballot callback)."""
    graph.voter("voter", voters=["hog", "sad"], timeout=1.0, sequence="hmm")
    feeder.wait_for_voter()
    assert "any node on the domain may vote" not in graph.log("voter")
    for technique in ("hog", "sad"):
        feeder.ballot(START, technique, reference_count=0)
    feeder.recorder.wait_for(lambda: feeder.matches(), 20, "the first frame's PlaceMatch")
    [refused] = feeder.matches()
    assert refused.reference_id == -1 and refused.sequence == "" and refused.confidence == 0.0
    assert graph.procs["voter"].poll() is None and "needs the reference count" in graph.log("voter")
    assert set_parameter(feeder, "voter", "reference_count", 111).successful
    for technique in ("hog", "sad"):
        feeder.ballot(START + S // 10, technique, reference_count=0)
    feeder.recorder.wait_for(lambda: len(feeder.matches()) >= 2, 20, "the second frame's PlaceMatch")
    decided = feeder.matches()[1]
    assert decided.sequence == "hmm" and decided.reference_id == decided.sequence_ranking[0] >= 0
