"""`node_main.run_node`, through the installed executables: a node that cannot start ends with one FATAL
line that says why, and exit code 2."""
from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from conftest import VENV

pytestmark = [pytest.mark.ros]


def run(executable: str, env: dict, *params: str) -> tuple[int, list[str], str]:
    """Exit code, FATAL lines and whole output of `executable --ros-args -p ...`."""
    path = shutil.which(executable, path=str(VENV / "bin"))
    assert path, f"{executable} is not installed in {VENV}: run make bootstrap"
    args = [a for p in params for a in ("-p", p)]
    proc = subprocess.run([path, "--ros-args", *args], env=env, capture_output=True, text=True, timeout=180)
    output = proc.stdout + proc.stderr
    return proc.returncode, [line for line in output.splitlines() if "FATAL" in line], output


def test_a_node_that_cannot_start_says_why_in_one_fatal_line(ros_env, tmp_path):
    """Before: a failed configure printed its FATAL line twice (the node's logger, then run_node's again); a
    damaged map bag's FATAL line quoted its metadata.yaml; a calibration of probability 7.5 was loaded."""
    bag = tmp_path / "map"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("a: [db_password\n  token: hunter2-SECRET\n")
    (bag / "map.mcap").write_bytes(b"")
    calibration = tmp_path / "calibration.json"
    calibration.write_text(json.dumps({"format": "vpr-ensemble calibration 1", "calibrations": [
        {"method": "constant", "features": [], "probability": 7.5}]}))
    cases = (("vpr-voter", ("reference:=/nonexistent",), "/nonexistent is not a rosbag2 bag"),
             ("vpr-voter", (f"reference:={bag}",), f"{bag}"),
             ("vpr-voter", (f"calibration:={calibration}",), "probability must be a number in [0, 1]"),
             ("vpr-technique", ("technique:=hog", "reference:=/nonexistent", "cache_dir:=none"),
              "neither a dataset bag nor a folder of images"))
    for executable, params, reason in cases:
        code, fatal, output = run(executable, ros_env, *params)
        assert code == 2 and len(fatal) == 1 and reason in fatal[0], output
        assert "Traceback" not in output and "hunter2" not in output, output
