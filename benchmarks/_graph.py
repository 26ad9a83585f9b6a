"""Shared pieces of the live-graph benchmarks (bench_voter, bench_network, soak): the eight
`precomputed` techniques of bags/corridor_ballots, process start/stop, /proc statistics, and a
monitor process that records what reaches one host as JSON lines.

The graph's command lines are built by each benchmark from its own parameter table (at the top of
the script), so a change of node parameters is made in one place per benchmark.

Run as a script, this module is the monitor:

    python benchmarks/_graph.py monitor OUT.jsonl [--images TOPIC] [--ballots TOPIC] [--matches TOPIC] [--diagnostics TOPIC]

Each line of OUT.jsonl is one message as it arrived, with `t` = time.time() at arrival:
{"k": "image", "s": stamp_ns}, {"k": "ballot", "s", "n": technique, "ids": len(ids)},
{"k": "match", "s", "voters", "missing", "latency": decision_latency}, {"k": "diag", "status": {name: {key: value}}}.
It stops on SIGINT or SIGTERM.
"""
from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Iterable, Sequence

from vpr_msgs_py.diagnostics import BALLOT_READERS, parse_status_name

REPO = Path(__file__).resolve().parent.parent
IMAGES_BAG = REPO / "bags" / "corridor"
BALLOTS_BAG = REPO / "bags" / "corridor_ballots"
EIGHT = ["AMOSNet", "HOG", "AlexNet_VPR", "HybridNet", "NetVLAD", "RegionVLAD", "CoHOG", "CALC"]
QUERY_START_NS = 1_600_000_000 * 1_000_000_000  # vpr_msgs_py.dataset: query i is stamped start + i * period
QUERY_PERIOD_NS = 100_000_000


def ros_args(params: dict[str, Any], remaps: dict[str, str] | None = None, log_level: str = "warn") -> list[str]:
    """`--ros-args -r a:=b -p k:=v ... --log-level L`; lists as [a,b], booleans as true/false."""
    out = ["--ros-args"]
    for key, value in (remaps or {}).items():
        out += ["-r", f"{key}:={value}"]
    for key, value in params.items():
        if isinstance(value, (list, tuple)):
            text = "[" + ",".join(map(str, value)) + "]"
        elif isinstance(value, bool):
            text = str(value).lower()
        else:
            text = str(value)
        out += ["-p", f"{key}:={text}"]
    return out + ["--log-level", log_level]


def frame_index(stamp_ns: int) -> int:
    """The play order of a frame of a looping `vpr-play` of an imported bag (each pass continues the grid)."""
    return (int(stamp_ns) - QUERY_START_NS) // QUERY_PERIOD_NS


def proc_stats(pid: int) -> tuple[float, float]:
    """(CPU seconds, resident MiB) of a process from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    cpu = (int(fields[11]) + int(fields[12])) / ticks
    rss = int(fields[21]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    return cpu, rss


def cpu_percent(samples: Sequence[tuple[float, float, float]]) -> float:
    """Mean CPU (% of one core) over (time, CPU seconds, RSS) samples of one process."""
    if len(samples) < 2:
        return float("nan")
    return 100 * (samples[-1][1] - samples[0][1]) / max(samples[-1][0] - samples[0][0], 1e-9)


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (nearest rank) of `values`; NaN when empty."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * len(ordered) + 0.5) - 1))]


@dataclass
class Processes:
    """Child processes by name, each logging to LOGS/NAME.log; all stopped by `stop_all` (SIGINT, then SIGKILL)."""

    logs: Path
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    _files: list[IO[str]] = field(default_factory=list)

    def start(self, name: str, argv: Sequence[str], env: dict[str, str], prefix: Sequence[str] = ()) -> subprocess.Popen:
        """Start `prefix + argv` (prefix e.g. `ip netns exec NS`), replacing a stopped process of that name."""
        log = open(self.logs / f"{name}.log", "a")
        self._files.append(log)
        proc = subprocess.Popen([*prefix, *argv], env=env, stdout=log, stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(sig)
            proc.wait()

    def stop(self, name: str, wait: float = 10.0) -> None:
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(wait)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def stop_all(self) -> None:
        for name in list(self.procs):
            if self.procs[name].poll() is None:
                self.procs[name].send_signal(signal.SIGINT)
        for name in list(self.procs):
            self.stop(name)
        for log in self._files:
            log.close()

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")


def node_argv(module: str, params: dict[str, Any], remaps: dict[str, str] | None = None) -> list[str]:
    """`python -m MODULE --ros-args ...` with this interpreter."""
    return [sys.executable, "-m", module, *ros_args(params, remaps)]


def monitor_argv(out: Path, **topics: str) -> list[str]:
    """The monitor (this file run as a script) recording `topics` (images=..., ballots=..., matches=..., diagnostics=...)."""
    argv = [sys.executable, str(Path(__file__).resolve()), "monitor", str(out)]
    for kind, topic in topics.items():
        argv += [f"--{kind}", topic]
    return argv


def send_times(records: Iterable[dict[str, Any]], played: int, rate: float) -> dict[int, float]:
    """time.time() at which each of the `played` frames was published: as the monitor saw it on the
    player's host, or, for a frame the monitor missed, from the player's schedule (one frame every
    1/rate s from the first)."""
    seen = {frame_index(r["s"]): r["t"] for r in records if r["k"] == "image"}
    if not seen:
        return {}
    first = min(seen)
    t0 = seen[first] - first / rate
    return {f: seen.get(f, t0 + f / rate) for f in range(max(played, max(seen) + 1))}


def first_image(path: Path, player: subprocess.Popen, limit_s: float = 180.0) -> float:
    """time.time() of the first frame the monitor writing `path` saw published (waits for it)."""
    deadline = time.time() + limit_s
    while time.time() < deadline and player.poll() is None:
        images = [r for r in read_records(path) if r["k"] == "image"]
        if images:
            return images[0]["t"]
        time.sleep(0.2)
    if player.poll() is not None:
        raise RuntimeError(f"the player exited with status {player.returncode} before publishing a frame (logs in "
                           f"{path.parent}; run from the project's .venv, e.g. `.venv/bin/python benchmarks/...`)")
    raise RuntimeError(f"no frame was published within {limit_s:.0f} s (logs in {path.parent})")


def wait_for_voter(path: Path, voter: subprocess.Popen, limit_s: float = 180.0) -> None:
    """Wait until the monitor writing `path` (with --diagnostics) saw the voter's decisions status: the
    voter is configured and active (its diagnostics start at configure, autostart activates it next)."""
    deadline = time.time() + limit_s
    while time.time() < deadline and voter.poll() is None:
        if any(r["k"] == "diag" and any("decided" in values for values in r["status"].values()) for r in read_records(path)):
            return
        time.sleep(0.2)
    raise RuntimeError(f"the voter {'exited' if voter.poll() is not None else 'published no diagnostics'} "
                       f"(logs in {path.parent})")


def wait_for_ballot_readers(path: Path, techniques: int, voter: subprocess.Popen, limit_s: float = 60.0) -> None:
    """Wait until the monitor writing `path` saw `techniques` technique statuses each with a matched
    ballot reader (`ballot_subscribers` >= 1: the voter's subscription, and the monitor's when it
    records ballots), so that no ballot of the first frames is published to no one."""
    deadline = time.time() + limit_s
    while time.time() < deadline and voter.poll() is None:
        latest = diagnostic_values(read_records(path))
        if sum(int(v.get(BALLOT_READERS, 0)) >= 1 for v in latest.values() if "answered" in v) >= techniques:
            return
        time.sleep(0.2)
    raise RuntimeError(f"the techniques' ballots had no reader within {limit_s:.0f} s (logs in {path.parent})")


def played_frames(player_log: str) -> int:
    """Frames the player reports having published ("played N frames"), 0 when it did not say."""
    return int(player_log.split("played ")[1].split()[0]) if "played " in player_log else 0


def read_records(path: Path) -> list[dict[str, Any]]:
    """The monitor's records (a last, half-written line is skipped)."""
    records = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                records.append(json.loads(line))
            except ValueError:
                pass
    return records


def diagnostic_values(records: Iterable[dict[str, Any]]) -> dict[str, dict[str, str]]:
    """The last /diagnostics values per status name."""
    latest: dict[str, dict[str, str]] = {}
    for record in records:
        if record["k"] == "diag":
            latest.update(record["status"])
    return latest


def voter_counters(diagnostics: dict[str, dict[str, str]]) -> dict[str, str]:
    """The voter's own status (the one reporting `decided`), whatever its name."""
    return next((values for values in diagnostics.values() if "decided" in values), {})


def status_of(diagnostics: dict[str, dict[str, str]], kind: str, subject: str = "") -> dict[str, str]:
    """The values of a status of this kind and subject (`vpr_msgs_py.diagnostics`, e.g. BALLOTS_OF "hog"),
    {} when none."""
    return next((values for name, values in diagnostics.items()
                 if (parsed := parse_status_name(name)) and (parsed.kind, parsed.subject) == (kind, subject)), {})


def monitor(argv: list[str]) -> int:
    import argparse

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    parser = argparse.ArgumentParser(prog="_graph.py monitor")
    parser.add_argument("out", type=Path)
    for kind in ("images", "ballots", "matches", "diagnostics"):
        parser.add_argument(f"--{kind}", default="")
    args = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node(f"bench_monitor_{os.getpid()}")
    out = open(args.out, "a", buffering=1)

    def write(kind: str, **values: Any) -> None:
        out.write(json.dumps({"k": kind, "t": time.time(), **values}) + "\n")

    def stamp(msg) -> int:
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    if args.images:
        from sensor_msgs.msg import Image

        def on_image(raw: bytes) -> None:  # raw CDR: after the 4-byte encapsulation, header.stamp's sec and nanosec
            sec, nanosec = struct.unpack_from("<iI", raw, 4)
            write("image", s=sec * 1_000_000_000 + nanosec)

        node.create_subscription(Image, args.images, on_image, reliable, raw=True)  # not deserialised: cheap
    if args.ballots:
        from vpr_msgs.msg import Ballot

        node.create_subscription(Ballot, args.ballots, lambda m: write("ballot", s=stamp(m), n=m.technique, ids=len(m.ids)), reliable)
    if args.matches:
        from vpr_msgs.msg import PlaceMatch

        node.create_subscription(PlaceMatch, args.matches, lambda m: write(
            "match", s=stamp(m), voters=list(m.voters), missing=list(m.missing), latency=float(m.decision_latency)), reliable)
    if args.diagnostics:
        from diagnostic_msgs.msg import DiagnosticArray

        node.create_subscription(DiagnosticArray, args.diagnostics, lambda m: write(
            "diag", status={s.name: {v.key: v.value for v in s.values} for s in m.status}), 10)
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    while not stopping:
        rclpy.spin_once(node, timeout_sec=0.1)
    out.close()
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] != ["monitor"]:
        sys.exit(__doc__)
    sys.exit(monitor(sys.argv[2:]))
