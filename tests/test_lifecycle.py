"""Managed nodes: a lifecycle manager configures, activates, deactivates and cleans up the voter and a
technique node, and swaps a technique's map without restarting its process; namespaces move a whole
ensemble."""
from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from helpers.graph import BAG, Graph, Recorder

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture
def graph(in_domain, tmp_path):
    g = Graph(in_domain, tmp_path)
    yield g
    g.stop_all()


class Manager:
    """The lifecycle services of nodes, called from the test process (as nav2's lifecycle manager does).

    A call waits as long as the node's process lives (a voter's first configure compiles its rules, a
    minute or more on a loaded machine with an empty cache), and fails at once, with the node's log, when
    it has exited; LIMIT_S only bounds a node that hangs."""

    LIMIT_S = 600

    def __init__(self, recorder: Recorder, graph: Graph) -> None:
        self.recorder, self.graph = recorder, graph

    def call(self, service_type, name: str, request):
        node = name.strip("/").split("/")[0]
        proc = self.graph.procs.get(node)
        gone = lambda: proc is not None and proc.poll() is not None  # noqa: E731
        client = self.recorder.node.create_client(service_type, name)
        self.recorder.wait_for(lambda: client.service_is_ready() or gone(), self.LIMIT_S, f"the service {name}")
        assert not gone(), f"{node} exited ({proc.returncode}) before {name} answered:\n{self.graph.log(node)}"
        future = client.call_async(request)
        self.recorder.wait_for(lambda: future.done() or gone(), self.LIMIT_S, name)
        assert future.done(), f"{node} exited ({proc.returncode}) before {name} answered:\n{self.graph.log(node)}"
        return future.result()

    def state(self, node: str) -> str:
        from lifecycle_msgs.srv import GetState

        return self.call(GetState, f"{node}/get_state", GetState.Request()).current_state.label

    def transition(self, node: str, label: str) -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        ids = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP}
        return self.call(ChangeState, f"{node}/change_state",
                         ChangeState.Request(transition=Transition(id=ids[label]))).success

    def set_string(self, node: str, name: str, value: str):
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        request = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value=value))])
        return self.call(SetParameters, f"{node}/set_parameters", request).results[0]


def folder(path, seed: int, count: int = 4):
    path.mkdir()
    for i in range(count):
        cv2.imwrite(str(path / f"{i}.png"), np.random.default_rng(seed * 100 + i).integers(0, 255, (60, 80, 3), np.uint8))
    return path


def test_a_lifecycle_manager_swaps_a_techniques_map_without_restarting_it(graph, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from vpr_msgs.msg import Ballot

    first, second = folder(tmp_path / "first", 1), folder(tmp_path / "second", 2, count=6)
    proc = graph.technique("sad", technique="sad", reference=str(first), autostart=False, image_qos="reliable")
    recorder = Recorder({"/vpr/ballots": Ballot})
    manager = Manager(recorder, graph)
    try:
        publisher = recorder.node.create_publisher(Image, "/vpr/query/image",
                                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        assert manager.state("/sad") == "unconfigured"
        assert publisher.get_subscription_count() == 0  # not active: not subscribed
        assert manager.transition("/sad", "configure") and manager.state("/sad") == "inactive"
        refused = manager.set_string("/sad", "reference", str(second))
        assert not refused.successful and "read at configure" in refused.reason
        assert manager.transition("/sad", "activate")
        recorder.wait_for(lambda: publisher.get_subscription_count() == 1, 30, "the subscription")

        def answer(stamp: int):
            msg = Image(encoding="bgr8", height=60, width=80, step=240,
                        data=cv2.imread(str(first / "0.png")).tobytes())
            msg.header.stamp.sec = stamp
            publisher.publish(msg)
            recorder.wait_for(lambda: any(b.header.stamp.sec == stamp for b in recorder.get("/vpr/ballots")), 30,
                              f"a ballot for frame {stamp}")
            return next(b for b in recorder.get("/vpr/ballots") if b.header.stamp.sec == stamp)

        before = answer(1)
        assert before.reference_set == f"{tmp_path.name}/first" and before.reference_count == 4
        assert manager.transition("/sad", "deactivate")
        recorder.wait_for(lambda: publisher.get_subscription_count() == 0, 30, "the subscription released")
        assert manager.transition("/sad", "cleanup") and manager.state("/sad") == "unconfigured"
        assert manager.set_string("/sad", "reference", str(second)).successful
        assert manager.transition("/sad", "configure") and manager.transition("/sad", "activate")
        recorder.wait_for(lambda: publisher.get_subscription_count() == 1, 30, "the subscription again")
        swapped = answer(2)
        assert swapped.reference_set == f"{tmp_path.name}/second" and swapped.reference_count == 6
        assert proc.poll() is None  # the same process throughout
    finally:
        recorder.close()


def test_the_voter_waits_for_its_manager_and_fails_configure_on_a_bad_map(graph, tmp_path):
    from vpr_msgs.msg import PlaceMatch

    graph.voter("voter", autostart=False, reference=str(tmp_path / "missing_map"))
    recorder = Recorder({"/vpr/place_match": PlaceMatch})
    manager = Manager(recorder, graph)
    try:
        assert manager.state("/voter") == "unconfigured"
        assert not manager.transition("/voter", "configure")  # the map bag does not exist
        assert manager.state("/voter") == "unconfigured"
        assert "cannot read the map bag" in graph.log("voter")
        assert manager.set_string("/voter", "reference", str(BAG)).successful
        assert manager.transition("/voter", "configure") and manager.transition("/voter", "activate")
        assert manager.state("/voter") == "active" and graph.procs["voter"].poll() is None
    finally:
        recorder.close()


def transition_by_label(manager: Manager, node: str, label: str) -> bool:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    return manager.call(ChangeState, f"{node}/change_state",
                        ChangeState.Request(transition=Transition(label=label))).success


def test_a_transition_invalid_in_the_current_state_is_refused_by_id_as_by_label(graph, tmp_path):
    """Before: activate or configure *by id* on an active node, or activate on an unconfigured one, raised
    RCLError 'Transition is not registered' in the service callback and ended the voter and technique."""
    graph.voter("voter")
    graph.technique("sad", technique="sad", reference=str(folder(tmp_path / "map", 3)))
    graph.technique("idle", technique="sad", reference=str(folder(tmp_path / "map2", 4)), autostart=False)
    recorder = Recorder({})
    manager = Manager(recorder, graph)
    try:
        for node in ("/voter", "/sad"):
            recorder.wait_for(lambda: manager.state(node) == "active", 60, f"{node} active")
            for label in ("activate", "configure"):
                assert not manager.transition(node, label), f"{label} by id on an active {node}"
                assert not transition_by_label(manager, node, label), f"{label} by label on an active {node}"
            assert manager.state(node) == "active"
        assert not manager.transition("/idle", "activate") and manager.state("/idle") == "unconfigured"
        assert manager.transition("/idle", "configure") and manager.transition("/idle", "activate")
        assert all(proc.poll() is None for proc in graph.procs.values())
        assert "refusing lifecycle transition id 3: not valid in state 'active'" in graph.log("voter")
    finally:
        recorder.close()


def test_run_time_parameters_take_integers_for_floats_and_file_paths_are_read_only(graph, tmp_path):
    """Before: `set_parameters timeout=1` (an integer) was refused with 'Wrong parameter type' though
    `-p timeout:=1` is taken at start; `record`, `calibration`, `weights` and a technique's `cache_dir`
    could be pointed at any file by any node on the domain (record appends to it)."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    graph.voter("voter")
    graph.technique("sad", technique="sad", reference=str(folder(tmp_path / "map", 3)))
    recorder = Recorder({})
    manager = Manager(recorder, graph)

    def set_(node: str, name: str, **value):
        kind = ParameterType.PARAMETER_INTEGER if "integer_value" in value else ParameterType.PARAMETER_STRING
        request = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(type=kind, **value))])
        return manager.call(SetParameters, f"{node}/set_parameters", request).results[0]

    try:
        for node in ("/voter", "/sad"):
            recorder.wait_for(lambda: manager.state(node) == "active", 60, f"{node} active")
        assert set_("/voter", "timeout", integer_value=1).successful
        assert set_("/sad", "max_delay", integer_value=2).successful
        victim = tmp_path / "victim.txt"
        for node, name in (("/voter", "record"), ("/voter", "calibration"), ("/voter", "weights"),
                           ("/sad", "cache_dir")):
            refused = set_(node, name, string_value=str(victim))
            assert not refused.successful and "read-only" in refused.reason.replace("read only", "read-only"), name
        assert not victim.exists()
    finally:
        recorder.close()


def test_an_empty_list_at_start_is_an_empty_list(graph):
    """Before: `-p voters:=[]` (rclpy parses `[]` as an empty byte array) ended the voter with a traceback,
    InvalidParameterTypeException 'expecting type STRING_ARRAY'."""
    graph.voter("voter", voters=[])
    recorder = Recorder({})
    try:
        manager = Manager(recorder, graph)
        recorder.wait_for(lambda: graph.procs["voter"].poll() is not None or manager.state("/voter") == "active", 60,
                          "the voter active")
        assert graph.procs["voter"].poll() is None and "Traceback" not in graph.log("voter"), graph.log("voter")
    finally:
        recorder.close()


def test_run_time_integer_lists_for_lists_of_numbers_become_floats():
    """A model's `mean` set at run time as [0, 0, 0] (ros2 param set's integers) is taken as at start."""
    from types import SimpleNamespace

    from rclpy.parameter import Parameter

    from vpr_msgs_py.ros.managed_node import ManagedNode
    from vpr_msgs_py.parameters import Floats, Ints, Param

    table = {"mean": Param("mean", Floats(), "means"), "input_size": Param("input_size", Ints(), "sizes")}
    mean, size = ManagedNode._coerce_parameters(SimpleNamespace(table=table), [
        Parameter("mean", Parameter.Type.INTEGER_ARRAY, [0, 1, 0]),
        Parameter("input_size", Parameter.Type.INTEGER_ARRAY, [224, 224])])
    assert mean.type_ == Parameter.Type.DOUBLE_ARRAY and list(mean.value) == [0.0, 1.0, 0.0]
    assert size.type_ == Parameter.Type.INTEGER_ARRAY and list(size.value) == [224, 224]
