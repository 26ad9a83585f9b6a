"""The voter under load: eight `precomputed` technique nodes replaying the paper's eight techniques
(bags/corridor_ballots) at 30 frames/s for 60 s, all as separate processes on this machine; the nodes
subscribe to the (reliable) player with image_qos:=reliable, as the launch files do.

Prints: frames played, ballots expected and received by the voter (lost = the difference), PlaceMatches,
decision latency from the arrival of a frame's first ballot to the PlaceMatch publish (p50, p99, max,
measured inside the voter), and the voter's CPU and resident memory (first and last 10 s of the run).
With --sequence path|hmm the voter runs the sequence stage too (over the ballots' K = 20 ids,
--sequence-length L, default 20), and the run prints the time the stage added to each frame (p50,
p99, max, measured inside the voter; issue 13's target: < 1 ms at K = 20, L = 20).

    python benchmarks/bench_voter.py [--rate 30] [--duration 60] [--sequence path --sequence-length 20]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from vpr_msgs_py.diagnostics import BALLOTS_OF

from _graph import (BALLOTS_BAG, EIGHT, IMAGES_BAG, Processes, cpu_percent, diagnostic_values, monitor_argv, node_argv,
                    played_frames, proc_stats, read_records, status_of, voter_counters, wait_for_ballot_readers,
                    wait_for_voter)

# The graph's command lines: today's node parameters and topics, in one place.
TECHNIQUE_MODULE, VOTER_MODULE, PLAYER_MODULE = "vpr_technique_nodes.technique_node", "vpr_voter.node.voter_node", "vpr_voter.graph.player"
TECHNIQUE_PARAMS = {"technique": "precomputed", "matrix_path": BALLOTS_BAG, "cycle": True, "reference_set": "corridor/ref",
                    "top_k": 20, "image_qos": "reliable"}  # + label:=NAME per node
VOTER_PARAMS = {"rule": "condorcet", "voters": EIGHT, "timeout": 0.5}
MATCH_TOPIC, DIAGNOSTICS_TOPIC = "/vpr/place_match", "/diagnostics"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--sequence", choices=("none", "path", "hmm"), default="none")
    parser.add_argument("--sequence-length", type=int, default=20)
    args = parser.parse_args()
    voter_params = dict(VOTER_PARAMS, sequence=args.sequence, sequence_length=args.sequence_length)
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "88"), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    logs = Path(tempfile.mkdtemp(prefix="bench_voter."))
    graph = Processes(logs)
    samples = []
    try:
        for name in EIGHT:
            graph.start(name, node_argv(TECHNIQUE_MODULE, dict(TECHNIQUE_PARAMS, label=name), {"__node": name.lower()}), env)
        voter = graph.start("voter", node_argv(VOTER_MODULE, voter_params), env)
        graph.start("monitor", monitor_argv(logs / "monitor.jsonl", matches=MATCH_TOPIC, diagnostics=DIAGNOSTICS_TOPIC), env)
        # The player waits for the image subscribers (the techniques) only: frames played before the voter
        # reads the techniques' ballots would be lost to it at start-up, and counted as lost here.
        wait_for_voter(logs / "monitor.jsonl", voter)
        wait_for_ballot_readers(logs / "monitor.jsonl", len(EIGHT), voter)
        player = graph.start("player", [sys.executable, "-m", PLAYER_MODULE, str(IMAGES_BAG), "--rate", str(args.rate),
                                        "--loop", "--duration", str(args.duration), "--wait-for", "8"], env)
        while player.poll() is None:
            samples.append((time.monotonic(), *proc_stats(voter.pid)))
            time.sleep(1.0)
        played = played_frames(graph.log("player"))
        time.sleep(3.0)
        samples.append((time.monotonic(), *proc_stats(voter.pid)))
    finally:
        graph.stop_all()
    records = read_records(logs / "monitor.jsonl")
    stats = diagnostic_values(records)
    matches = sum(r["k"] == "match" for r in records)
    received = sum(int(status_of(stats, BALLOTS_OF, t).get("received", 0)) for t in EIGHT)
    first = [s for s in samples if s[0] - samples[0][0] <= 10]
    last = [s for s in samples if samples[-1][0] - s[0] <= 10]
    v = voter_counters(stats)
    print(f"8 precomputed voters at {args.rate:.0f} frames/s for {args.duration:.0f} s (processes on {os.cpu_count()} cores)")
    print(f"frames played            {played}")
    print(f"ballots expected         {8 * played}")
    print(f"ballots received (voter) {received}   lost: {8 * played - received}")
    print(f"PlaceMatch published     {matches}   decided {v.get('decided')}   dropped {v.get('dropped')}")
    print(f"decision latency (first ballot -> publish): p50 {v.get('latency_p50_ms')} ms, p99 {v.get('latency_p99_ms')} ms, "
          f"max {v.get('latency_max_ms')} ms over {v.get('latency_samples')} complete frames")
    if args.sequence != "none":
        print(f"sequence stage {args.sequence} (K = {TECHNIQUE_PARAMS['top_k']}"
              f"{f', L = {args.sequence_length}' if args.sequence == 'path' else ''}), time added a frame: "
              f"p50 {v.get('sequence_stage_p50_ms')} ms, p99 {v.get('sequence_stage_p99_ms')} ms, "
              f"max {v.get('sequence_stage_max_ms')} ms over {v.get('sequence_stage_samples')} frames")
    print(f"voter CPU: first 10 s {cpu_percent(first):.1f}%, last 10 s {cpu_percent(last):.1f}% of one core")
    print(f"voter RSS: start {samples[0][2]:.1f} MiB, after 10 s {first[-1][2]:.1f} MiB, end {samples[-1][2]:.1f} MiB")
    every = [s[2] for s in samples if round(s[0] - samples[0][0]) % 10 == 0]
    print("voter RSS every 10 s (MiB): " + " ".join(f"{r:.1f}" for r in every))
    print(f"logs: {logs}")


if __name__ == "__main__":
    main()
