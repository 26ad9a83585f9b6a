"""One description of the live graph (vpr_voter.graph.config) and its two front ends: vpr-launch's processes
and ensemble.launch.py, run here with small stand-ins for `launch` and `launch_ros` (not on PyPI)."""
from __future__ import annotations

import configparser
import importlib.util
import re
import shlex
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO
from vpr_msgs_py.diagnostics import BALLOT_READERS, DECISIONS, MATCH_READERS, TECHNIQUE, status_name
from vpr_msgs_py.bags import BagWriter, read_messages
from vpr_msgs_py.stamps import ns_to_stamp
from vpr_voter.graph import launcher
from vpr_voter.graph.config import MODULES, GraphError, build, load_config, with_overrides

CONFIG = REPO / "src/vpr_voter/launch/corridor.yaml"
LAUNCH_FILE = REPO / "src/vpr_voter/launch/ensemble.launch.py"
BAG, BALLOTS = REPO / "bags/corridor", REPO / "bags/corridor_ballots"
START_NS = 1_700_000_000 * 10**9


def corridor(**overrides):
    return build(with_overrides(load_config(CONFIG), **overrides), base=CONFIG.parent)


# Small bags: a dataset bag (one reference, one compressed query `gap_s` after it) and a ballots bag


def _header(t, stamp_ns):
    sec, nanosec = ns_to_stamp(stamp_ns)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="camera")


def write_dataset_bag(path: Path, reference_set: str, gap_s: float = 0.1) -> Path:
    empty = np.zeros(0, np.uint8)
    with BagWriter(path) as bag:
        t = bag.types
        h = _header(t, START_NS)
        pose = t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                           orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        reference = t["vpr_msgs/msg/ReferenceImage"](
            header=h, reference_set=reference_set, reference_id=0, pose_valid=False, pose=pose,
            image=t["sensor_msgs/msg/Image"](header=h, height=0, width=0, encoding="", is_bigendian=0, step=0, data=empty),
            compressed_image=t["sensor_msgs/msg/CompressedImage"](header=h, format="", data=empty))
        bag.write("/vpr/reference/image", "vpr_msgs/msg/ReferenceImage", reference, START_NS)
        query_ns = START_NS + int(gap_s * 1e9)
        query = t["sensor_msgs/msg/CompressedImage"](header=_header(t, query_ns), format="jpeg", data=empty)
        bag.write("/vpr/query/image/compressed", "sensor_msgs/msg/CompressedImage", query, query_ns)
    return path


def write_ballots_bag(path: Path, reference_set: str) -> Path:
    with BagWriter(path) as bag:
        t = bag.types
        ballot = t["vpr_msgs/msg/Ballot"](header=_header(t, START_NS), technique="HOG", reference_set=reference_set,
                                          ids=np.asarray([0], np.uint32), scores=np.asarray([1.0], np.float32),
                                          compute_time=0.0, reference_count=1)
        bag.write("/vpr/ballots", "vpr_msgs/msg/Ballot", ballot, START_NS)
    return path


@pytest.fixture
def campus(tmp_path):
    """A dataset bag and a ballots bag of the reference set campus/ref, the query an hour after the map."""
    return (write_dataset_bag(tmp_path / "campus", "campus/ref", gap_s=3600.25),
            write_ballots_bag(tmp_path / "ballots", "campus/ref"))


# The description


def test_corridor_config_gives_unique_names_and_the_bags_reference_set():
    graph = corridor()
    names = [node.name for node in graph.nodes]
    assert len(set(names)) == len(names) == len(load_config(CONFIG)["techniques"]) + 2
    first_reference = next(msg for _, _, msg in read_messages(BAG, ["/vpr/reference/image"]))
    replayed = [n for n in graph.techniques if n.parameters["technique"] == "precomputed"]
    assert replayed and {n.parameters["reference_set"] for n in replayed} == {first_reference.reference_set}
    assert {"hog", "replay_hog"} <= set(names)
    assert graph.voter.parameters["voters"] == ["hog", "sad", "AMOSNet", "HOG", "AlexNet_VPR", "HybridNet", "NetVLAD",
                                                "RegionVLAD", "CoHOG", "CALC"]
    assert graph.player.arguments == (str(BAG), "--rate", "10", "--wait-for", "10")


CONFIGS = [c for folder in ("launch", "config") for c in sorted((REPO / "src/vpr_voter" / folder).glob("*.yaml"))]


@pytest.mark.parametrize("config", CONFIGS, ids=[c.name for c in CONFIGS])
def test_every_bundled_config_describes_a_graph(config):
    graph = build(load_config(config), base=config.parent)
    names = [node.full_name for node in graph.nodes]
    assert len(set(names)) == len(names) and graph.player is not None and graph.reference_set


def test_replayed_techniques_take_the_reference_set_of_the_bag_given(campus):
    bag, ballots = campus
    graph = corridor(bag=str(bag), ballots=str(ballots))
    assert graph.reference_set == "campus/ref"
    for node in graph.techniques:
        if node.parameters["technique"] == "precomputed":
            assert node.parameters["reference_set"] == "campus/ref" and node.parameters["matrix_path"] == str(ballots)
        else:
            assert node.parameters["reference"] == str(bag)
    assert graph.voter.parameters["reference"] == str(bag)


def test_ballots_of_another_reference_set_are_refused(tmp_path):
    bag = write_dataset_bag(tmp_path / "campus", "campus/ref")
    with pytest.raises(GraphError, match="'corridor/ref' but the map .* is 'campus/ref'"):
        corridor(bag=str(bag), ballots=str(BALLOTS))


def test_two_nodes_or_two_ballot_names_alike_are_refused():
    techniques = [{"technique": "hog"}, {"technique": "hog", "name": "hog_coarse", "cell": 32}]
    assert [n.name for n in build({"bag": str(BAG), "techniques": techniques}).techniques] == ["hog", "hog_coarse"]
    with pytest.raises(GraphError, match="cast ballots named 'hog'"):
        build({"bag": str(BAG), "techniques": [{"technique": "hog"}, {"technique": "hog", "node": "hog2"}]})
    with pytest.raises(GraphError, match="both named 'sad'"):
        build({"bag": str(BAG), "techniques": [{"technique": "sad"}, {"technique": "hog", "node": "sad"}]})


@pytest.mark.parametrize("config, message", [
    ({"namepsace": "/robot1"}, "unknown config key.*namepsace.*valid keys: bag"),
    ({"namespace": "/robot 1"}, "not a ROS namespace"),
    ({"player": "rosbag"}, "unknown player 'rosbag'; valid: vpr-play, ros2bag"),
    ({"bag": "no/such/bag"}, "bag no/such/bag is not a bag"),
    ({"ballots": ""}, "has no matrix_path and the config names no `ballots:`"),
    ({"techniques": [{"technique": "hog", "compressed": True}]}, "vpr-play publishes sensor_msgs/Image"),
    ({"voter": ["condorcet"]}, "`voter:` must be a mapping of the voter's parameters"),
])
def test_a_config_that_cannot_run_is_refused_saying_what_to_change(config, message):
    with pytest.raises(GraphError, match=message):
        build({**load_config(CONFIG), **config}, base=CONFIG.parent)


def test_only_path_parameters_are_resolved_against_the_configs_folder(tmp_path, monkeypatch):
    """A string naming something under the config's folder is made absolute only where the node's table
    says it is a path (Param.path): a label, a reference_set such as campus/ref or a topic passes unchanged."""
    for folder in ("campus/ref", "vpr/ballots", "runs/cache", "elsewhere"):
        (tmp_path / folder).mkdir(parents=True)
    (tmp_path / "runs/decisions.jsonl").write_text("")
    monkeypatch.chdir(tmp_path / "elsewhere")  # where none of them exists
    replayed = {"technique": "precomputed", "label": "campus/ref", "reference_set": "campus/ref",
                "ballot_topic": "vpr/ballots"}
    graph = build({"bag": str(BAG), "ballots": str(BALLOTS),
                   "techniques": [replayed, {"technique": "sad", "cache_dir": "runs/cache"}],
                   "voter": {"ballot_topic": "vpr/ballots", "reference_set": "campus/ref",
                             "record": "runs/decisions.jsonl"}}, base=tmp_path)
    precomputed, sad = (n.parameters for n in graph.techniques)
    assert {k: precomputed[k] for k in replayed} == replayed
    assert sad["cache_dir"] == str(tmp_path / "runs/cache")
    voter = graph.voter.parameters
    assert (voter["ballot_topic"], voter["reference_set"]) == ("vpr/ballots", "campus/ref")
    assert voter["record"] == str(tmp_path / "runs/decisions.jsonl") and voter["voters"] == ["campus/ref", "sad"]


def test_a_namespace_moves_every_node():
    graph = corridor(namespace="robot1/")
    assert {node.namespace for node in graph.nodes} == {"/robot1"}
    for node in graph.nodes:
        cmd = launcher.command(node)
        assert cmd[cmd.index("__ns:=/robot1") - 1] == "-r"
    assert graph.ballot_topic == "/robot1/vpr/ballots"  # where vpr-launch waits for the voter
    assert build({**load_config(CONFIG), "voter": {"ballot_topic": "/b"}}, CONFIG.parent).ballot_topic == "/b"


def test_ros2bag_player_subscribes_the_techniques_to_the_bags_compressed_queries(campus):
    bag, ballots = campus
    graph = corridor(bag=str(bag), ballots=str(ballots), player="ros2bag")
    assert graph.player is None and all(n.executable != "play" for n in graph.nodes)
    assert all(node.parameters["compressed"] is True for node in graph.techniques)
    # the query comes an hour after the map: start there, play the queries only
    assert graph.ros2_bag_play == ("ros2", "bag", "play", str(bag), "--topics", "/vpr/query/image/compressed",
                                   "--start-offset", "3600.250")
    moved = corridor(bag=str(bag), ballots=str(ballots), player="ros2bag", namespace="/robot2")
    assert moved.ros2_bag_play[-2:] == ("--remap", "/vpr/query/image/compressed:=/robot2/vpr/query/image/compressed")


def test_ros2bag_player_of_a_bag_without_idle_gap_plays_from_its_start(tmp_path):
    bag = write_dataset_bag(tmp_path / "bag", "x/ref", gap_s=0.2)
    graph = build({"bag": str(bag), "player": "ros2bag", "techniques": [{"technique": "sad"}]})
    assert graph.ros2_bag_play == ("ros2", "bag", "play", str(bag), "--topics", "/vpr/query/image/compressed")


# Front end 1: vpr-launch


def test_vpr_launch_processes_carry_the_description():
    graph = corridor(namespace="/robot1")
    for node in graph.nodes:
        cmd = launcher.command(node, python="python")
        assert cmd[:3] == ["python", "-m", node.module]
        ros = cmd[cmd.index("--ros-args"):]
        assert ros[1:3] == ["-r", f"__node:={node.name}"] and ["-r", "__ns:=/robot1"] == ros[3:5]
        assert tuple(cmd[3:cmd.index("--ros-args")]) == node.arguments
        given = [ros[i + 1] for i in range(len(ros)) if ros[i] == "-p"]
        # ROS reads -p values as YAML: read back, they are the description's parameters
        assert {k: yaml.safe_load(v) for k, v in (p.split(":=", 1) for p in given)} == node.parameters


@pytest.mark.parametrize("value", ["yes", "", "a,b", "it's", "10", "corridor/ref", "[x]", True, 2.0, 3, ["hog", "on"]])
def test_parameter_values_read_back_as_given(value):
    assert yaml.safe_load(launcher.parameter_text(value)) == value


def test_executables_are_the_packages_console_scripts():
    for (package, executable), module in MODULES.items():
        parser = configparser.ConfigParser(interpolation=None)
        parser.read(REPO / "src" / package / "setup.cfg")
        lines = parser.get("options.entry_points", "console_scripts").splitlines()
        scripts = {k.strip(): v.strip() for k, v in (line.split("=", 1) for line in lines if "=" in line)}
        assert scripts[executable] == f"{module}:main"


def test_vpr_launch_refuses_a_bad_config_in_one_line_with_exit_code_2(tmp_path, capsys):
    config = tmp_path / "bad.yaml"
    config.write_text(f"bag: {BAG}\ntechniques: [{{technique: hog}}, {{technique: hog}}]\n")
    assert launcher.main([str(config)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vpr-launch: ") and "\n" not in err and "'hog'" in err


@pytest.mark.parametrize("config, overrides, bad, valid", [
    (CONFIG, {"rule": "condorset"}, "'condorset'", "condorcet"),
    ("techniques: [{technique: hgo}]", {}, "'hgo'", "hog"),
    ("techniques: [{technique: hog, toop_k: 3}]", {}, "'toop_k'", "top_k"),
    ("techniques: [{technique: sad, top_k: 0}]", {}, "got 0", "in [1, 100000]"),
    ("techniques: [{technique: hog}]\nvoter: {timeout: fast}", {}, "'fast'", "a number"),
    ("techniques: [{technique: hog}]\nvoter: {image_qos: reliable}", {}, "'image_qos'", "min_voters"),
    ("techniques: [{technique: hog}]\nvoter: {top_k: 10}", {}, "top_k is now ranking_size", "ballot_depth"),
])
def test_every_value_is_checked_against_the_nodes_parameter_tables_before_anything_starts(
        tmp_path, monkeypatch, capsys, config, overrides, bad, valid):
    if not isinstance(config, Path):
        (tmp_path / "c.yaml").write_text(f"bag: {BAG}\n{config}\n")
        config = tmp_path / "c.yaml"
    with pytest.raises(GraphError, match=re.escape(bad)):
        build(with_overrides(load_config(config), **overrides), base=config.parent)
    started = []
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: started.append(a) or pytest.fail("a process started"))
    args = [str(config)] + (["--set-rule", overrides["rule"]] if overrides else [])
    assert launcher.main(args) == 2 and started == []
    err = capsys.readouterr().err.strip()
    assert err.startswith("vpr-launch: ") and "\n" not in err and bad in err and valid in err


@pytest.mark.ros
def test_readiness_follows_the_lifecycle_state_and_the_ballot_readers(in_domain):
    """A node is ready when active (asked of its get_state service), a technique once its ballots have a
    reader (its /diagnostics): not when it merely exists or subscribes."""
    import threading

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.lifecycle import LifecycleNode

    graph = corridor(namespace="/robot9")
    technique, voter = graph.techniques[0], graph.voter
    context = rclpy.Context()
    rclpy.init(context=context)
    fake_voter = LifecycleNode(voter.name, namespace=voter.namespace, context=context)
    fake = rclpy.create_node(technique.name, namespace=technique.namespace, context=context)
    publisher = fake.create_publisher(DiagnosticArray, "/diagnostics", 10)
    readers = {"n": "0"}

    def report() -> None:  # as a technique node does
        status = DiagnosticStatus(name=status_name(technique.full_name, TECHNIQUE, "sad"),
                                  values=[KeyValue(key=BALLOT_READERS, value=readers["n"])])
        publisher.publish(DiagnosticArray(status=[status]))

    fake.create_timer(0.2, report)
    executor = SingleThreadedExecutor(context=context)
    for node in (fake_voter, fake):
        executor.add_node(node)
    running = True

    def spin() -> None:
        while running:
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    readiness = launcher.Readiness([technique, voter], [technique])

    def wait_until(condition, what: str) -> dict:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            readiness.spin(0.1)
            waiting = readiness.waiting()
            if condition(waiting):
                return waiting
        raise AssertionError(f"timed out waiting for {what}: {readiness.waiting()}")

    try:
        waiting = wait_until(lambda w: "unconfigured" in w.get(voter.full_name, ""), "the voter's state")
        assert technique.full_name in waiting  # not a lifecycle node: never answers, still `starting`/configuring
        fake_voter.trigger_configure()
        fake_voter.trigger_activate()
        wait_until(lambda w: voter.full_name not in w, "the voter to be active")
        readiness.states[technique.full_name] = "active"  # as the technique answers once active
        assert "reach no reader" in wait_until(lambda w: "reader" in w.get(technique.full_name, ""), "ballot readers")[
            technique.full_name]
        readers["n"] = "1"
        assert wait_until(lambda w: not w, "every node ready") == {}
    finally:
        running = False
        thread.join(5)
        readiness.close()
        executor.shutdown()
        fake_voter.destroy_node()
        fake.destroy_node()
        context.try_shutdown()


@pytest.mark.ros
def test_a_node_that_fails_to_start_ends_the_wait_at_once_with_its_reason(tmp_path, ros_env, monkeypatch):
    """A technique whose map has no images fails its configure (one FATAL line, exit code 2): vpr-launch
    stops the graph at once, naming the node and its reason, and plays nothing."""
    empty = tmp_path / "no_images"
    empty.mkdir()
    config = tmp_path / "c.yaml"
    config.write_text(f"bag: {BAG}\ntechniques: [{{technique: sad, reference: {empty}}}]\nstart_timeout: 300\n")
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    run = subprocess.run([sys.executable, "-m", "vpr_voter.graph.launcher", str(config)], env=ros_env, capture_output=True,
                         text=True, timeout=280)
    assert run.returncode == 1, run.stderr
    lines = [line for line in run.stderr.splitlines() if line.startswith("vpr-launch: ") and "stopping" in line]
    assert len(lines) == 1 and "/sad exited (exit code 2): [FATAL]" in lines[0] and str(empty) in lines[0], run.stderr
    assert "playing" not in run.stderr


# Front end 2: ensemble.launch.py, with stand-ins for launch / launch_ros of the same signatures


class _Action:
    def __init__(self, **kwargs):
        self.__dict__.update(kwargs)


class DeclareLaunchArgument(_Action):
    def __init__(self, name, *, default_value=None, description=None, choices=None):
        super().__init__(name=name, default_value=default_value, description=description)


class OpaqueFunction(_Action):
    def __init__(self, *, function, args=None, kwargs=None):
        super().__init__(function=function)


class LogInfo(_Action):
    def __init__(self, *, msg):
        super().__init__(msg=msg)


class Node(_Action):
    def __init__(self, *, executable, package=None, name=None, namespace=None, exec_name=None, parameters=None,
                 remappings=None, ros_arguments=None, arguments=None, **kwargs):
        super().__init__(executable=executable, package=package, name=name, namespace=namespace,
                         parameters=parameters, remappings=remappings, arguments=arguments)


class LaunchConfiguration:
    def __init__(self, variable_name, *, default=None):
        self.name = variable_name

    def perform(self, context):
        return context.launch_configurations[self.name]


def run_launch_file(monkeypatch, path: Path = LAUNCH_FILE, **arguments) -> list:
    """What `ros2 launch` would start: the file's actions with the launch arguments given."""
    modules = {"launch": {"LaunchDescription": lambda initial_entities=None: list(initial_entities or [])},
               "launch.actions": {"DeclareLaunchArgument": DeclareLaunchArgument, "OpaqueFunction": OpaqueFunction,
                                  "LogInfo": LogInfo},
               "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
               "launch_ros": {}, "launch_ros.actions": {"Node": Node}}
    for name, attributes in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("ensemble_launch", path)
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    description = launch_file.generate_launch_description()
    declared = {a.name: a.default_value for a in description if isinstance(a, DeclareLaunchArgument)}
    unknown = set(arguments) - set(declared)
    assert not unknown, f"the launch file declares no {unknown}"
    context = types.SimpleNamespace(launch_configurations={**declared, **arguments})
    actions = [a for a in description if not isinstance(a, (DeclareLaunchArgument, OpaqueFunction))]
    for opaque in (a for a in description if isinstance(a, OpaqueFunction)):
        actions += opaque.function(context)
    return actions


def test_launch_file_starts_the_described_nodes_under_unique_names(monkeypatch):
    nodes = [a for a in run_launch_file(monkeypatch, bag=str(BAG), ballots=str(BALLOTS)) if isinstance(a, Node)]
    names = [n.name for n in nodes]
    assert len(set(names)) == len(names), f"two nodes of one name: {sorted(names)}"
    graph = corridor(bag=str(BAG), ballots=str(BALLOTS))
    assert [(n.package, n.executable, n.name) for n in nodes] == [(g.package, g.executable, g.name) for g in graph.nodes]
    for node, described in zip(nodes, graph.nodes):
        assert node.parameters == [described.parameters] and node.namespace is None
        assert tuple(node.arguments) == described.arguments and tuple(node.remappings) == described.remappings


def test_launch_file_labels_replayed_ballots_with_the_bags_reference_set(monkeypatch, campus):
    bag, ballots = campus
    nodes = [a for a in run_launch_file(monkeypatch, bag=str(bag), ballots=str(ballots)) if isinstance(a, Node)]
    replayed = [n for n in nodes if n.parameters[0].get("technique") == "precomputed"]
    assert replayed and {n.parameters[0]["reference_set"] for n in replayed} == {"campus/ref"}


def test_launch_file_namespace_and_ros2_bag_play(monkeypatch, campus):
    bag, ballots = campus
    actions = run_launch_file(monkeypatch, bag=str(bag), ballots=str(ballots), namespace="/robot1", player="ros2bag")
    nodes = [a for a in actions if isinstance(a, Node)]
    assert {n.namespace for n in nodes} == {"/robot1"} and "play" not in {n.executable for n in nodes}
    assert all(n.parameters[0]["compressed"] is True for n in nodes if n.executable == "technique")
    (log,) = [a for a in actions if isinstance(a, LogInfo)]
    expected = corridor(bag=str(bag), ballots=str(ballots), namespace="/robot1", player="ros2bag").ros2_bag_play
    assert shlex.split(log.msg.split(": ", 1)[1]) == list(expected)


# The graph live: two ensembles side by side in one ROS domain


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.extended  # two whole ensembles: about 27 s
def test_two_ensembles_under_two_namespaces_each_decide_their_own_frames(tmp_path, ros_env, in_domain):
    """vpr-launch --namespace /robot1 and /robot2 at once: each robot's ballots and matches stay under its
    namespace (its own technique's ballots, each frame once), and nothing is published at the root."""
    from helpers.graph import Recorder
    from vpr_msgs.msg import Ballot, PlaceMatch

    frames = sum(1 for _ in read_messages(BAG, ["/vpr/query/image/compressed"]))
    robots = ("robot1", "robot2")
    topics = {f"/{r}/vpr/{t}": m for r in robots for t, m in (("ballots", Ballot), ("place_match", PlaceMatch))}
    recorder = Recorder({**topics, "/vpr/ballots": Ballot, "/vpr/place_match": PlaceMatch})
    processes = []
    try:
        for robot in robots:
            config = tmp_path / f"{robot}.yaml"
            technique = {"technique": "sad", "name": f"sad_{robot}", "cache_dir": "none"}
            config.write_text(yaml.safe_dump({"bag": str(BAG), "rate": 10, "drain": 5.0, "techniques": [technique],
                                              "voter": {"timeout": 1.0, "record": str(tmp_path / f"{robot}.jsonl")}}))
            log = open(tmp_path / f"{robot}.log", "w")
            command = [sys.executable, "-m", "vpr_voter.graph.launcher", str(config), "--namespace", f"/{robot}"]
            processes.append(subprocess.Popen(command, env=ros_env, stdout=log, stderr=subprocess.STDOUT))
        for robot, process in zip(robots, processes):
            try:
                code = process.wait(90)
            except subprocess.TimeoutExpired:
                code = "still running after 90 s"
            assert code == 0, f"vpr-launch of {robot}: {code}\n" + (tmp_path / f"{robot}.log").read_text()[-3000:]
        counts = lambda: {t: len(recorder.get(t)) for t in topics}  # noqa: E731
        # A frame the technique skipped (behind, e.g. on a loaded machine) has only an abstention: no match.
        answered = lambda r: {(b.header.stamp.sec, b.header.stamp.nanosec)  # noqa: E731
                              for b in recorder.get(f"/{r}/vpr/ballots") if len(b.ids)}
        try:
            recorder.wait_for(lambda: all(len(recorder.get(f"/{r}/vpr/place_match")) >= len(answered(r)) for r in robots),
                              10, "the matches")
        except AssertionError as error:
            recorded = {r: len((tmp_path / f"{r}.jsonl").read_text().splitlines()) for r in robots}
            raise AssertionError(f"{error}: messages {counts()} for {frames} frames; decisions recorded {recorded}") from None
    finally:
        for process in processes:  # SIGINT: vpr-launch stops its nodes
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(30)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
        recorder.close()
    for robot in robots:
        ballots = recorder.get(f"/{robot}/vpr/ballots")
        assert {b.technique for b in ballots} == {f"sad_{robot}"}, f"{robot} got ballots of other ensembles"
        assert len(ballots) == frames, f"{robot}: {len(ballots)} ballots for {frames} frames"
        matches = recorder.get(f"/{robot}/vpr/place_match")
        stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in matches]
        assert len(stamps) == len(set(stamps)) and set(stamps) == answered(robot) and len(stamps) >= 0.9 * frames
        assert all(list(m.voters) == [f"sad_{robot}"] for m in matches)
    assert not recorder.get("/vpr/ballots") and not recorder.get("/vpr/place_match"), "something published at the root"


@pytest.mark.ros
@pytest.mark.slow
def test_ros2bag_player_graph_decides_the_frames_that_ros2_bag_play_publishes(tmp_path, ros_env, in_domain):
    """vpr-launch --player ros2bag --namespace /robot1, fed as `ros2 bag play` (not on PyPI) would feed it:
    the bag's recorded CompressedImage messages on the printed command's topic, remapped, default QoS."""
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import CompressedImage

    from helpers.graph import Recorder, reported
    from vpr_msgs.msg import Ballot, PlaceMatch

    config = tmp_path / "ros2bag.yaml"
    config.write_text(yaml.safe_dump({"bag": str(BAG), "voter": {"timeout": 1.0},
                                      "techniques": [{"technique": "sad", "cache_dir": "none"}]}))
    graph = build(with_overrides(load_config(config), player="ros2bag", namespace="/robot1"))
    command = list(graph.ros2_bag_play)
    topic = command[command.index("--topics") + 1]
    target = command[command.index("--remap") + 1].split(":=")[1]
    recorded = [msg for _, _, msg in read_messages(BAG, [topic])]
    from diagnostic_msgs.msg import DiagnosticArray

    recorder = Recorder({"/robot1/vpr/place_match": PlaceMatch, "/robot1/vpr/ballots": Ballot,
                         "/diagnostics": DiagnosticArray})
    # A frame the technique skipped (behind by more than max_delay, e.g. on a loaded machine) has only an
    # abstention: no match.
    answered = lambda: {(b.header.stamp.sec, b.header.stamp.nanosec)  # noqa: E731
                        for b in recorder.get("/robot1/vpr/ballots") if len(b.ids)}
    log = open(tmp_path / "launch.log", "w")
    launch = subprocess.Popen([sys.executable, "-m", "vpr_voter.graph.launcher", str(config), "--player", "ros2bag",
                               "--namespace", "/robot1"], env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    publisher = recorder.node.create_publisher(CompressedImage, target, QoSProfile(depth=10))
    try:
        def ready():  # matched by each writer, not only seen: the images reach the technique, its ballots the
            # voter and the recorder (two readers), the voter's matches the recorder
            return (publisher.get_subscription_count() >= 1
                    and reported(recorder, status_name("/robot1/sad", TECHNIQUE, "sad"), BALLOT_READERS) >= 2
                    and reported(recorder, status_name("/robot1/voter", DECISIONS), MATCH_READERS) >= 1)

        recorder.wait_for(lambda: ready() or launch.poll() is not None, 90, "the technique and the voter")
        assert launch.poll() is None, (tmp_path / "launch.log").read_text()[-3000:]
        for msg in recorded:
            out = CompressedImage(format=msg.format, data=msg.data.tobytes())
            out.header.stamp.sec, out.header.stamp.nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
            out.header.frame_id = msg.header.frame_id
            publisher.publish(out)
            time.sleep(0.025)
        try:
            recorder.wait_for(lambda: len(recorder.get("/robot1/vpr/ballots")) >= len(recorded) and
                              len(recorder.get("/robot1/vpr/place_match")) >= len(answered()), 20, "the matches")
        except AssertionError as error:
            got = len(recorder.get("/robot1/vpr/place_match"))
            ballots = recorder.get("/robot1/vpr/ballots")
            raise AssertionError(f"{error} ({got} of {len(recorded)}; {len(ballots)} ballots, "
                                 f"{sum(not len(b.ids) for b in ballots)} abstentions); last diagnostics: "
                                 f"{[(s.name, s.message, [(v.key, v.value) for v in s.values]) for a in recorder.get('/diagnostics')[-4:] for s in a.status if 'voter' in s.name]}"
                                 "; vpr-launch's log:\n"
                                 + (tmp_path / "launch.log").read_text()[-3000:]) from None
    finally:
        launch.send_signal(signal.SIGINT)
        try:
            launch.wait(30)
        except subprocess.TimeoutExpired:
            launch.kill()
            launch.wait()
        recorder.close()
    assert shlex.join(command) in (tmp_path / "launch.log").read_text()
    matches = recorder.get("/robot1/vpr/place_match")
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in matches}
    assert len(stamps) == len(matches) and stamps == answered() and len(matches) >= 0.9 * len(recorded)
