"""README "Your own route" steps 3 (once) and 4, exactly as written, N times: does any frame get lost at
the start?

Step 3 runs once (it writes the calibration step 4 loads); each run then starts, in its own ROS domain on
loopback and at once one after another, what step 4 runs (the bundled campus bags standing for
maps/campus and queries/run2; `vpr-technique` and `vpr-voter` are the venv's console scripts):

    vpr-evaluate bags/campus/queries --map bags/campus/map --techniques hog,sad --rules condorcet --top-k 20 \
        --out OUT --calibrate --sequence hmm --velocity-min 1.6 --velocity-max 2.4          # step 3, once
    vpr-technique --ros-args -r __node:=hog -p technique:=hog -p reference:=bags/campus/map -p top_k:=20 -p image_qos:=reliable
    vpr-technique --ros-args -r __node:=sad -p technique:=sad -p reference:=bags/campus/map -p top_k:=20 -p image_qos:=reliable
    vpr-voter --ros-args -p reference:=bags/campus/map -p map_frame:=map -p voters:=[hog,sad] -p sequence:=hmm \
        -p velocity_min:=1.6 -p velocity_max:=2.4 -p calibration:=OUT/calibration.json -p ballot_depth:=20 \
        -p min_confidence:=0.5
    vpr-play bags/campus/queries --wait-for 2

waits for the player to exit and the voter to decide what is pending, and prints the voter's own
counts from /diagnostics: decided of the bag's frames, unseen and dropped, and the techniques': frames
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

from vpr_msgs_py.diagnostics import TECHNIQUE

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _graph import (REPO, Processes, diagnostic_values, monitor_argv, read_records, status_of,  # noqa: E402
                    voter_counters)

MAP, QUERIES = REPO / "bags/campus/map", REPO / "bags/campus/queries"


def script(name: str) -> str:
    """The venv's console script NAME (what the README's commands call)."""
    return str(Path(sys.executable).parent / name)


def step_3(out: Path) -> Path:
    """README step 3 on the bundled campus bags, once: the calibration file step 4 loads."""
    import subprocess

    subprocess.run([script("vpr-evaluate"), str(QUERIES), "--map", str(MAP), "--techniques", "hog,sad", "--rules",
                    "condorcet", "--top-k", "20", "--out", str(out), "--calibrate", "--sequence", "hmm",
                    "--velocity-min", "1.6", "--velocity-max", "2.4", "--quiet"], check=True)
    return out / "calibration.json"


def step_4(calibration: Path) -> dict[str, list[str]]:
    """README step 4's commands, on the bundled campus bags."""
    return {
        **{name: [script("vpr-technique"), "--ros-args", "-r", f"__node:={name}", "-p", f"technique:={name}",
                  "-p", f"reference:={MAP}", "-p", "top_k:=20", "-p", "image_qos:=reliable"] for name in ("hog", "sad")},
        "voter": [script("vpr-voter"), "--ros-args", "-p", f"reference:={MAP}", "-p", "map_frame:=map",
                  "-p", "voters:=[hog,sad]", "-p", "sequence:=hmm", "-p", "velocity_min:=1.6", "-p", "velocity_max:=2.4",
                  "-p", f"calibration:={calibration}", "-p", "ballot_depth:=20", "-p", "min_confidence:=0.5"],
        "play": [script("vpr-play"), str(QUERIES), "--wait-for", "2"],
    }


def query_count() -> int:
    from vpr_msgs_py.dataset_bags import read_query_frames

    return len(read_query_frames(QUERIES))


def one_run(number: int, logs: Path, frames: int, limit_s: float, calibration: Path) -> tuple[str, dict[str, dict[str, str]]]:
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
        for name, argv in step_4(calibration).items():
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
    calibration = step_3(logs / "step3")
    print(f"README step 4 on {QUERIES.relative_to(REPO)} ({frames} frames), {args.runs} runs, with step 3's "
          f"{calibration.relative_to(logs)}; logs in {logs}")
    complete = 0
    for number in range(1, args.runs + 1):
        ended, statuses = one_run(number, logs, frames, args.run_timeout, calibration)
        counters = voter_counters(statuses)
        techniques = {name: status_of(statuses, TECHNIQUE, name) for name in ("hog", "sad")}
        decided = int(counters.get("decided", 0))
        complete += decided == frames
        print(f"run {number:2d}: decided {decided}/{frames}, unseen {counters.get('unseen', '?')}, "
              f"dropped {counters.get('dropped', '?')}; " + "; ".join(
                  f"{name} received {t.get('received', '?')}/{frames}, skipped {t.get('skipped', '?')}"
                  for name, t in techniques.items()) + f" ({ended})", flush=True)
    print(f"{complete} of {args.runs} runs decided every frame")
    return 0 if complete == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
