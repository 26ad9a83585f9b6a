"""Give a venv the ament layout that `ros2 run PKG EXE` resolves, for the packages installed with pip.

For each ament_python package under src/: the `packages` marker of the ament index,
`share/PKG/package.xml`, `share/PKG/launch/`, and one executable `lib/PKG/EXE` per console script
listed in that package's setup.cfg (exactly what `colcon build` installs in a ROS 2 workspace).
"""
from __future__ import annotations

import argparse
import configparser
import shutil
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"


def console_scripts(setup_cfg: Path) -> dict[str, str]:
    """Map executable name -> 'module:function' from a setup.cfg's console_scripts."""
    parser = configparser.ConfigParser(interpolation=None)
    parser.read(setup_cfg)
    text = parser.get("options.entry_points", "console_scripts", fallback="")
    scripts = {}
    for line in text.splitlines():
        if "=" in line:
            name, target = (part.strip() for part in line.split("=", 1))
            scripts[name] = target
    return scripts


def install(package_dir: Path, prefix: Path, python: str) -> None:
    name = package_dir.name
    index = prefix / "share/ament_index/resource_index/packages"
    index.mkdir(parents=True, exist_ok=True)
    (index / name).touch()
    share = prefix / "share" / name
    share.mkdir(parents=True, exist_ok=True)
    shutil.copy2(package_dir / "package.xml", share / "package.xml")
    if (package_dir / "launch").is_dir():
        shutil.copytree(package_dir / "launch", share / "launch", dirs_exist_ok=True)
    lib = prefix / "lib" / name
    if lib.exists():
        shutil.rmtree(lib)
    lib.mkdir(parents=True)
    for exe, target in console_scripts(package_dir / "setup.cfg").items():
        module, function = target.split(":")
        path = lib / exe
        path.write_text(
            f"#!{python}\n"
            f"import sys\nfrom {module} import {function}\nsys.exit({function}())\n"
        )
        path.chmod(0o755)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", type=Path, required=True, help="the venv (a ROS prefix)")
    args = parser.parse_args()
    python = str(args.prefix / "bin" / "python")
    for package_xml in sorted(SRC.glob("*/package.xml")):
        if (package_xml.parent / "setup.py").exists():  # ament_python packages only
            install(package_xml.parent, args.prefix, python)


if __name__ == "__main__":
    sys.exit(main())
