"""`vpr-launch CONFIG.yaml`: start the player, the technique nodes and the voter as separate processes.

It waits until every technique subscribes to the image topic, plays the bag, waits `drain` seconds
for the last decisions, then stops every process with SIGINT (SIGKILL after `stop_timeout`). Ctrl-C
stops everything the same way. The config (see launch/corridor.yaml):

    bag: bags/corridor          # the dataset bag to play
    rate: 10                    # frames per second
    techniques:                 # one node each: its ROS parameters
      - {technique: hog, reference: bags/corridor}
      - {technique: precomputed, name: NetVLAD, matrix_path: ...}
    voter: {rule: condorcet, timeout: 1.0}
    drain: 3.0
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def ros_args(name: str, parameters: dict[str, Any]) -> list[str]:
    args = ["--ros-args", "-r", f"__node:={name}"]
    for key, value in parameters.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            text = "[" + ",".join(str(v) for v in value) + "]"
        else:
            text = str(value)
        args += ["-p", f"{key}:={text}"]
    return args


def node_name(parameters: dict[str, Any], used: set[str]) -> str:
    base = str(parameters.get("name") or parameters.get("label") or parameters.get("technique", "technique")).lower().replace("-", "_")
    name, n = base, 1
    while name in used:
        n += 1
        name = f"{base}_{n}"
    used.add(name)
    return name


def commands(config: dict[str, Any], base: Path) -> tuple[list[tuple[str, list[str]]], list[str]]:
    """The technique and voter commands, and the player's."""
    python = sys.executable
    used: set[str] = set()
    procs = []
    for parameters in config.get("techniques", []):
        parameters = {k: resolve(v, base) for k, v in parameters.items()}
        name = node_name(parameters, used)
        procs.append((name, [python, "-m", "vpr_technique_nodes.technique_node", *ros_args(name, parameters)]))
    voter = {k: resolve(v, base) for k, v in (config.get("voter") or {}).items()}
    procs.append(("voter", [python, "-m", "vpr_voter.voter_node", *ros_args("voter", voter)]))
    bag = resolve(config["bag"], base)
    player = [python, "-m", "vpr_voter.player", str(bag), "--rate", str(config.get("rate", 10)),
              "--wait-for", str(len(config.get("techniques", [])))]
    return procs, player


def resolve(value: Any, base: Path) -> Any:
    """Relative paths in the config are relative to the working directory, else to the config file."""
    if isinstance(value, str) and ("/" in value) and not os.path.isabs(value) and not Path(value).exists():
        candidate = base / value
        if candidate.exists():
            return str(candidate)
    return value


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


def main(argv: list[str] | None = None) -> int:
    import yaml

    parser = argparse.ArgumentParser(prog="vpr-launch", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("config", type=Path)
    parser.add_argument("--set-rule", default="", help="override the voter's rule")
    parser.add_argument("--record", default="", help="voter: append decisions to this JSON-lines file")
    args = parser.parse_args(argv)
    config = yaml.safe_load(args.config.read_text())
    if args.set_rule:
        config.setdefault("voter", {})["rule"] = args.set_rule
    if args.record:
        config.setdefault("voter", {})["record"] = args.record
    procs, player_cmd = commands(config, args.config.parent)
    children: list[subprocess.Popen] = []
    interrupted = False

    def on_signal(signum, frame):  # noqa: ARG001
        nonlocal interrupted
        interrupted = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        for name, cmd in procs:
            children.append(subprocess.Popen(cmd, start_new_session=True))
            print(f"vpr-launch: started {name} (pid {children[-1].pid})", flush=True)
        player = subprocess.Popen(player_cmd, start_new_session=True)
        children.append(player)
        while player.poll() is None and not interrupted:
            if any(c.poll() not in (None, 0) for c in children[:-1]):
                failed = [n for (n, _), c in zip(procs, children) if c.poll() not in (None, 0)]
                print(f"vpr-launch: {', '.join(failed)} stopped with an error; stopping the graph", file=sys.stderr)
                stop(children, float(config.get("stop_timeout", 10)))
                return 1
            time.sleep(0.1)
        if not interrupted:
            deadline = time.monotonic() + float(config.get("drain", 3.0))
            while time.monotonic() < deadline and not interrupted:
                time.sleep(0.1)
    finally:
        stop(children, float(config.get("stop_timeout", 10)))
    print("vpr-launch: stopped every process", flush=True)
    return 0 if player.returncode == 0 or interrupted else 1


if __name__ == "__main__":
    sys.exit(main())
