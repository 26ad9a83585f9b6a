"""Every node executable resolves through the ament index the way `ros2 run PKG EXE` does, and starts
with --ros-args. A colcon workspace builds the same packages unchanged."""
from __future__ import annotations

import configparser
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

PACKAGES = ("vpr_voter", "vpr_technique_nodes")


def executables(package: str) -> list[str]:
    parser = configparser.ConfigParser(interpolation=None)
    parser.read(REPO / "src" / package / "setup.cfg")
    lines = parser.get("options.entry_points", "console_scripts", fallback="").splitlines()
    return [line.split("=")[0].strip() for line in lines if "=" in line]


NODE_EXECUTABLES = [(p, e) for p in PACKAGES for e in executables(p)]


def ros2_run_path(package: str, executable: str) -> Path:
    """What `ros2 run` does: the package prefix from the ament index, then lib/PACKAGE/EXECUTABLE."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / executable
    assert os.access(path, os.X_OK), f"{path} is not executable"
    return path


def test_every_package_has_the_ament_markers(ros_env, monkeypatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", ros_env["AMENT_PREFIX_PATH"])
    from ament_index_python.packages import get_package_share_directory, get_packages_with_prefixes

    found = get_packages_with_prefixes()
    for package in PACKAGES + ("vpr_msgs",):
        assert package in found
        assert (Path(get_package_share_directory(package)) / "package.xml").is_file()


@pytest.mark.parametrize("package, executable", NODE_EXECUTABLES)
def test_executable_starts_through_the_ament_index_with_ros_args(package, executable, ros_env, monkeypatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", ros_env["AMENT_PREFIX_PATH"])
    path = ros2_run_path(package, executable)
    result = subprocess.run([str(path), "--help", "--ros-args", "--log-level", "warn"], env=ros_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "usage" in result.stdout.lower() or "parameters" in result.stdout.lower()


@pytest.mark.slow
def test_colcon_builds_the_workspace_unchanged(tmp_path, ros_env):
    colcon = Path(sys.prefix) / "bin" / "colcon"
    if not colcon.exists():
        pytest.skip("colcon is not in this environment")
    workspace = tmp_path / "ws"
    shutil.copytree(REPO / "src", workspace / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    env = dict(ros_env, CMAKE_PREFIX_PATH=sys.prefix, AMENT_PREFIX_PATH=sys.prefix)
    cmake_args = [f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF",
                  f"-DCMAKE_PROJECT_INCLUDE={REPO / 'src/vpr_msgs_py/cmake/pypi-venv.cmake'}"]
    result = subprocess.run([str(colcon), "build", "--cmake-args", *cmake_args], cwd=workspace, env=env,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    install = workspace / "install"
    for package in PACKAGES:
        for executable in executables(package):
            assert os.access(install / package / "lib" / package / executable, os.X_OK)
        assert (install / package / "share/ament_index/resource_index/packages" / package).exists()
    assert list((install / "vpr_msgs").rglob("vpr_msgs/msg/_ballot.py"))
    assert list((install / "vpr_msgs").rglob("vpr_msgs_py/typestore.py"))
