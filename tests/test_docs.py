"""The documentation: the README a newcomer reads to the end, docs/ one file per subject, links that
resolve, and the ROS 2 interface section that is what the nodes declare (rendered from their tables)."""
import configparser
import re
import subprocess
import sys

import pytest

from conftest import REPO
from vpr_voter.graph.interface_docs import BEGIN, END, section

README = REPO / "README.md"
INTERFACE = REPO / "docs" / "ros-interface.md"
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_the_ros_interface_section_is_the_nodes_tables():
    """Run `python -m vpr_voter.graph.interface_docs docs/ros-interface.md` when a parameter, topic or
    diagnostic changes."""
    text = INTERFACE.read_text()
    start, end = text.find(BEGIN), text.find(END)
    assert 0 <= start < end, "docs/ros-interface.md lacks the generated ROS 2 interface section"
    assert text[start:end + len(END)] == section()


def test_every_parameter_of_both_nodes_is_documented():
    from vpr_technique_nodes.technique_interface import COMMON_PARAMETERS
    from vpr_voter.node.interface import VOTER_PARAMETERS

    text = INTERFACE.read_text()
    assert all(f"| `{p.name}` |" in text for p in VOTER_PARAMETERS + COMMON_PARAMETERS)


def test_the_readme_is_short_and_names_every_executable():
    text = README.read_text()
    assert len(text.splitlines()) <= 250, "README.md is for a newcomer: move details to docs/"
    setup = configparser.ConfigParser()
    setup.read(REPO / "setup.cfg")
    scripts = [line.split("=")[0].strip() for line in setup["options.entry_points"]["console_scripts"].splitlines()
               if line.strip()]
    assert scripts and all(f"`{name}" in text for name in scripts), [n for n in scripts if f"`{n}" not in text]


def test_every_relative_link_of_the_readme_and_docs_resolves():
    pages = [README, *sorted((REPO / "docs").glob("*.md"))]
    broken = []
    for page in pages:
        for target in LINK.findall(page.read_text()):
            if re.match(r"[a-z]+://", target) or target.startswith("#"):
                continue
            if not (page.parent / target.split("#")[0]).exists():
                broken.append(f"{page.relative_to(REPO)} -> {target}")
    assert not broken, broken


def readme_python_block() -> str:
    text = README.read_text()
    start = text.index("```python\n") + len("```python\n")
    return text[start:text.index("```", start)]


@pytest.mark.ros
@pytest.mark.slow
def test_the_readmes_python_stand_ins_for_the_ros2_cli_work_against_a_live_voter(in_domain, tmp_path):
    """The README's param set, lifecycle set and topic echo, run as written in a process of their own."""
    from helpers.graph import Graph

    script = tmp_path / "cli.py"
    script.write_text(readme_python_block() + """
from diagnostic_msgs.msg import DiagnosticArray
assert param_set("/voter", "rule", "borda").successful
assert not param_set("/voter", "rule", "nope").successful
assert lifecycle_set("/voter", "deactivate") and lifecycle_set("/voter", "activate")
assert any(s.name.startswith("/voter") for a in echo("/diagnostics", DiagnosticArray, 3) for s in a.status)
print("cli ok")
""")
    graph = Graph(in_domain, tmp_path)
    try:
        graph.voter("voter")
        done = subprocess.run([sys.executable, str(script)], env=in_domain, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0 and "cli ok" in done.stdout, done.stdout + done.stderr + graph.log("voter")
        assert "rule borda" in graph.log("voter") or graph.procs["voter"].poll() is None
    finally:
        graph.stop_all()
