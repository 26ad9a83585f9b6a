"""The launch files name executables and parameters that exist (ros2 launch itself is not on PyPI)."""
import ast
import configparser

import yaml

from conftest import REPO
from vpr_voter.launcher import commands


def executables(package):
    parser = configparser.ConfigParser(interpolation=None)
    parser.read(REPO / "src" / package / "setup.cfg")
    return {line.split("=")[0].strip() for line in parser.get("options.entry_points", "console_scripts").splitlines() if "=" in line}


def test_ros2_launch_file_uses_installed_executables():
    tree = ast.parse((REPO / "src/vpr_voter/launch/ensemble.launch.py").read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "Node"]
    found = {(kw.value.value) for c in calls for kw in c.keywords if kw.arg == "executable"}
    assert found == {"technique", "voter", "play"}
    assert {"technique"} <= executables("vpr_technique_nodes") and {"voter", "play"} <= executables("vpr_voter")


def test_vpr_launch_config_gives_one_process_per_technique_and_the_voter():
    config = yaml.safe_load((REPO / "src/vpr_voter/launch/corridor.yaml").read_text())
    procs, player = commands(config, REPO)
    names = [name for name, _ in procs]
    assert len(names) == len(config["techniques"]) + 1 and names[-1] == "voter" and len(set(names)) == len(names)
    assert "--wait-for" in player and str(len(config["techniques"])) in player
