"""Test helpers for node graphs: start node processes, and record topics from the test process."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from conftest import REPO

BAG = REPO / "bags" / "corridor"
BALLOTS_BAG = REPO / "bags" / "corridor_ballots"


def params(**values) -> list[str]:
    out = []
    for key, value in values.items():
        text = "[" + ",".join(value) + "]" if isinstance(value, list) else str(value).lower() if isinstance(value, bool) else str(value)
        out += ["-p", f"{key}:={text}"]
    return out


class Graph:
    """Processes started for one test; every one is stopped at the end (SIGINT, then SIGKILL)."""

    def __init__(self, env: dict, logs: Path) -> None:
        self.env, self.logs, self.procs = env, logs, {}

    def start(self, name: str, module: str, *args: str) -> subprocess.Popen:
        log = open(self.logs / f"{name}.log", "w")
        proc = subprocess.Popen([sys.executable, "-m", module, *args], env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def technique(self, name: str, **values) -> subprocess.Popen:
        return self.start(name, "vpr_technique_nodes.technique_node", "--ros-args", "-r", f"__node:={name}",
                          *params(cache_dir="none", **values))

    def voter(self, name: str, **values) -> subprocess.Popen:
        return self.start(name, "vpr_voter.node.voter_node", "--ros-args", "-r", f"__node:={name}", *params(**values))

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text()

    def stop(self, name: str) -> None:
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def stop_all(self) -> None:
        for name in list(self.procs):
            self.stop(name)


class Recorder:
    """An rclpy node in the test process, spinning in a thread, keeping every message per topic."""

    def __init__(self, topics: dict[str, type]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("test_recorder", context=self.context)
        self.messages: dict[str, list] = {t: [] for t in topics}
        self.lock = threading.Lock()
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, msg_type in topics.items():
            self.node.create_subscription(msg_type, topic, lambda m, t=topic: self._keep(t, m), qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.running = True
        self.thread.start()

    def _keep(self, topic, msg) -> None:
        with self.lock:
            self.messages[topic].append(msg)

    def _spin(self) -> None:
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def get(self, topic: str) -> list:
        with self.lock:
            return list(self.messages[topic])

    def wait_for(self, condition, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return
            time.sleep(0.1)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def close(self) -> None:
        self.running = False
        self.thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def reported(recorder: Recorder, status: str, key: str) -> int:
    """The last value of `key` in the /diagnostics status named `status` (0 before one arrives); the
    recorder must record "/diagnostics"."""
    values = [dict((v.key, v.value) for v in s.values) for a in recorder.get("/diagnostics") for s in a.status
              if s.name == status]
    return int(values[-1][key]) if values else 0


def wait_until_matched(recorder: Recorder, readers: dict[str, tuple[str, int]], timeout: float = 60.0) -> None:
    """Wait until each writer has matched its readers, as its node reports them on /diagnostics:
    `readers` maps a status name to (key, count), e.g. {status_name("/hog", TECHNIQUE, "hog"): (BALLOT_READERS, 2)}.
    Seen in the graph is not matched: DDS matches each writer with each reader on its own, and a writer
    sends nothing to a reader it has not matched yet."""
    recorder.wait_for(lambda: all(reported(recorder, status, key) >= n for status, (key, n) in readers.items()),
                      timeout, f"the writers to match their readers: {readers}")

