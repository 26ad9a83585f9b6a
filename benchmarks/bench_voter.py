"""The voter under load: eight `precomputed` technique nodes replaying the paper's eight techniques
(bags/corridor_ballots) at 30 frames/s for 60 s, all as separate processes on this machine; the nodes
subscribe to the (reliable) player with image_qos:=reliable, as the launch files do.

Prints: frames played, ballots expected and received by the voter (lost = the difference), PlaceMatches,
decision latency from the arrival of a frame's last ballot to the PlaceMatch publish (p50, p99, max,
measured inside the voter), and the voter's CPU and resident memory (first and last 10 s of the run).

    python benchmarks/bench_voter.py [--rate 30] [--duration 60]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
EIGHT = ["AMOSNet", "HOG", "AlexNet_VPR", "HybridNet", "NetVLAD", "RegionVLAD", "CoHOG", "CALC"]


def proc_stats(pid: int) -> tuple[float, float]:
    """(CPU seconds, resident MiB) of a process from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    cpu = (int(fields[11]) + int(fields[12])) / ticks
    rss = int(fields[21]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    return cpu, rss


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--duration", type=float, default=60.0)
    args = parser.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "88"), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(env)
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from vpr_msgs.msg import PlaceMatch

    py = sys.executable
    bag = REPO / "bags" / "corridor_ballots"
    procs = []
    for name in EIGHT:
        procs.append(subprocess.Popen([py, "-m", "vpr_technique_nodes.technique_node", "--ros-args", "-r",
                                       f"__node:={name.lower()}", "-p", "technique:=precomputed", "-p", f"label:={name}",
                                       "-p", f"matrix_path:={bag}", "-p", "cycle:=true", "-p", "reference_set:=corridor/ref",
                                       "-p", "top_k:=20", "-p", "image_qos:=reliable", "--log-level", "warn"], env=env))
    voter = subprocess.Popen([py, "-m", "vpr_voter.voter_node", "--ros-args", "-p", "rule:=condorcet",
                              "-p", f"voters:=[{','.join(EIGHT)}]", "-p", "timeout:=0.5", "--log-level", "warn"], env=env)
    procs.append(voter)
    rclpy.init()
    node = rclpy.create_node("bench_voter_monitor")
    matches, diagnostics = [0], [None]
    node.create_subscription(PlaceMatch, "/vpr/place_match", lambda m: matches.__setitem__(0, matches[0] + 1),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diagnostics.__setitem__(0, m), 10)
    spinning = True
    thread = threading.Thread(target=lambda: [rclpy.spin_once(node, timeout_sec=0.05) for _ in iter(lambda: spinning, False)], daemon=True)
    thread.start()
    samples = []
    try:
        player = subprocess.Popen([py, "-m", "vpr_voter.player", str(REPO / "bags" / "corridor"), "--rate", str(args.rate),
                                   "--loop", "--duration", str(args.duration), "--wait-for", "8"], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        while player.poll() is None:
            samples.append((time.monotonic(), *proc_stats(voter.pid)))
            time.sleep(1.0)
        output = player.stdout.read()
        played = int(output.split("played ")[1].split()[0]) if "played " in output else 0
        time.sleep(3.0)
        samples.append((time.monotonic(), *proc_stats(voter.pid)))
    finally:
        spinning = False
        thread.join(2)
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    stats = {}
    for status in diagnostics[0].status if diagnostics[0] else []:
        stats[status.hardware_id] = {v.key: v.value for v in status.values}
    received = sum(int(stats.get(t, {}).get("received", 0)) for t in EIGHT)
    active = [s for s in samples]
    first = [s for s in active if s[0] - active[0][0] <= 10]
    last = [s for s in active if active[-1][0] - s[0] <= 10]
    cpu = lambda window: 100 * (window[-1][1] - window[0][1]) / max(window[-1][0] - window[0][0], 1e-9)  # noqa: E731
    v = stats.get("voter", {})
    print(f"8 precomputed voters at {args.rate:.0f} frames/s for {args.duration:.0f} s (processes on {os.cpu_count()} cores)")
    print(f"frames played            {played}")
    print(f"ballots expected         {8 * played}")
    print(f"ballots received (voter) {received}   lost: {8 * played - received}")
    print(f"PlaceMatch published     {matches[0]}   decided {v.get('decided')}   dropped {v.get('dropped')}")
    print(f"decision latency (last ballot -> publish): p50 {v.get('latency_p50_ms')} ms, p99 {v.get('latency_p99_ms')} ms, "
          f"max {v.get('latency_max_ms')} ms over {v.get('latency_samples')} complete frames")
    print(f"voter CPU: first 10 s {cpu(first):.1f}%, last 10 s {cpu(last):.1f}% of one core")
    print(f"voter RSS: start {active[0][2]:.1f} MiB, after 10 s {first[-1][2]:.1f} MiB, end {active[-1][2]:.1f} MiB")
    every = [s[2] for s in active if round(s[0] - active[0][0]) % 10 == 0]
    print("voter RSS every 10 s (MiB): " + " ".join(f"{r:.1f}" for r in every))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
