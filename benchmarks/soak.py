"""Soak: the live graph of bench_voter.py (eight `precomputed` technique nodes, the voter, the player
looping bags/corridor at 30 frames/s) for 10 minutes while nodes die: every 30 s a random technique
is killed (SIGKILL) and restarted 5 s later, and once, half-way, the voter is killed and restarted.

Prints whether every frame that had at least `min_voters` live techniques (and a running voter) was
decided, what each kill cost (frames right after it with no ballot at all, or undecided), and the
voter's and the techniques' resident memory and CPU over time: the RSS drift per minute of every
process over each stretch of at least a minute outside the minute after the voter's kill (flat: under
0.5 MiB/min), and the largest rise within 30 s anywhere (a step, such as the techniques' when the
voter's restart takes the CPU and images queue in their subscriptions). The samples are kept in the
log folder (resources.jsonl).

A technique is live from its start until it is killed, and again from its first ballot after its
restart; frames are timed by a monitor on the image topic, so the figures do not depend on the
voter's own counters.

    python benchmarks/soak.py [--duration 600] [--kill-every 30] [--down-s 5] [--seed 1]
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from vpr_technique_nodes.technique_interface import RELIABLE_IMAGE_DEPTH

from _graph import (BALLOTS_BAG, EIGHT, IMAGES_BAG, Processes, cpu_percent, first_image, frame_index, monitor_argv,
                    node_argv, played_frames, proc_stats, read_records, send_times, wait_for_voter)

# The graph's command lines: today's node parameters and topics, in one place.
TECHNIQUE_MODULE, VOTER_MODULE, PLAYER_MODULE = "vpr_technique_nodes.technique_node", "vpr_voter.node.voter_node", "vpr_voter.graph.player"
TECHNIQUE_PARAMS = {"technique": "precomputed", "matrix_path": BALLOTS_BAG, "cycle": True, "reference_set": "corridor/ref",
                    "top_k": 20, "image_qos": "reliable"}  # + label:=NAME per node
MIN_VOTERS = 4
VOTER_PARAMS = {"rule": "condorcet", "voters": EIGHT, "timeout": 0.5, "min_voters": MIN_VOTERS}
IMAGE_TOPIC, BALLOT_TOPIC, MATCH_TOPIC, DIAGNOSTICS_TOPIC = "/vpr/query/image", "/vpr/ballots", "/vpr/place_match", "/diagnostics"
MATCH_SETTLE_S = 2.0  # after the voter's first /diagnostics (it is active), for DDS to match its ballot subscription

FLAT_MIB_PER_MIN = 0.5
WARM_UP_S = 30.0  # a process's RSS drift is measured from this long after its start
# A technique's RSS grows in steps when images queue in its reliable subscription (a restart taking the
# CPU): Fast DDS keeps the payload pool it grew, up to the subscription's depth (a 300-frame burst leaves
# +17.6 MiB in a bare rclpy subscriber, not returned by malloc_trim). Memory within that bound is no leak.
IMAGE_BYTES = 160 * 120 * 3  # bags/corridor's frames, rgb8
POOL_MIB = RELIABLE_IMAGE_DEPTH * IMAGE_BYTES / 2**20
RECOVERY_S = 60.0  # after the voter's kill: a disruption, left out of the RSS drift (its step is printed)
STEP_S = 30.0  # the largest rise of RSS within this long is printed (a one-off step, e.g. at the voter's kill)
AFTER_KILL_S = 2.0  # a kill's frames: those sent in the AFTER_KILL_S seconds after it
IN_FLIGHT_S = 1.0  # frames sent this long before the voter's kill may die with it (pending, or not yet sent on)


@dataclass
class Event:
    name: str  # technique label, or "voter"
    killed: float  # time.time()
    restarted: float = float("nan")
    back: float = float("nan")  # first ballot (technique) or PlaceMatch (voter) after the restart


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="seconds of playing (default 10 minutes)")
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--kill-every", type=float, default=30.0, help="seconds between technique kills")
    parser.add_argument("--down-s", type=float, default=5.0, help="seconds a killed technique stays down")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--image-qos", choices=("reliable", "sensor_data"), default=TECHNIQUE_PARAMS["image_qos"],
                        help="the techniques' image subscription (default %(default)s, as bench_voter.py)")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "87"), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    folder = Path(tempfile.mkdtemp(prefix="soak."))
    graph = Processes(folder)

    def start_technique(name: str) -> None:
        params = dict(TECHNIQUE_PARAMS, label=name, image_qos=args.image_qos)
        graph.start(name, node_argv(TECHNIQUE_MODULE, params, {"__node": name.lower()}), env)

    def start_voter() -> None:
        graph.start("voter", node_argv(VOTER_MODULE, VOTER_PARAMS), env)

    events: list[Event] = []
    samples: list[tuple[float, str, int, float, float]] = []  # (time, name, pid, CPU s, RSS MiB)
    voter_at = args.duration / 2 + args.kill_every / 2
    try:
        for name in EIGHT:
            start_technique(name)
        start_voter()
        graph.start("monitor", monitor_argv(folder / "monitor.jsonl", images=IMAGE_TOPIC, ballots=BALLOT_TOPIC,
                                            matches=MATCH_TOPIC, diagnostics=DIAGNOSTICS_TOPIC), env)
        # The player waits for the image subscribers (the techniques, the monitor); the voter subscribes to
        # the ballots only once active: frames played before would be lost to it at start-up.
        wait_for_voter(folder / "monitor.jsonl", graph.procs["voter"])
        time.sleep(MATCH_SETTLE_S)
        player = graph.start("player", [sys.executable, "-m", PLAYER_MODULE, str(IMAGES_BAG), "--rate", str(args.rate), "--loop",
                                        "--duration", str(args.duration), "--wait-for", str(len(EIGHT) + 1)], env)
        start = first_image(folder / "monitor.jsonl", player)
        next_kill, next_sample, down = start + args.kill_every, start, {}
        while player.poll() is None:
            now = time.time()
            if now >= next_kill and now + args.down_s + 5.0 < start + args.duration:
                name = rng.choice([t for t in EIGHT if t not in down])
                graph.kill(name)
                events.append(Event(name, time.time()))
                down[name] = (events[-1], now + args.down_s)
                next_kill += args.kill_every
            for name, (event, due) in list(down.items()):
                if now >= due:
                    start_technique(name)
                    event.restarted = time.time()
                    del down[name]
            if voter_at and now >= start + voter_at:
                graph.kill("voter")
                events.append(Event("voter", time.time()))
                start_voter()
                events[-1].restarted = time.time()
                voter_at = 0
            if now >= next_sample:
                for name in [*EIGHT, "voter"]:
                    proc = graph.procs[name]
                    if proc.poll() is None:
                        try:
                            samples.append((now, name, proc.pid, *proc_stats(proc.pid)))
                        except (FileNotFoundError, ProcessLookupError):
                            pass
                next_sample += 1.0
            time.sleep(0.05)
        time.sleep(float(VOTER_PARAMS["timeout"]) + 3.0)
    except KeyboardInterrupt:
        print("soak: interrupted")
        return 130
    finally:
        graph.stop_all()
    (folder / "resources.jsonl").write_text("".join(
        json.dumps({"t": t - start, "name": name, "pid": pid, "cpu_s": cpu, "rss_mib": rss}) + "\n"
        for t, name, pid, cpu, rss in samples))
    report(args, folder, graph, events, samples, start)
    return 0


def report(args, folder: Path, graph: Processes, events: list[Event], samples, start: float) -> None:
    records = read_records(folder / "monitor.jsonl")
    played = played_frames(graph.log("player"))
    seen = sum(r["k"] == "image" for r in records)
    sent = send_times(records, played, args.rate)
    decided: dict[int, dict] = {}
    ballots: dict[int, set[str]] = {}
    for r in records:
        if r["k"] == "match":
            decided.setdefault(frame_index(r["s"]), r)
        elif r["k"] == "ballot":
            ballots.setdefault(frame_index(r["s"]), set()).add(r["n"])
    for event in events:  # back = first sign of life after the restart
        if event.name == "voter":
            event.back = min((r["t"] for r in records if r["k"] == "match" and r["t"] > event.restarted), default=float("inf"))
        else:
            event.back = min((r["t"] for r in records if r["k"] == "ballot" and r["n"] == event.name and r["t"] > event.restarted),
                             default=float("inf"))

    def dead(name: str, t: float, before: float = 0.0) -> bool:
        return any(e.name == name and e.killed - before <= t < e.back for e in events)

    frames = sorted(sent)
    voter_down = [f for f in frames if dead("voter", sent[f], IN_FLIGHT_S)]
    in_flight = [f for f in voter_down if not dead("voter", sent[f])]
    eligible = [f for f in frames if f not in voter_down and sum(not dead(t, sent[f]) for t in EIGHT) >= MIN_VOTERS]
    missed = [f for f in eligible if f not in decided]
    print(f"soak: {len(EIGHT)} precomputed techniques + voter (min_voters {MIN_VOTERS}, timeout {VOTER_PARAMS['timeout']} s) "
          f"at {args.rate:.0f} frames/s for {args.duration:.0f} s, image_qos {args.image_qos}, on {os.cpu_count()} cores; "
          "a random technique killed "
          f"(SIGKILL) every {args.kill_every:g} s and restarted {args.down_s:g} s later; the voter killed once and restarted")
    print(f"frames sent {played} (timed by the monitor: {seen}, the others by the player's schedule), "
          f"decided {sum(f in decided for f in frames)}")
    print("events (s from the first frame):")
    for e in events:
        after = [f for f in frames if e.killed <= sent[f] < e.killed + AFTER_KILL_S]
        if e.name == "voter":
            print(f"  {e.killed - start:6.1f}  voter killed, restarted at {e.restarted - start:.1f}, deciding again at "
                  f"{e.back - start:.1f}: {len(voter_down) - len(in_flight)} frames sent while it was down; of the "
                  f"{len(in_flight)} sent in the {IN_FLIGHT_S:g} s before the kill, {sum(f not in decided for f in in_flight)} "
                  "died with it undecided")
        else:
            print(f"  {e.killed - start:6.1f}  {e.name:<11} killed, restarted at {e.restarted - start:.1f}, ballots again at "
                  f"{e.back - start:.1f}; in the next {AFTER_KILL_S:g} s: {len(after)} frames, "
                  f"{sum(not ballots.get(f) for f in after)} with no ballot at all, {sum(f not in decided for f in after)} undecided")
    print(f"frames with >= {MIN_VOTERS} live techniques and a running voter (the voter's outage counted from "
          f"{IN_FLIGHT_S:g} s before its kill): {len(eligible)}; decided {len(eligible) - len(missed)}"
          f" -> every such frame decided: {'yes' if not missed else 'NO'}")
    if missed:
        print("  undecided: " + ", ".join(f"{sent[f] - start:.2f} s" for f in missed[:20]) + (" ..." if len(missed) > 20 else ""))
    voter_kills = [e.killed - start for e in events if e.name == "voter"]
    resources(samples, start, args.duration, [(t, t + RECOVERY_S) for t in voter_kills])
    print(f"logs: {folder}")


def resources(samples, start: float, duration: float, disruptions: list[tuple[float, float]] = ()) -> None:
    """RSS and CPU per interval; the RSS drift of every process over each stretch of at least a minute
    between `disruptions` (seconds from `start`: the voter's kill and its recovery), and the largest rise."""
    step = 60.0 if duration >= 300 else max(duration / 6, 5.0)
    by_pid: dict[int, list[tuple[float, float, float]]] = {}
    names: dict[int, str] = {}
    for t, name, pid, cpu, rss in samples:
        by_pid.setdefault(pid, []).append((t, cpu, rss))
        names[pid] = name
    print(f"resident memory (MiB) and CPU (% of one core) per {step:.0f} s:")
    print("    t (s)  voter RSS  voter CPU  techniques RSS median/max  techniques CPU mean")
    voter_cpu = []
    edge = 0.0
    while edge < duration:
        rows = {pid: [s for s in series if edge <= s[0] - start < edge + step] for pid, series in by_pid.items()}
        rows = {pid: r for pid, r in rows.items() if len(r) >= 2}
        voter = [r for pid, r in rows.items() if names[pid] == "voter"]
        techniques = [r for pid, r in rows.items() if names[pid] != "voter"]
        if voter or techniques:
            v_rss = voter[-1][-1][2] if voter else float("nan")
            v_cpu = statistics.fmean(cpu_percent(r) for r in voter) if voter else float("nan")
            voter_cpu.append(v_cpu)
            t_rss = [r[-1][2] for r in techniques]
            t_cpu = statistics.fmean(cpu_percent(r) for r in techniques) if techniques else float("nan")
            print(f"  {edge + step:7.0f}  {v_rss:9.1f}  {v_cpu:9.1f}  {statistics.median(t_rss) if t_rss else float('nan'):13.1f}"
                  f"/{max(t_rss, default=float('nan')):.1f}  {t_cpu:19.1f}")
        edge += step
    def stretches(series):
        """The series cut at the disruptions: the parts of at least a minute."""
        parts, part = [], []
        for x in series:
            if any(a <= x[0] - start < b for a, b in disruptions):
                parts, part = parts + [part], []
            else:
                part.append(x)
        return [q for q in parts + [part] if len(q) >= 2 and q[-1][0] - q[0][0] >= 60.0]

    for role in ("voter", "technique"):
        drifts, steps = [], []
        for pid, series in by_pid.items():
            if (names[pid] == "voter") != (role == "voter"):
                continue
            steady = [x for x in series if x[0] - series[0][0] >= WARM_UP_S]
            for part in stretches(steady):
                drifts.append((slope_per_minute(part), f"{names[pid]} (pid {pid}) {part[0][0] - start:.0f}-{part[-1][0] - start:.0f} s: "
                                                       f"{part[0][2]:.1f} -> {part[-1][2]:.1f} MiB"))
            for a, b in zip(steady, steady[int(STEP_S):]):
                steps.append((b[2] - a[2], f"{names[pid]} (pid {pid}) {a[2]:.1f} -> {b[2]:.1f} MiB at {a[0] - start:.0f}-{b[0] - start:.0f} s"))
        if not drifts:
            print(f"{role} RSS drift: no {role} process ran a minute past its start-up between disruptions (run longer)")
            continue
        worst, who = max(drifts, key=lambda v: abs(v[0]))
        print(f"{role} RSS drift: worst {worst:+.3f} MiB/min over {len(drifts)} stretch(es) of >= 1 min "
              f"-> {'flat' if abs(worst) < FLAT_MIB_PER_MIN else 'NOT flat'} (flat: under {FLAT_MIB_PER_MIN} MiB/min), {who}")
        print(f"{role} RSS largest rise within {STEP_S:.0f} s: {max(steps)[1] if steps else '-'}")
        if role == "technique":
            growth = [(max(x[2] for x in series) - series[min(int(WARM_UP_S), len(series) - 1)][2], names[pid])
                      for pid, series in by_pid.items() if names[pid] != "voter" and len(series) > WARM_UP_S]
            most, who = max(growth, default=(0.0, "-"))
            print(f"technique RSS growth past start-up: at most {most:+.1f} MiB ({who}); the bound of the reliable image "
                  f"subscription's payload pool, {RELIABLE_IMAGE_DEPTH} frames x {IMAGE_BYTES:,} bytes = {POOL_MIB:.1f} MiB: "
                  f"{'within' if most <= POOL_MIB + 2.0 else 'BEYOND'} it (+2 MiB)")
    if len(voter_cpu) >= 2:
        first, last = voter_cpu[0], voter_cpu[-1]
        flat = abs(last - first) <= max(2.0, 0.25 * statistics.fmean(voter_cpu))
        print(f"voter CPU: first interval {first:.1f}%, last {last:.1f}% -> {'flat' if flat else 'NOT flat'} "
              "(flat: within 2 points or 25% of the mean)")


def slope_per_minute(series: list[tuple[float, float, float]]) -> float:
    """Least-squares slope of RSS over time, in MiB per minute."""
    ts = [s[0] for s in series]
    rss = [s[2] for s in series]
    mean_t, mean_r = statistics.fmean(ts), statistics.fmean(rss)
    var = sum((t - mean_t) ** 2 for t in ts)
    return 60.0 * sum((t - mean_t) * (r - mean_r) for t, r in zip(ts, rss)) / var if var else 0.0


def interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, interrupt)  # stop the graph as on Ctrl-C
    sys.exit(main())
