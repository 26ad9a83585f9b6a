"""Probes of the live nodes as a robot team and an attacker on the same ROS domain would try them
(issue 23): requests that would kill a node, files and parameters a peer could point elsewhere, made-up
voters, rogue reference sets and stamps, featureless frames. Each probe starts its own nodes, is bounded
in time, talks on loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a domain of its own) and
prints one line: held or NOT HELD, with what it saw.

    python benchmarks/probe_hardening.py [--only NAME[,NAME...]] [--logs DIR]

Exit code 0 when every probe held, 1 otherwise. The tests (tests/test_lifecycle.py, test_voter_node.py,
test_synchroniser.py, test_technique_node.py, ...) check each item; this script replays them against
the nodes as processes, in one run, for docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from vpr_msgs_py.diagnostics import BALLOTS_OF, DECISIONS, MATCH_READERS, parse_status_name

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _graph import REPO, Processes, node_argv, proc_stats  # noqa: E402

S = 1_000_000_000
START = 1_600_000_000 * S
LEGIT = ["hog", "sad", "cohog"]
PROBE_LIMIT_S = 90.0  # each probe ends by then, held or not


class Peer:
    """An rclpy node of the probe's own: publishes ballots and images, calls services, records topics."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image
        from vpr_msgs.msg import Ballot, PlaceMatch

        rclpy.init()
        self.node = rclpy.create_node(f"probe_{os.getpid()}")
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.ballots = self.node.create_publisher(Ballot, "/vpr/ballots", reliable)
        self.images = self.node.create_publisher(Image, "/vpr/query/image", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.lock = threading.Lock()
        self.received: dict[str, list] = {"match": [], "diag": [], "ballot": []}
        self.node.create_subscription(PlaceMatch, "/vpr/place_match", lambda m: self._keep("match", m), reliable)
        self.node.create_subscription(Ballot, "/vpr/ballots", lambda m: self._keep("ballot", m), reliable)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self._keep("diag", m), 100)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinning = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _keep(self, kind: str, msg: Any) -> None:
        with self.lock:
            self.received[kind].append(msg)

    def _spin(self) -> None:
        while self.spinning:
            self.executor.spin_once(timeout_sec=0.05)

    def clear(self) -> None:
        with self.lock:
            for kind in self.received:
                self.received[kind] = []

    def get(self, kind: str) -> list:
        with self.lock:
            return list(self.received[kind])

    def wait_for(self, condition: Callable[[], bool], limit_s: float) -> bool:
        deadline = time.monotonic() + limit_s
        while time.monotonic() < deadline:
            if condition():
                return True
            time.sleep(0.05)
        return condition()

    def ballot(self, stamp_ns: int, technique: str, ids=(1, 2, 3), reference_set: str = "corridor/ref",
               reference_count: int = 111) -> None:
        from vpr_msgs.msg import Ballot

        msg = Ballot(technique=technique, reference_set=reference_set, ids=[int(i) for i in ids],
                     scores=[float(s) for s in np.linspace(1.0, 0.5, len(ids))], reference_count=reference_count)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), S)
        self.ballots.publish(msg)

    def image(self, stamp_ns: int, pixels: np.ndarray) -> None:
        from sensor_msgs.msg import Image

        msg = Image(encoding="bgr8", height=pixels.shape[0], width=pixels.shape[1], step=pixels.shape[1] * 3,
                    data=pixels.tobytes())
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), S)
        self.images.publish(msg)

    def call(self, kind: Any, name: str, request: Any, limit_s: float = 20.0) -> Any:
        client = self.node.create_client(kind, name)
        try:
            if not client.wait_for_service(timeout_sec=limit_s):
                return None
            future = client.call_async(request)
            return future.result() if self.wait_for(future.done, limit_s) else None
        finally:
            self.node.destroy_client(client)

    def set_parameter(self, node: str, name: str, value: Any) -> Any:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        result = self.call(SetParameters, f"{node}/set_parameters",
                           SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
        return None if result is None else result.results[0]

    def transition(self, node: str, transition_id: int) -> bool | None:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        result = self.call(ChangeState, f"{node}/change_state", ChangeState.Request(transition=Transition(id=transition_id)))
        return None if result is None else result.success

    def state(self, node: str) -> str:
        from lifecycle_msgs.srv import GetState

        result = self.call(GetState, f"{node}/get_state", GetState.Request())
        return "" if result is None else result.current_state.label

    def statuses(self, kind: str, subject: str = "") -> list:
        return [s for a in self.get("diag") for s in a.status
                if (name := parse_status_name(s.name)) and name.kind == kind and (not subject or name.subject == subject)]

    def voter_listening(self) -> bool:
        """The voter reads our ballots and we read its decisions."""
        return self.ballots.get_subscription_count() >= 1 and any(
            int({v.key: v.value for v in s.values}.get(MATCH_READERS, 0)) >= 1 for s in self.statuses(DECISIONS))

    def close(self) -> None:
        import rclpy

        self.spinning = False
        self.thread.join()
        self.node.destroy_node()
        rclpy.shutdown()


def values(status: Any) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def frames(peer: Peer, first_ns: int, count: int, techniques=LEGIT, ids=(1, 2, 3), period: float = 0.02) -> None:
    for i in range(count):
        for technique in techniques:
            peer.ballot(first_ns + i * S // 10, technique, ids)
        time.sleep(period)


def decided(peer: Peer, first_ns: int, count: int) -> int:
    wanted = {first_ns + i * S // 10 for i in range(count)}
    return len({m.header.stamp.sec * S + m.header.stamp.nanosec for m in peer.get("match")} & wanted)


class Probes:
    def __init__(self, peer: Peer, logs: Path, env: dict[str, str]) -> None:
        self.peer, self.logs, self.env = peer, logs, env
        self.procs = Processes(logs)
        self.map_folder = logs / "map"
        if not self.map_folder.exists():
            import cv2

            self.map_folder.mkdir(parents=True)
            rng = np.random.default_rng(1)
            for i in range(6):
                cv2.imwrite(str(self.map_folder / f"{i}.png"), rng.integers(0, 255, (60, 80, 3), np.uint8))

    def voter(self, name: str, **params: Any):
        return self.procs.start(name, node_argv("vpr_voter.node.voter_node", {**params}, {"__node": "voter"}), self.env)

    def technique(self, name: str, **params: Any):
        return self.procs.start(name, node_argv("vpr_technique_nodes.technique_node",
                                                {"cache_dir": "none", **params}, {"__node": name}), self.env)

    def ready_voter(self) -> bool:
        return self.peer.wait_for(self.peer.voter_listening, 60)

    def finish(self) -> None:
        self.procs.stop_all()
        self.procs = Processes(self.logs)
        self.peer.clear()

    # --- requests that would kill a node --------------------------------------------------------------
    def lifecycle_ids(self) -> tuple[bool, str]:
        from lifecycle_msgs.msg import Transition

        self.voter("voter_lifecycle")
        self.technique("sad", technique="sad", reference=str(self.map_folder))
        alive = self.peer.wait_for(lambda: self.peer.state("/voter") == "active" and self.peer.state("/sad") == "active", 60)
        answers = [self.peer.transition(node, t) for node in ("/voter", "/sad")
                   for t in (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CONFIGURE)]
        survived = all(p.poll() is None for p in self.procs.procs.values())
        states = [self.peer.state("/voter"), self.peer.state("/sad")]
        held = alive and answers == [False] * 4 and survived and states == ["active", "active"]
        return held, f"activate/configure by id on active nodes answered {answers}; alive {survived}; states {states}"

    def hmm_without_reference_count(self) -> tuple[bool, str]:
        proc = self.voter("voter_hmm", sequence="hmm")
        self.peer.wait_for(lambda: proc.poll() is not None or self.peer.voter_listening(), 60)
        if proc.poll() is None:  # accepted: it must survive frames without a reference count
            frames(self.peer, START, 5, ids=(1, 2, 3))
            for i in range(5):
                for t in LEGIT:
                    self.peer.ballot(START + S + i * S // 10, t, reference_count=0)
            time.sleep(0)  # frames are sent; wait on the decisions
            self.peer.wait_for(lambda: decided(self.peer, START, 5) >= 5, 10)
            return proc.poll() is None, f"accepted at start; alive after frames: {proc.poll() is None}"
        log = self.procs.log("voter_hmm")
        fatal = [line for line in log.splitlines() if "FATAL" in line]
        return proc.returncode == 2 and len(fatal) == 1, f"refused at start (exit {proc.returncode}): {fatal[:1]}"

    def record_on_a_full_disk(self) -> tuple[bool, str]:
        proc = self.voter("voter_record", record="/dev/full", voters=LEGIT, timeout=0.3)
        if not self.ready_voter():
            return False, "voter not ready"
        frames(self.peer, START, 100)
        self.peer.wait_for(lambda: decided(self.peer, START, 100) >= 100, 20)
        n = decided(self.peer, START, 100)
        log = self.procs.log("voter_record")
        said = sum("no space left" in line.lower() for line in log.splitlines())
        return proc.poll() is None and n == 100 and said == 1, f"{n} of 100 decided, alive {proc.poll() is None}, said {said}x"

    # --- what a peer on the domain can change -----------------------------------------------------------
    def file_parameters_at_run_time(self) -> tuple[bool, str]:
        self.voter("voter_paths")
        self.technique("sad", technique="sad", reference=str(self.map_folder))
        self.technique("pre", technique="precomputed",
                       matrix_path=str(REPO / "bags" / "corridor_ballots"), label="HOG")
        self.peer.wait_for(lambda: all(self.peer.state(n) == "active" for n in ("/voter", "/sad", "/pre")), 60)
        victim = self.logs / "victim.txt"
        refused = {f"{node} {name}": self.peer.set_parameter(node, name, str(victim))
                   for node, name in (("/voter", "record"), ("/voter", "calibration"), ("/voter", "weights"),
                                      ("/sad", "cache_dir"), ("/pre", "matrix_path"))}
        ok = all(r is not None and not r.successful for r in refused.values()) and not victim.exists()
        return ok, ", ".join(f"{k}: {'refused' if r is not None and not r.successful else 'ACCEPTED'}" for k, r in refused.items())

    def refusals_echo_no_file_contents(self) -> tuple[bool, str]:
        secret = self.logs / "secret.yaml"
        secret.write_text("db_password: hunter2-SECRET\n")
        proc = self.voter("voter_secret", weights=str(secret))
        self.peer.wait_for(lambda: proc.poll() is not None, 60)
        log = self.procs.log("voter_secret")
        leaked = "hunter2" in log or "db_password" in log
        return proc.poll() is not None and not leaked, f"exit {proc.poll()}, file contents in the log: {leaked}"

    def bad_calibration_values(self) -> tuple[bool, str]:
        from vpr_voter.stages.calibration import Calibration, write_calibrations

        results = []
        for name, value in (("seven", 7.5), ("nan", float("nan"))):
            path = self.logs / f"calibration_{name}.json"
            write_calibrations(path, [Calibration("constant", (), intercept=0.5, configuration={
                "rule": "condorcet", "sequence": "none", "k": 0, "techniques": []})])
            path.write_text(path.read_text().replace('"probability": 0.5', f'"probability": {value}'.replace("nan", "NaN")))
            proc = self.voter(f"voter_cal_{name}", calibration=str(path))
            self.peer.wait_for(lambda: proc.poll() is not None or self.peer.voter_listening(), 60)
            results.append((name, proc.poll()))
            self.procs.stop(f"voter_cal_{name}")
        return all(code == 2 for _, code in results), f"exit codes {results}"

    def any_name_may_vote_is_warned_and_names_are_bounded(self) -> tuple[bool, str]:
        proc = self.voter("voter_names", timeout=0.2)
        if not self.ready_voter():
            return False, "voter not ready"
        _, before = proc_stats(proc.pid)
        rng = random.Random(7)
        for i in range(20_000):
            self.peer.ballot(START + (i % 50) * S // 10, "x" + "".join(rng.choices("abcdefghij", k=12)))
            if i % 500 == 0:
                time.sleep(0.01)
        time.sleep(0)
        self.peer.wait_for(lambda: False, 3.0)  # let the voter read the burst (a quiet period is the point)
        _, after = proc_stats(proc.pid)
        last = max((len(a.status) for a in self.peer.get("diag")[-5:]), default=0)
        warned = "any node on the domain" in self.procs.log("voter_names").lower()
        held = warned and last < 200 and after - before < 20
        return held, f"warned {warned}; RSS +{after - before:.1f} MiB; largest /diagnostics array {last} statuses"

    def rogue_first_reference_set(self) -> tuple[bool, str]:
        self.voter("voter_refset", voters=[], min_voters=2, timeout=0.3)
        if not self.ready_voter():
            return False, "voter not ready"
        self.peer.ballot(START - S // 10, "hog", reference_set="evil/ref")
        frames(self.peer, START, 10)
        self.peer.wait_for(lambda: decided(self.peer, START, 10) >= 10, 20)
        n = decided(self.peer, START, 10)
        return n == 10, f"{n} of 10 legitimate frames decided after a first ballot naming evil/ref"

    def rogue_stamps_ahead(self) -> tuple[bool, str]:
        self.voter("voter_stamps", voters=LEGIT, min_voters=2, timeout=0.3)
        if not self.ready_voter():
            return False, "voter not ready"
        for i in range(50):
            t = START + i * S // 10
            for technique in LEGIT:
                self.peer.ballot(t, technique)
            self.peer.ballot(t + int(8.5 * S) + i * S // 10, "hog", ids=(9, 8, 7))  # a second "hog", 8.5 s ahead
            time.sleep(0.02)
        self.peer.wait_for(lambda: decided(self.peer, START, 50) >= 50, 20)
        n = decided(self.peer, START, 50)
        counted = [values(s) for s in self.peer.statuses(BALLOTS_OF, "hog")]
        flagged = bool(counted) and any(int(v.get(k, 0)) > 0 for v in counted for k in v if "impostor" in k or "source" in k)
        return n >= 49 and flagged, f"{n} of 50 legitimate frames decided; second source counted: {flagged}"

    def featureless_frames(self) -> tuple[bool, str]:
        self.technique("sad", technique="sad", reference=str(self.map_folder), image_qos="reliable")
        self.voter("voter_blank", voters=["sad"], timeout=0.3)
        ready = self.peer.wait_for(lambda: self.peer.images.get_subscription_count() >= 1 and self.peer.voter_listening(), 60)
        if not ready:
            return False, "nodes not ready"
        rng = np.random.default_rng(0)
        blanks = [np.zeros((60, 80, 3), np.uint8), np.full((60, 80, 3), 255, np.uint8),
                  np.clip(128 + rng.normal(0, 2, (60, 80, 3)), 0, 255).astype(np.uint8)]
        for i, image in enumerate(blanks):
            self.peer.image(START + i * S // 10, image)
        self.peer.wait_for(lambda: len([b for b in self.peer.get("ballot") if b.technique == "sad"]) >= 3, 20)
        ballots = [b for b in self.peer.get("ballot") if b.technique == "sad"]
        self.peer.wait_for(lambda: False, 1.5)  # the voter's timeout for the frames, had it any ballot
        answered = [m for m in self.peer.get("match") if m.reference_id >= 0]
        abstained = sum(len(b.ids) == 0 for b in ballots)
        return abstained == 3 and not answered, f"{abstained} of 3 blank frames abstained; {len(answered)} answered"

    def integer_for_a_float(self) -> tuple[bool, str]:
        self.voter("voter_int")
        self.peer.wait_for(lambda: self.peer.state("/voter") == "active", 60)
        result = self.peer.set_parameter("/voter", "timeout", 1)
        return result is not None and result.successful, f"set_parameters timeout=1: {result and result.successful}"

    def one_fatal_line(self) -> tuple[bool, str]:
        proc = self.voter("voter_fatal", reference="/nonexistent")
        self.peer.wait_for(lambda: proc.poll() is not None, 60)
        fatal = [line for line in self.procs.log("voter_fatal").splitlines() if "FATAL" in line]
        return proc.poll() == 2 and len(fatal) == 1, f"exit {proc.poll()}, {len(fatal)} FATAL line(s)"


PROBES = ("lifecycle_ids", "hmm_without_reference_count", "record_on_a_full_disk", "file_parameters_at_run_time",
          "refusals_echo_no_file_contents", "bad_calibration_values", "any_name_may_vote_is_warned_and_names_are_bounded",
          "rogue_first_reference_set", "rogue_stamps_ahead", "featureless_frames", "integer_for_a_float",
          "one_fatal_line")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", default="", help="comma-separated probe names (default: all)")
    parser.add_argument("--logs", default="", help="folder for the nodes' logs (default: a temporary one)")
    args = parser.parse_args(argv)
    chosen = [p for p in PROBES if not args.only or p in args.only.split(",")]
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    logs = Path(args.logs or tempfile.mkdtemp(prefix="probe-hardening-"))
    logs.mkdir(parents=True, exist_ok=True)
    peer = Peer()
    probes = Probes(peer, logs, env)
    failed = 0
    try:
        for name in chosen:
            start = time.monotonic()
            result: list[tuple[bool, str]] = []
            worker = threading.Thread(target=lambda: result.append(getattr(probes, name)()), daemon=True)
            worker.start()
            worker.join(PROBE_LIMIT_S)
            held, detail = result[0] if result else (False, f"no answer within {PROBE_LIMIT_S:.0f} s")
            failed += not held
            print(f"{'held    ' if held else 'NOT HELD'}  {name:<52} {detail} ({time.monotonic() - start:.1f} s)", flush=True)
            probes.finish()
    finally:
        probes.finish()
        peer.close()
    print(f"{len(chosen) - failed} of {len(chosen)} probes held; node logs in {logs}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
