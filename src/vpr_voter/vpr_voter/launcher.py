"""`vpr-launch CONFIG.yaml`: start the graph a config describes (vpr_voter.graph) as separate processes.

With the default player (vpr-play) it starts the player once the voter takes ballots (its map read,
its rules compiled) and every technique's ballot writer has matched a reader (its /diagnostics'
`ballot_subscribers`), the player waits until every technique subscribes to the image topic and plays
the bag, then vpr-launch waits `drain` seconds for the last decisions and stops every process with
SIGINT (SIGKILL after `stop_timeout`). With `--player ros2bag` it starts the techniques (on the bag's
compressed queries) and the voter, prints the `ros2 bag play` command that feeds them, and runs until
Ctrl-C. Ctrl-C stops everything the same way; a node that fails stops the graph.

    vpr-launch src/vpr_voter/launch/corridor.yaml
    vpr-launch src/vpr_voter/launch/corridor.yaml --namespace /robot1 --record robot1.jsonl

Config keys: see vpr_voter/graph.py (and launch/corridor.yaml).
"""
from __future__ import annotations

import argparse
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from vpr_voter.graph import PLAYERS, Graph, GraphError, NodeSpec, build, load_config, with_overrides


def parameter_text(value: Any) -> str:
    """`value` as the text of `-p name:=TEXT`, which ROS reads as YAML (strings YAML would read as
    something else are quoted)."""
    import yaml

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


def wait_for_subscription(node: NodeSpec, topic: str, timeout: float, alive: Callable[[], bool]) -> bool:
    """Whether `node` subscribed to `topic` within `timeout` seconds (while `alive()`), asked of the ROS graph."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)  # keep vpr-launch's Ctrl-C
    probe = rclpy.create_node("vpr_launch", context=context, start_parameter_services=False)
    wanted = (node.name, node.namespace or "/")
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and alive():
            # the graph as discovery knows it: no spinning needed
            if any((i.node_name, i.node_namespace) == wanted for i in probe.get_subscriptions_info_by_topic(topic)):
                return True
            time.sleep(0.1)
        return False
    finally:
        probe.destroy_node()
        context.try_shutdown()


def unmatched_techniques(techniques: Sequence[NodeSpec], timeout: float, alive: Callable[[], bool]) -> list[str]:
    """The techniques whose ballot writer has matched no reader (the voter) within `timeout` seconds
    (while `alive()`), as each reports it on /diagnostics (`ballot_subscribers`); [] once all have. A
    writer sends nothing to a reader it has not matched yet, and a reader seen in the graph may not be
    matched: frames played before would reach the voter without those techniques' ballots."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    waiting = {t.full_name for t in techniques}

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            node, _, technique = status.name.partition(": technique ")
            values = {v.key: v.value for v in status.values}
            if technique and values.get("ballot_subscribers", "0").isdigit() and int(values["ballot_subscribers"]) >= 1:
                waiting.discard(node)

    context = rclpy.Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)  # keep vpr-launch's Ctrl-C
    probe = rclpy.create_node("vpr_launch_diagnostics", context=context, start_parameter_services=False)
    probe.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + timeout
        while waiting and time.monotonic() < deadline and alive():
            executor.spin_once(timeout_sec=0.1)
        return sorted(waiting)
    finally:
        executor.shutdown()
        probe.destroy_node()
        context.try_shutdown()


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
    nodes = [*graph.techniques, graph.voter]
    children: list[subprocess.Popen] = []
    interrupted = False

    def on_signal(signum, frame):  # noqa: ARG001
        nonlocal interrupted
        interrupted = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    player = None
    try:
        for node in nodes:
            children.append(subprocess.Popen(command(node), start_new_session=True))
            print(f"vpr-launch: started {node.full_name} (pid {children[-1].pid})", flush=True)
        if graph.player is not None:
            alive = lambda: not interrupted and all(c.poll() is None for c in children)  # noqa: E731
            if not wait_for_subscription(graph.voter, graph.ballot_topic, graph.start_timeout, alive) and alive():
                print(f"vpr-launch: {graph.voter.full_name} has not subscribed to {graph.ballot_topic} after "
                      f"{graph.start_timeout:g} s; playing anyway", file=sys.stderr, flush=True)
            elif alive():
                unmatched = unmatched_techniques(graph.techniques, graph.start_timeout, alive)
                if unmatched and alive():
                    print(f"vpr-launch: the ballots of {', '.join(unmatched)} reach no reader after "
                          f"{graph.start_timeout:g} s; playing anyway", file=sys.stderr, flush=True)
            if alive():
                player = subprocess.Popen(command(graph.player), start_new_session=True)
                children.append(player)
        else:
            print(f"vpr-launch: play the queries with: {shlex.join(graph.ros2_bag_play)}", flush=True)
        while not interrupted and (player is None or player.poll() is None):
            stopped = [f"{node.full_name} (exit code {c.returncode})"
                       for node, c in zip(nodes, children) if c.poll() is not None]
            if stopped:
                print(f"vpr-launch: {', '.join(stopped)} stopped; stopping the graph", file=sys.stderr)
                return 1
            time.sleep(0.1)
        if not interrupted:
            deadline = time.monotonic() + graph.drain
            while time.monotonic() < deadline and not interrupted:
                time.sleep(0.1)
    finally:
        stop(children, graph.stop_timeout)
        print("vpr-launch: stopped every process", flush=True)
    return 0 if interrupted or (player is not None and player.returncode == 0) else 1


if __name__ == "__main__":
    sys.exit(main())
