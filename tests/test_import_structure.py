"""The import structure: no cycle between the project's modules, and ROS (rclpy and the message
packages) needed only by the node shells and the rclpy glue (`vpr_msgs_py.ros`)."""
from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

from conftest import REPO

PACKAGES = {"vpr_msgs_py": REPO / "src/vpr_msgs_py/vpr_msgs_py", "vpr_voter": REPO / "src/vpr_voter/vpr_voter",
            "vpr_technique_nodes": REPO / "src/vpr_technique_nodes/vpr_technique_nodes"}
# What needs a ROS install: rclpy, the interfaces rosidl generates (vpr_msgs' own included), and rosidl.
ROS_MODULES = ("rclpy", "rcl_interfaces", "lifecycle_msgs", "diagnostic_msgs", "sensor_msgs", "geometry_msgs",
               "std_msgs", "builtin_interfaces", "vpr_msgs", "rosidl_runtime_py", "rosidl_parser", "rpyutils")
# The modules that may need ROS at import: the two node shells and the rclpy glue, nothing else.
ROS_SHELLS = {"vpr_voter.node.voter_node", "vpr_technique_nodes.technique_node", "vpr_msgs_py.ros.managed_node",
              "vpr_msgs_py.ros.node_main", "vpr_msgs_py.ros.parameters", "vpr_msgs_py.ros.diagnostics"}


def project_modules() -> dict[str, Path]:
    """Every module of the three packages, by dotted name (a package by its __init__.py)."""
    modules = {}
    for top, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = [top, *path.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def imports_of(path: Path, known: set[str]) -> set[str]:
    """The project modules a module imports anywhere in its body (a name imported from a package counts
    as its submodule when there is one)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name in known}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if sub in known else node.module)
    return found & known


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module, or of one that imports itself (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph[v]:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_two_project_modules_import_each_other_even_lazily():
    modules = project_modules()
    graph = {name: imports_of(path, set(modules)) - {name} for name, path in modules.items()}
    assert cycles(graph) == [], "import cycles (move the shared piece into a module both import)"


BLOCKED_IMPORT = """
import importlib, importlib.abc, json, sys
blocked = set(sys.argv[1].split(","))
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in blocked:
            raise ModuleNotFoundError(f"blocked: {name}", name=name)
sys.meta_path.insert(0, Block())
failed = {}
for module in sys.argv[2].split(","):
    try:
        importlib.import_module(module)
    except ImportError as error:
        failed[module] = str(error)
print(json.dumps(failed))
"""


def test_only_the_node_shells_and_the_rclpy_glue_need_ros_to_import():
    modules = sorted(name for name in project_modules() if not name.endswith("__main__"))
    done = subprocess.run([sys.executable, "-c", BLOCKED_IMPORT, ",".join(ROS_MODULES), ",".join(modules)],
                          capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    failed = json.loads(done.stdout.splitlines()[-1])
    assert set(failed) == ROS_SHELLS, failed
    assert all("blocked" in why for why in failed.values()), failed
