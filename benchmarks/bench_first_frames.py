"""README "Your own route" step 4, exactly as written, N times: does any frame get lost at the start?

Each run starts, in its own ROS domain on loopback and at once one after another, what step 4 runs
(the bundled campus bags standing for maps/campus and queries/run2):

    ros2 run vpr_technique_nodes technique --ros-args -p technique:=hog -p reference:=bags/campus/map
    ros2 run vpr_voter voter --ros-args -p reference:=bags/campus/map -p map_frame:=map -p min_confidence:=0.5
    vpr-play bags/campus/queries

(`ros2 run` as ros2 does it: the executable lib/PACKAGE/EXECUTABLE under the package's ament prefix),
waits for the player to exit and the voter to decide what is pending, and prints the voter's own
counts from /diagnostics: decided of the bag's frames, unseen and dropped, and the technique's: frames
received (a frame lost at the start is never received) and skipped (answered with an abstention: the
technique was behind, as on a loaded machine; such a frame is dropped, not decided). A run is bounded
by --run-timeout seconds.

    python benchmarks/bench_first_frames.py [--runs 10] [--run-timeout 120] [--logs DIR]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _graph import (REPO, Processes, diagnostic_values, monitor_argv, read_records, status_of,  # noqa: E402
                    voter_counters)

MAP, QUERIES = REPO / "bags/campus/map", REPO / "bags/campus/queries"


def ros2_run(package: str, executable: str, *args: str) -> list[str]:
    """The command `ros2 run PACKAGE EXECUTABLE ARGS` runs."""
    from ament_index_python.packages import get_package_prefix

    return [str(Path(get_package_prefix(package)) / "lib" / package / executable), *args]


def step_4() -> dict[str, list[str]]:
    """README step 4's three commands, on the bundled campus bags."""
    return {
        "technique": ros2_run("vpr_technique_nodes", "technique", "--ros-args", "-p", "technique:=hog",
                              "-p", f"reference:={MAP}"),
        "voter": ros2_run("vpr_voter", "voter", "--ros-args", "-p", f"reference:={MAP}", "-p", "map_frame:=map",
                          "-p", "min_confidence:=0.5"),
        "play": [str(Path(sys.executable).parent / "vpr-play"), str(QUERIES)],
    }


def query_count() -> int:
    from vpr_msgs_py.dataset_bags import read_query_frames

    return len(read_query_frames(QUERIES))


def one_run(number: int, logs: Path, frames: int, limit_s: float) -> tuple[str, dict[str, dict[str, str]]]:
    """(how the run ended, the last /diagnostics values per status)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + (os.getpid() + number) % 80),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    folder = logs / f"run{number:02d}"
    folder.mkdir(parents=True, exist_ok=True)
    records = folder / "diagnostics.jsonl"
    procs = Processes(folder)
    deadline = time.monotonic() + limit_s
    try:
        procs.start("monitor", monitor_argv(records, diagnostics="/diagnostics"), env)  # /diagnostics only
        for name, argv in step_4().items():
            procs.start(name, argv, env)
        player = procs.procs["play"]
        while player.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        if player.poll() is None:
            return "player still running at the run's limit", diagnostic_values(read_records(records))
        ended = time.time()
        while time.monotonic() < deadline:  # the voter's reports after the player ended, until nothing is pending
            after = [r for r in read_records(records) if r["k"] == "diag" and r["t"] > ended + 1.0]
            counters = voter_counters(diagnostic_values(after))
            settled = int(counters.get("decided", 0)) >= frames or any(r["t"] > ended + 4.0 for r in after)
            if counters and counters.get("pending") == "0" and settled:
                return f"player exit code {player.returncode}", diagnostic_values(read_records(records))
            time.sleep(0.2)
        return f"player exit code {player.returncode}; voter still pending at the run's limit", \
            diagnostic_values(read_records(records))
    finally:
        procs.stop_all()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--run-timeout", type=float, default=120.0, help="seconds a run may take at most")
    parser.add_argument("--logs", type=Path, default=None, help="keep each process's log here (default: a temporary "
                        "folder)")
    args = parser.parse_args()
    frames = query_count()
    logs = args.logs or Path(tempfile.mkdtemp(prefix="bench_first_frames."))
    print(f"README step 4 on {QUERIES.relative_to(REPO)} ({frames} frames), {args.runs} runs; logs in {logs}")
    complete = 0
    for number in range(1, args.runs + 1):
        ended, statuses = one_run(number, logs, frames, args.run_timeout)
        counters, technique = voter_counters(statuses), status_of(statuses, ": technique hog")
        decided = int(counters.get("decided", 0))
        complete += decided == frames
        print(f"run {number:2d}: decided {decided}/{frames}, unseen {counters.get('unseen', '?')}, "
              f"dropped {counters.get('dropped', '?')}; hog received {technique.get('received', '?')}/{frames}, "
              f"skipped {technique.get('skipped', '?')} ({ended})", flush=True)
    print(f"{complete} of {args.runs} runs decided every frame")
    return 0 if complete == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
