"""Start-up of the voter and of vpr-evaluate with an empty numba cache (cold) and with the cache filled (warm).

    .venv/bin/python benchmarks/bench_startup.py [--repeats 3] [--rules condorcet:schulze,borda:schulze]

Cold: NUMBA_CACHE_DIR points at a fresh temporary folder (the repository's in-tree cache, which other test runs
use, is never touched); warm: the next starts with that folder. "active" is the time from the voter's process
start to its log line on activation ("voting with ..."), autostart configuring and activating it. RSS is the
voter's resident memory once active (VmRSS; VmHWM is its peak). vpr-evaluate runs on bags/corridor_ballots with
its defaults, after the bootstrap's warming step (timed as what it adds to `make bootstrap`) and with an empty
cache. Each figure is the median of --repeats runs, with the range.
"""
from __future__ import annotations

import argparse
import os
import selectors
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BALLOTS_BAG = REPO / "bags" / "corridor_ballots"
# The bootstrap's warming step, as tools/bootstrap runs it: the loops of vpr-evaluate's default rules, and of the
# voter's default rule (each with its fallback when a rule can refuse a frame; each process compiles one loop for
# the rules it warms first).
WARM = ["from vpr_voter.voting.rules import PAPER_RULES; from vpr_voter.voting.vote import DEFAULT_FALLBACK_RULE, rules_to_compile, "
        "warm_up; warm_up(rules_to_compile(PAPER_RULES, DEFAULT_FALLBACK_RULE))",
        "from vpr_voter.node.interface import VOTER_PARAMETERS; from vpr_voter.voting.vote import rules_to_compile, warm_up; "
        "d = {p.name: p.default for p in VOTER_PARAMETERS}; "
        "warm_up(rules_to_compile([d['rule']], d['fallback_rule']), parallel=False)"]


def env_with(cache: Path) -> dict[str, str]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONUNBUFFERED": "1",
           "ROS_DOMAIN_ID": str(150 + os.getpid() % 80), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return env


def memory(pid: int) -> dict[str, float]:
    """VmRSS and VmHWM of `pid` in MiB."""
    fields = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines() if ":" in line)
    return {key: int(fields[key].split()[0]) / 1024 for key in ("VmRSS", "VmHWM")}


def voter_start(rule: str, fallback: str, cache: Path, limit_s: float = 600.0) -> dict[str, float]:
    """Seconds from the voter's process start to its activation, its memory then, and whether it said it compiles."""
    argv = [sys.executable, "-m", "vpr_voter.node.voter_node", "--ros-args", "-p", f"rule:={rule}",
            "-p", f"fallback_rule:={fallback}", "--log-level", "info"]
    start = time.perf_counter()
    proc = subprocess.Popen(argv, env=env_with(cache), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    said, lines = 0, []
    try:
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            while time.perf_counter() - start < limit_s:
                if not sel.select(timeout=1.0):
                    continue
                line = proc.stdout.readline()
                if not line:
                    raise RuntimeError(f"the voter exited ({proc.wait()}):\n" + "".join(lines[-20:]))
                lines.append(line)
                said += "compiling" in line
                if "voting with" in line:
                    return {"active_s": time.perf_counter() - start, **memory(proc.pid), "notices": said}
        raise RuntimeError(f"the voter was not active within {limit_s:.0f} s:\n" + "".join(lines[-20:]))
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def timed(argv: list[str], cache: Path) -> float:
    start = time.perf_counter()
    done = subprocess.run(argv, env=env_with(cache), capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"{' '.join(argv)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return time.perf_counter() - start


def peak_mib(code: str) -> float:
    """Peak RSS (MiB) of a fresh interpreter running `code`."""
    out = subprocess.run([sys.executable, "-c", code + "; import resource; "
                          "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"],
                         capture_output=True, text=True, check=True).stdout
    return float(out.split()[-1])


def figure(values: list[float], unit: str = "s") -> str:
    return f"{statistics.median(values):.2f} {unit} ({min(values):.2f}-{max(values):.2f})"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rules", default="condorcet:schulze,borda:schulze,kemeny:schulze",
                        help="rule:fallback pairs, comma-separated (kemeny can refuse a frame: its fallback compiles too)")
    parser.add_argument("--skip-evaluate", action="store_true")
    args = parser.parse_args()
    rows = []
    for pair in args.rules.split(","):
        rule, fallback = pair.split(":")
        cold, warm, rss, hwm, notices = [], [], [], [], []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory(prefix="numba-cold-") as folder:
                first = voter_start(rule, fallback, Path(folder))
                again = voter_start(rule, fallback, Path(folder))
            cold.append(first["active_s"])
            warm.append(again["active_s"])
            rss.append(again["VmRSS"])
            hwm.append(again["VmHWM"])
            notices.append(f"{first['notices']}/{again['notices']}")
        rows.append((f"voter {rule} (fallback {fallback}) active, cold", figure(cold), f"compile notices cold/warm: {notices}"))
        rows.append((f"voter {rule} (fallback {fallback}) active, warm", figure(warm), ""))
        rows.append((f"voter {rule} RSS once active, warm", figure(rss, "MiB"), f"peak {figure(hwm, 'MiB')}"))
    if not args.skip_evaluate:
        bootstrap, first, empty = [], [], []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory(prefix="numba-eval-") as folder:
                cache, out = Path(folder) / "numba", Path(folder) / "out"
                bootstrap.append(sum(timed([sys.executable, "-c", code], cache) for code in WARM))
                first.append(timed([sys.executable, "-m", "vpr_voter.evaluation.cli", str(BALLOTS_BAG), "--out", str(out),
                                    "--quiet"], cache))
                empty.append(timed([sys.executable, "-m", "vpr_voter.evaluation.cli", str(BALLOTS_BAG), "--out",
                                    str(out / "cold"), "--quiet"], Path(folder) / "empty"))
        rows.append(("bootstrap's warming step, empty cache", figure(bootstrap), ""))
        rows.append(("first vpr-evaluate bags/corridor_ballots after it", figure(first), ""))
        rows.append(("vpr-evaluate bags/corridor_ballots, empty cache", figure(empty), ""))
    python = peak_mib("import numpy")
    rows.append(("peak RSS: python + numpy", f"{python:.0f} MiB", ""))
    rows.append(("peak RSS: + import numba", f"{peak_mib('import numpy, numba'):.0f} MiB", ""))
    rows.append(("peak RSS: + import rclpy, rclpy.init()", f"{peak_mib('import numpy, rclpy; rclpy.init()'):.0f} MiB", ""))
    rows.append(("peak RSS: numba + rclpy + the voter's modules",
                 f"{peak_mib('import numpy, numba, rclpy; rclpy.init(); import vpr_voter.node.voter_node'):.0f} MiB", ""))
    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}}  {'median (range) of ' + str(args.repeats):<24}  note")
    for what, value, note in rows:
        print(f"{what:<{width}}  {value:<24}  {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
