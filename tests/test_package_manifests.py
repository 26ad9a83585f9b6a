"""Each package's manifests declare what its code imports, so they cannot drift apart.

For every ROS package under src/ (a package.xml), every import in its Python files (at module level
or inside a function, the launch files included; relative imports and the standard library aside)
maps through DEPENDENCIES to a rosdep key and a pip requirement:
- its package.xml declares the rosdep key (<exec_depend> or <depend>);
- setup.cfg, the pip form of the whole project, requires the pip name in install_requires or in an
  extra, and a dependency of an extra only is imported inside functions (the package runs without it);
- nothing is declared that no code imports (python3-* keys; pip requirements).
A failure lists each import that is not declared, with the file and line and what to add where.
"""
from __future__ import annotations

import ast
import configparser
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import REPO

SRC = REPO / "src"
THIS = "tests/test_package_manifests.py"


@dataclass(frozen=True)
class Dependency:
    """Where an imported module comes from: its rosdep key (what package.xml declares) and its pip
    requirement (what setup.cfg declares); None where there is none, `why` says why."""

    rosdep: str | None
    pip: str | None
    why: str = ""


ROS = "ROS package: from a ROS install, or in the venv from the ros-jazzy-* wheels of requirements.lock"

# Imported module (or dotted prefix) -> Dependency. The rosdep keys are ros/rosdistro's
# (rosdep/python.yaml); `-pip` keys install from PyPI (ros/rosdistro#37795 added python3-rosbags-pip).
DEPENDENCIES: dict[str, Dependency] = {
    "numpy": Dependency("python3-numpy", "numpy"),
    "cv2": Dependency("python3-opencv", "opencv-python-headless"),
    "yaml": Dependency("python3-yaml", "pyyaml"),
    "matplotlib": Dependency("python3-matplotlib", "matplotlib"),
    "tqdm": Dependency("python3-tqdm", "tqdm"),
    "numba": Dependency("python3-numba", "numba"),
    "google.protobuf": Dependency("python3-protobuf", "protobuf"),
    "sklearn": Dependency("python3-sklearn", "scikit-learn"),
    "scipy": Dependency("python3-scipy", "scipy"),
    "rosbags": Dependency("python3-rosbags-pip", "rosbags"),
    "torch": Dependency(None, "torch", "optional (the cnn extra); rosdep's python3-torch has no Ubuntu 24.04 "
                                       "(Jazzy) package and python3-pytorch-pip is PyPI's multi-GB CUDA build"),
    "onnxruntime": Dependency(None, "onnxruntime", "optional (the onnx extra, the model technique's .onnx files); "
                                                   "rosdistro has no onnxruntime key"),
    "markdown_it": Dependency(None, "markdown-it-py", "rosdistro has no key for it (Debian and Ubuntu package it as "
                                                     "python3-markdown-it): pip installs it with the project"),
    **{name: Dependency(name, None, ROS) for name in (
        "rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs",
        "diagnostic_msgs", "std_srvs", "lifecycle_msgs", "launch", "launch_ros", "ament_index_python", "vpr_msgs",
        "vpr_technique_nodes",
        "vpr_voter")},
    "vpr_msgs_py": Dependency("vpr_msgs", None, ROS + " (vpr_msgs installs the vpr_msgs_py helpers)"),
}
AVOIDED_KEYS = {"python3-torch": DEPENDENCIES["torch"].why, "python3-pytorch-pip": DEPENDENCIES["torch"].why}
TEST_KEYS = {"python3-pytest"}  # <test_depend> keys: the tests live in tests/, not in the packages
TOOLING_EXTRAS = {"test", "tests", "dev", "docs"}  # extras for working on the project, not imported by it
OWN_ROSDEP = {"vpr_msgs": {"vpr_msgs"}}  # a package's imports of itself (vpr_msgs_py lives in vpr_msgs)


@dataclass(frozen=True)
class Import:
    module: str
    file: Path
    line: int
    lazy: bool  # inside a function: the module loads only when that function runs

    @property
    def where(self) -> str:
        return f"{self.file.relative_to(REPO)}:{self.line}"


def packages() -> dict[str, Path]:
    """ROS package name -> its folder under src/."""
    found = {}
    for xml in sorted(SRC.glob("*/package.xml")):
        found[ET.parse(xml).getroot().findtext("name").strip()] = xml.parent
    return found


def python_files(package_dir: Path) -> list[Path]:
    """The package's Python files, its launch files included; its setup.py (a build script) aside."""
    return sorted(p for p in package_dir.rglob("*.py") if "__pycache__" not in p.parts and p != package_dir / "setup.py")


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports_of(file: Path) -> list[Import]:
    """Every absolute import in a file, with whether it runs only inside a function. `import_module("x")`
    with a literal name counts; imports under `if TYPE_CHECKING:` do not (they never run)."""
    found: list[Import] = []

    def visit(node: ast.AST, lazy: bool) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child, lazy)
            return
        if isinstance(node, ast.Import):
            found.extend(Import(alias.name, file, node.lineno, lazy) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append(Import(node.module, file, node.lineno, lazy))
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            found.append(Import(node.args[0].value, file, node.lineno, lazy))
        inner = lazy or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        for child in ast.iter_child_nodes(node):
            visit(child, inner)

    visit(ast.parse(file.read_text(), str(file)), False)
    return found


def dependency_of(module: str) -> Dependency | None:
    """The longest dotted prefix of `module` that DEPENDENCIES knows."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in DEPENDENCIES:
            return DEPENDENCIES[".".join(parts[:n])]
    return None


def third_party_imports(package: str) -> list[Import]:
    """The package's imports of anything but the standard library and itself."""
    own = OWN_ROSDEP.get(package, {package})
    out = []
    for file in python_files(packages()[package]):
        for imp in imports_of(file):
            top = imp.module.split(".")[0]
            if top in sys.stdlib_module_names:
                continue
            dep = dependency_of(imp.module)
            if dep is not None and dep.rosdep in own:
                continue
            out.append(imp)
    return out


def declared_keys(package: str, tags: tuple[str, ...] = ("exec_depend", "depend")) -> set[str]:
    root = ET.parse(packages()[package] / "package.xml").getroot()
    return {element.text.strip() for tag in tags for element in root.iter(tag) if element.text}


def _requirement_name(line: str) -> str:
    return re.split(r"[\s<>=!~;\[(]", line.strip(), maxsplit=1)[0]


def canonical(name: str) -> str:
    """A pip distribution name compared as pip does (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def pip_requirements() -> dict[str, str]:
    """Canonical pip name -> where it is declared ('install_requires' or 'extra NAME'), from setup.cfg and
    from pyproject.toml's [project] when it has one."""
    found: dict[str, str] = {}
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(REPO / "setup.cfg")
    for line in cfg.get("options", "install_requires", fallback="").splitlines():
        if line.strip():
            found[canonical(_requirement_name(line))] = "install_requires"
    if cfg.has_section("options.extras_require"):
        for extra, text in cfg.items("options.extras_require"):
            for line in text.splitlines():
                if line.strip():
                    found.setdefault(canonical(_requirement_name(line)), f"extra {extra}")
    pyproject = REPO / "pyproject.toml"
    if pyproject.exists():
        import tomllib

        project = tomllib.loads(pyproject.read_text()).get("project", {})
        for line in project.get("dependencies", []):
            found[canonical(_requirement_name(line))] = "install_requires"
        for extra, lines in project.get("optional-dependencies", {}).items():
            for line in lines:
                found.setdefault(canonical(_requirement_name(line)), f"extra {extra}")
    return found


PACKAGES = sorted(packages())


def test_the_three_packages_are_checked():
    assert PACKAGES == ["vpr_msgs", "vpr_technique_nodes", "vpr_voter"]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_import_is_a_known_dependency(package):
    unknown = [f"{imp.where} imports {imp.module}, which {THIS} does not know: add it to DEPENDENCIES with its "
               "rosdep key (ros/rosdistro rosdep/python.yaml or base.yaml; None with the reason where there is "
               "none) and its pip name" for imp in third_party_imports(package) if dependency_of(imp.module) is None]
    assert not unknown, "\n".join(unknown)


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_every_import(package):
    declared = declared_keys(package)
    xml = (packages()[package] / "package.xml").relative_to(REPO)
    missing = {}
    for imp in third_party_imports(package):
        dep = dependency_of(imp.module)
        if dep is not None and dep.rosdep is not None and dep.rosdep not in declared:
            missing.setdefault(dep.rosdep, f"{imp.where} imports {imp.module}: add <exec_depend>{dep.rosdep}"
                                           f"</exec_depend> to {xml}")
    assert not missing, "\n".join(missing.values())


def test_setup_cfg_requires_every_import():
    requirements = pip_requirements()
    missing = {}
    for package in PACKAGES:
        for imp in third_party_imports(package):
            dep = dependency_of(imp.module)
            if dep is not None and dep.pip is not None and canonical(dep.pip) not in requirements:
                missing.setdefault(dep.pip, f"{imp.where} imports {imp.module}: add {dep.pip} to install_requires "
                                            "(or, if the package works without it, to an extra) in setup.cfg")
    assert not missing, "\n".join(missing.values())


def test_a_dependency_of_an_extra_only_is_imported_inside_functions():
    requirements = pip_requirements()
    eager = []
    for package in PACKAGES:
        for imp in third_party_imports(package):
            dep = dependency_of(imp.module)
            where = requirements.get(canonical(dep.pip)) if dep is not None and dep.pip else None
            if where and where.startswith("extra") and not imp.lazy:
                eager.append(f"{imp.where} imports {imp.module} at module level, but setup.cfg makes {dep.pip} "
                             f"optional ({where}): import it inside the function that needs it, or require it")
    assert not eager, "\n".join(eager)


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_no_library_the_code_does_not_import(package):
    used = {dependency_of(imp.module).rosdep for imp in third_party_imports(package) if dependency_of(imp.module)}
    libraries = {dep.rosdep for dep in DEPENDENCIES.values() if dep.rosdep and dep.pip}  # not ROS packages
    stale = sorted((declared_keys(package) & libraries) - used)
    assert not stale, f"{packages()[package].relative_to(REPO)}/package.xml declares {', '.join(stale)}, which no file imports"


def test_setup_cfg_requires_nothing_the_code_does_not_import():
    used = {canonical(dependency_of(imp.module).pip) for package in PACKAGES for imp in third_party_imports(package)
            if dependency_of(imp.module) and dependency_of(imp.module).pip}
    stale = sorted(f"{name} ({where})" for name, where in pip_requirements().items()
                   if name not in used and where.removeprefix("extra ") not in TOOLING_EXTRAS)
    assert not stale, f"setup.cfg requires {', '.join(stale)}, which no package imports: remove it (or import it)"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_python_rosdep_key_is_one_this_test_knows(package):
    """A key misspelt (python3-yml) or invented would stop `rosdep install`; the known ones are checked
    against rosdistro in DEPENDENCIES."""
    known = {dep.rosdep for dep in DEPENDENCIES.values() if dep.rosdep} | TEST_KEYS
    keys = declared_keys(package, ("exec_depend", "depend", "test_depend", "build_depend"))
    avoided = [f"{k}: torch is {AVOIDED_KEYS[k]}" for k in sorted(keys & set(AVOIDED_KEYS))]
    assert not avoided, f"{package}/package.xml declares " + "; ".join(avoided)
    strange = sorted(k for k in keys if k.startswith("python") and k not in known)
    assert not strange, f"{package}/package.xml declares {', '.join(strange)}: add the rosdistro key to DEPENDENCIES in {THIS}"


def test_every_python_package_folder_is_listed_in_setup_cfg():
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(REPO / "setup.cfg")
    listed = {line.strip() for line in cfg.get("options", "packages").splitlines() if line.strip()}
    mapping = dict(line.split("=", 1) for line in cfg.get("options", "package_dir").splitlines() if "=" in line)
    folders = set()
    for top, folder in ((k.strip(), REPO / v.strip()) for k, v in mapping.items()):
        for init in folder.rglob("__init__.py"):
            if "__pycache__" not in init.parts:
                folders.add(".".join([top, *init.parent.relative_to(folder).parts]))
    assert not folders - listed, f"add {', '.join(sorted(folders - listed))} to [options] packages in setup.cfg"
    assert not listed - folders, f"setup.cfg lists {', '.join(sorted(listed - folders))}, which has no __init__.py"


# The checker itself, on small files


def test_imports_of_finds_lazy_and_optional_imports_and_skips_type_checking(tmp_path):
    source = tmp_path / "m.py"
    source.write_text("import numpy as np\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import torch\n"
                      "try:\n    import cv2\nexcept ImportError:\n    cv2 = None\n"
                      "def f():\n    import numba\n    from google.protobuf import text_format\n"
                      "    return importlib.import_module('sklearn.linear_model')\n")
    found = {(i.module, i.lazy) for i in imports_of(source)}
    assert found == {("numpy", False), ("typing", False), ("cv2", False), ("numba", True),
                     ("google.protobuf", True), ("sklearn.linear_model", True)}
    assert dependency_of("google.protobuf").pip == "protobuf" and dependency_of("sklearn.linear_model").rosdep == "python3-sklearn"
    assert dependency_of("google.cloud") is None


def test_requirement_names_are_compared_as_pip_does():
    assert [canonical(_requirement_name(r)) for r in ("opencv-python-headless<5", "PyYAML>=6", "torch>=2.0; python_version>'3'",
                                                      "scikit_learn[alldeps]")] == [
        "opencv-python-headless", "pyyaml", "torch", "scikit-learn"]
