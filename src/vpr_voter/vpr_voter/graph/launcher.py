"""`vpr-launch CONFIG.yaml`: start the graph a config describes (vpr_voter.graph.config) as separate processes.

Every value of the config and of the options is checked against the nodes' parameter tables before
any process starts (one line, exit code 2). With the default player (vpr-play) it starts the player
once every node is ready (`Readiness`: its lifecycle state active, and a technique's ballot writer
matched to a reader), saying what it waits for (a voter compiling its rules is `configuring`); a node
that exits meanwhile ends the wait at once, with its last FATAL line, and stops the graph, as does a
graph not ready after `start_timeout` seconds (a safety net). The player waits for its readers too and
plays the bag; then vpr-launch waits `drain` seconds for the last decisions and stops every process with
SIGINT (SIGKILL after `stop_timeout`). With `--player ros2bag` it starts the techniques (on the bag's
compressed queries) and the voter, prints the `ros2 bag play` command that feeds them, and runs until
Ctrl-C. Ctrl-C stops everything the same way; a node that fails stops the graph.

    vpr-launch src/vpr_voter/launch/corridor.yaml
    vpr-launch src/vpr_voter/launch/corridor.yaml --namespace /robot1 --record robot1.jsonl

Config keys: see vpr_voter/graph/config.py (and launch/corridor.yaml).
"""
from __future__ import annotations

import argparse
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import yaml

from vpr_msgs_py.diagnostics import ballot_readers
from vpr_voter.graph.config import PLAYERS, Graph, GraphError, NodeSpec, build, load_config, with_overrides


def parameter_text(value: Any) -> str:
    """`value` as the text of `-p name:=TEXT`, which ROS reads as YAML (strings YAML would read as
    something else are quoted)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(parameter_text(v) for v in value) + "]"
    text = str(value)
    try:
        plain = text != "" and not any(c in text for c in ",[]{}#") and yaml.safe_load(text) == text
    except yaml.YAMLError:
        plain = False
    return text if plain else "'" + text.replace("'", "''") + "'"


def ros_args(node: NodeSpec) -> list[str]:
    """The --ros-args that give a process the node's name, namespace, remappings and parameters."""
    args = ["--ros-args", "-r", f"__node:={node.name}"]
    if node.namespace:
        args += ["-r", f"__ns:={node.namespace}"]
    for source, target in node.remappings:
        args += ["-r", f"{source}:={target}"]
    for key, value in node.parameters.items():
        args += ["-p", f"{key}:={parameter_text(value)}"]
    return args


def command(node: NodeSpec, python: str = sys.executable) -> list[str]:
    """The process that runs `node` without ros2 (what `ros2 run` would start, by module)."""
    return [python, "-m", node.module, *node.arguments, *ros_args(node)]


def stop(processes: list[subprocess.Popen], timeout: float) -> None:
    for p in processes:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for p in processes:
        try:
            p.wait(max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class Child:
    """A node's process, its stderr passed through to vpr-launch's while the last FATAL or ERROR line is
    kept: the reason given when it exits."""

    def __init__(self, node: NodeSpec) -> None:
        self.node = node
        self.process = subprocess.Popen(command(node), start_new_session=True, stderr=subprocess.PIPE, text=True,
                                        errors="replace")
        self.reason = ""
        self.thread = threading.Thread(target=self._forward, daemon=True)
        self.thread.start()

    def _forward(self) -> None:
        for line in self.process.stderr:
            sys.stderr.write(line)
            sys.stderr.flush()
            if line.startswith(("[FATAL]", "[ERROR]")) or "Traceback" in line:
                self.reason = line.strip()

    def exited(self) -> str:
        """'' while running, else "NODE exited (exit code N): its last FATAL line"."""
        code = self.process.poll()
        if code is None:
            return ""
        self.thread.join(2.0)  # its last lines
        return f"{self.node.full_name} exited (exit code {code})" + (f": {self.reason}" if self.reason else "")


CONFIGURING = "configuring (reading its map; a voter also compiles its rules, minutes on a cold cache)"


class Readiness:
    """Which nodes are not ready yet, asked of the nodes themselves: a node is ready when its lifecycle
    state (`NODE/get_state`) is active and, for a technique, its ballot writer has matched a reader (its
    /diagnostics `ballot_subscribers`): a writer sends nothing to a reader it has not matched yet, so
    frames played before would reach the voter without that technique's ballots. A node with autostart
    answers get_state only once configured and active; until then it is `configuring`."""

    def __init__(self, nodes: Sequence[NodeSpec], techniques: Sequence[NodeSpec]) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from lifecycle_msgs.srv import GetState
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)  # keep Ctrl-C
        self.probe = rclpy.create_node("vpr_launch", context=self.context, start_parameter_services=False)
        self.clients = {n.full_name: self.probe.create_client(GetState, f"{n.full_name}/get_state") for n in nodes}
        self.request = GetState.Request()
        self.futures: dict[str, Any] = {}
        self.states: dict[str, str] = {}  # node -> its last answered lifecycle state
        self.techniques = {t.full_name for t in techniques}
        self.ballot_readers: dict[str, int] = {}
        self.probe.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.probe)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            readers = ballot_readers(status.name, {v.key: v.value for v in status.values})
            if readers is not None:
                self.ballot_readers[readers[0]] = readers[1]

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def waiting(self) -> dict[str, str]:
        """node -> what it is doing, for every node not ready yet ({} once all are)."""
        out = {}
        for name, client in self.clients.items():
            future = self.futures.get(name)
            if future is not None and future.done():
                result = future.result()
                self.states[name] = result.current_state.label if result is not None else ""
                del self.futures[name]
            state = self.states.get(name, "")
            if state != "active" and name not in self.futures and client.service_is_ready():
                self.futures[name] = client.call_async(self.request)  # answered once the node spins
            if state == "active":
                if name in self.techniques and self.ballot_readers.get(name, 0) < 1:
                    out[name] = "active; its ballots reach no reader yet (the voter)"
            elif state:
                out[name] = f"{state} (a lifecycle manager must configure and activate it)"
            else:
                out[name] = CONFIGURING if client.service_is_ready() else "starting"
        return out

    def close(self) -> None:
        self.executor.shutdown()
        self.probe.destroy_node()
        self.context.try_shutdown()


def wait_until_ready(graph: Graph, children: Sequence[Child], interrupted: Callable[[], bool],
                     say: Callable[[str], None], remind_s: float = 30.0) -> str:
    """Wait until every node of the graph is ready (`Readiness`), saying what it waits for whenever that
    changes (and every `remind_s` seconds). '' when ready; else why not: a node that exited (with its
    reason, at once), Ctrl-C, or the nodes still not ready after `graph.start_timeout` seconds."""
    readiness = Readiness([*graph.techniques, graph.voter], graph.techniques)
    started = time.monotonic()
    said, said_at = None, started
    try:
        while True:
            stopped = [reason for c in children if (reason := c.exited())]
            if stopped:
                return "; ".join(stopped)
            if interrupted():
                return "interrupted"
            waiting = readiness.waiting()
            if not waiting:
                return ""
            now = time.monotonic()
            if now - started >= graph.start_timeout:
                return (f"not ready after {graph.start_timeout:g} s (start_timeout): "
                        + "; ".join(f"{n} {what}" for n, what in waiting.items()))
            if waiting != said or now - said_at >= remind_s:
                say(f"waiting for {'; '.join(f'{n} {what}' for n, what in waiting.items())} "
                    f"({now - started:.0f} s)")
                said, said_at = waiting, now
            readiness.spin(0.1)
    finally:
        readiness.close()


def graph_from_args(argv: list[str] | None) -> Graph:
    parser = argparse.ArgumentParser(prog="vpr-launch", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("config", type=Path)
    parser.add_argument("--namespace", default=None, help="namespace of every node, e.g. /robot1 (default: the config's)")
    parser.add_argument("--player", choices=PLAYERS, default="",
                        help="vpr-play (default) or ros2bag: no player node, the techniques take the bag's compressed "
                             "queries from `ros2 bag play`")
    parser.add_argument("--set-rule", default="", help="override the voter's rule")
    parser.add_argument("--record", default="", help="voter: append decisions to this JSON-lines file")
    args = parser.parse_args(argv)
    config = with_overrides(load_config(args.config), namespace=args.namespace, player=args.player,
                            rule=args.set_rule, record=args.record)
    return build(config, base=args.config.parent)


def main(argv: list[str] | None = None) -> int:
    try:
        graph = graph_from_args(argv)
    except GraphError as error:
        print(f"vpr-launch: {error}", file=sys.stderr)
        return 2
    children: list[Child] = []
    interrupted = False

    def on_signal(signum, frame):  # noqa: ARG001
        nonlocal interrupted
        interrupted = True

    def say(text: str) -> None:
        print(f"vpr-launch: {text}", file=sys.stderr, flush=True)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    player = None
    try:
        for node in [*graph.techniques, graph.voter]:
            children.append(Child(node))
            print(f"vpr-launch: started {node.full_name} (pid {children[-1].process.pid})", flush=True)
        if graph.player is not None:
            problem = wait_until_ready(graph, children, lambda: interrupted, say)
            if problem == "interrupted":
                return 0
            if problem:
                say(f"{problem}; stopping the graph")
                return 1
            say("every node is ready; playing")
            player = subprocess.Popen(command(graph.player), start_new_session=True)
        else:
            print(f"vpr-launch: play the queries with: {shlex.join(graph.ros2_bag_play)}", flush=True)
        while not interrupted and (player is None or player.poll() is None):
            stopped = [reason for c in children if (reason := c.exited())]
            if stopped:
                say(f"{'; '.join(stopped)}; stopping the graph")
                return 1
            time.sleep(0.1)
        if not interrupted:
            deadline = time.monotonic() + graph.drain
            while time.monotonic() < deadline and not interrupted:
                time.sleep(0.1)
    finally:
        stop([c.process for c in children] + ([player] if player is not None else []), graph.stop_timeout)
        print("vpr-launch: stopped every process", flush=True)
    return 0 if interrupted or (player is not None and player.returncode == 0) else 1


if __name__ == "__main__":
    sys.exit(main())
