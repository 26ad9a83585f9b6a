"""Every node executable resolves through the ament index the way `ros2 run PKG EXE` does, and starts
with --ros-args. The launch files and configs are installed to share/PKG/ by colcon (setup.py) and in
the venv (tools/install_ament_layout.py) alike. A colcon workspace builds the same packages unchanged."""
from __future__ import annotations

import configparser
import importlib.util
import os
import runpy
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import setuptools

from conftest import REPO

PACKAGES = ("vpr_voter", "vpr_technique_nodes")
SHARED_FOLDERS = ("launch", "config")


def executables(package: str) -> list[str]:
    parser = configparser.ConfigParser(interpolation=None)
    parser.read(REPO / "src" / package / "setup.cfg")
    lines = parser.get("options.entry_points", "console_scripts", fallback="").splitlines()
    return [line.split("=")[0].strip() for line in lines if "=" in line]


NODE_EXECUTABLES = [(p, e) for p in PACKAGES for e in executables(p)]


def shared_files(package: str) -> set[str]:
    """share/PACKAGE/FOLDER/FILE of every file of the package's launch/ and config/ folders."""
    return {f"share/{package}/{folder}/{f.name}" for folder in SHARED_FOLDERS
            for f in (REPO / "src" / package / folder).glob("*") if f.is_file() and not f.name.startswith(".")}


def setup_py_data_files(package: str, monkeypatch) -> set[str]:
    """The files the package's setup.py installs (what colcon installs), read without building."""
    captured: dict = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: captured.update(kwargs))
    monkeypatch.chdir(REPO / "src" / package)
    runpy.run_path("setup.py")
    return {f"{target}/{Path(f).name}" for target, files in captured["data_files"] for f in files}


def test_colcon_and_the_venv_layout_install_every_launch_and_config_file(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("install_ament_layout", REPO / "tools/install_ament_layout.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert "corridor.yaml" in {f.rsplit("/", 1)[-1] for f in shared_files("vpr_voter")}
    for package in PACKAGES:
        tool.install(REPO / "src" / package, tmp_path, sys.executable)
        by_tool = {str(f.relative_to(tmp_path)) for f in (tmp_path / "share" / package).rglob("*") if f.is_file()}
        by_colcon = {f for f in setup_py_data_files(package, monkeypatch) if f.startswith(f"share/{package}/")}
        expected = shared_files(package) | {f"share/{package}/package.xml"}
        assert by_colcon == expected, f"setup.py of {package}: missing {expected - by_colcon}, extra {by_colcon - expected}"
        assert by_tool == expected, f"install_ament_layout.py for {package}: missing {expected - by_tool}, extra {by_tool - expected}"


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
@pytest.mark.extended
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
        for file in shared_files(package):
            assert (install / package / file).is_file(), f"colcon did not install {file}"
    assert list((install / "vpr_msgs").rglob("vpr_msgs/msg/_ballot.py"))
    assert list((install / "vpr_msgs").rglob("vpr_msgs_py/typestore.py"))
