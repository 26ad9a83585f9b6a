"""vpr-play waits for ready readers before its first frame: none lost at the start, none played to no one."""
from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from vpr_msgs_py.diagnostics import BALLOT_READERS, TECHNIQUE, status_name

from conftest import REPO

CAMPUS_QUERIES = REPO / "bags/campus/queries"
FRAMES = 36  # the bag's queries


def play(env: dict, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "vpr_voter.graph.player", str(CAMPUS_QUERIES), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def stamp(msg) -> tuple[int, int]:
    return msg.header.stamp.sec, msg.header.stamp.nanosec


class Node:
    """An rclpy node of the test process in its own context, spinning in a thread."""

    def __init__(self, name: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.running = False
        self.thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.mark.ros
def test_with_no_reader_the_player_exits_non_zero_naming_the_topic(ros_env):
    player = play(ros_env, "--topic", "vpr/query/img", "--wait", "1")
    _, err = player.communicate(timeout=60)
    assert player.returncode != 0
    assert "no reader on /vpr/query/img" in err and "--no-wait" in err
    assert "played 36" not in err


@pytest.mark.ros
@pytest.mark.parametrize("reliability", ["best_effort", "reliable"])
def test_a_reader_that_appears_late_gets_every_frame(in_domain, reliability):
    """The player starts first; the reader (best effort as a technique's default sensor_data, or reliable)
    subscribes once the player's writer exists: every frame reaches it."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image

    qos = qos_profile_sensor_data if reliability == "best_effort" else QoSProfile(
        depth=300, reliability=ReliabilityPolicy.RELIABLE)
    reader = Node("late_reader")
    stamps: list[tuple[int, int]] = []
    try:
        player = play(in_domain, "--rate", "30", "--wait", "60")
        wait_for(lambda: reader.node.count_publishers("/vpr/query/image") >= 1, 60, "the player's image writer")
        reader.node.create_subscription(Image, "/vpr/query/image", lambda m: stamps.append(stamp(m)), qos)
        _, err = player.communicate(timeout=120)
        assert player.returncode == 0, err
        wait_for(lambda: len(stamps) >= FRAMES, 10, f"{FRAMES} frames (got {len(stamps)})")
        assert len(set(stamps)) == FRAMES
    finally:
        reader.close()


@pytest.mark.ros
def test_a_technique_reader_is_ready_once_its_ballots_have_a_reader(in_domain):
    """A technique node subscribed to the images is not ready while its ballots reach no one (the voter
    still starting): the player waits, and plays once the technique reports a ballot reader."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from vpr_msgs.msg import Ballot

    technique = Node("fake_technique")
    stamps: list[tuple[int, int]] = []
    readers = {"n": "0"}
    reports = []
    node = technique.node
    node.create_publisher(Ballot, "/vpr/ballots", 10)
    diagnostics = node.create_publisher(DiagnosticArray, "/diagnostics", 10)

    def report() -> None:  # as a technique node reports its ballot writer's matched readers
        status = DiagnosticStatus(name=status_name("/fake_technique", TECHNIQUE, "hog"),
                                  values=[KeyValue(key=BALLOT_READERS, value=readers["n"])])
        diagnostics.publish(DiagnosticArray(status=[status]))
        reports.append(readers["n"])

    node.create_timer(0.1, report)
    subscription = node.create_subscription(Image, "/vpr/query/image", lambda m: stamps.append(stamp(m)),
                                            QoSProfile(depth=300, reliability=ReliabilityPolicy.RELIABLE))
    try:
        player = play(in_domain, "--rate", "30", "--wait", "60")
        wait_for(lambda: subscription.get_publisher_count() >= 1, 60, "the player's writer to match")
        seen = len(reports)
        wait_for(lambda: len(reports) >= seen + 20, 30, "20 reports of no ballot reader")
        assert stamps == [] and player.poll() is None  # waiting, nothing played
        readers["n"] = "1"
        _, err = player.communicate(timeout=120)
        assert player.returncode == 0, err
        assert "ballots of /fake_technique" in err
        wait_for(lambda: len(stamps) >= FRAMES, 10, f"{FRAMES} frames (got {len(stamps)})")
    finally:
        technique.close()
