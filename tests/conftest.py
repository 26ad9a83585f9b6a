"""Shared fixtures: paths to the repository and to ../shared data, and an isolated ROS environment.

../shared (the repository's sibling; the environment variable VPR_SHARED names another folder) holds the real
datasets. Tests that need them skip through `require_shared` when it is missing, and the test summary says
how many did. Corridor's images, ground truth and the HOG and CoHOG matrices also come with the repository
(bags/corridor, tests/data/vpr-bench-corridor): `corridor_images`, `corridor_jpegs`, `corridor_truth`,
`corridor_matrix`.
"""
from __future__ import annotations

import functools
import itertools
import os
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("VPR_SHARED") or REPO.parent / "shared")
CORRIDOR = SHARED / "data" / "vpr-bench" / "corridor"
PRECOMPUTED = SHARED / "data" / "vpr-bench" / "precomputed" / "corridor"
VENV = REPO / ".venv"
BAGS = REPO / "bags"
TEST_DATA = REPO / "tests" / "data"
CORRIDOR_DATA = TEST_DATA / "vpr-bench-corridor"  # made by tools/extract_test_data.py
SHARED_MISSING = "../shared is read by the tests"  # the tail of every `require_shared` skip reason

# ROS_DOMAIN_ID 1..101: the ids whose DDS ports lie below Linux's ephemeral range (ROS 2's advice). Each
# test takes the next one, from a start that depends on the process, wrapping around within the range.
_domains = (1 + (os.getpid() * 7 + n) % 101 for n in itertools.count())


@pytest.fixture(autouse=True, scope="session")
def _descriptor_cache_of_this_run(tmp_path_factory):
    """The tests' descriptor caches live in this run's temporary folder, never in the user's ~/.cache."""
    old = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("xdg-cache"))
    yield
    if old is None:
        os.environ.pop("XDG_CACHE_HOME", None)
    else:
        os.environ["XDG_CACHE_HOME"] = old


@pytest.fixture(autouse=True, scope="session")
def _one_voting_loop_for_every_rule():
    """The tests use every rule in one process: one loop over them all (compiled once, cached by `make test`'s
    warm-up), not one loop per rule as a process using a few rules has (`voting.decide_together`)."""
    from vpr_voter.voting.rules import DRIVERS, RULES
    from vpr_voter.voting.vote import decide_together

    decide_together(RULES, DRIVERS)


def have_rclpy() -> bool:
    try:
        import rclpy  # noqa: F401
        import vpr_msgs.msg  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for ROS child processes: its own ROS_DOMAIN_ID, discovery on localhost only."""
    if not have_rclpy():
        pytest.skip("needs rclpy and vpr_msgs: run through `make test`")
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(next(_domains))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        p for p in [str(Path(sys.prefix)), env.get("AMENT_PREFIX_PATH", "")] if p
    )
    return env


@pytest.fixture
def in_domain(ros_env, monkeypatch):
    """Put this test process in the same isolated domain as `ros_env` (set before rclpy.init)."""
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    return ros_env


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`make test` runs two workers), every test of a ROS graph (marked `ros`, or in a
    domain of its own) runs in one worker, one after another: they take ROS domains in turn, and two
    graphs never compete for the cores' timing; the other tests share the second worker."""
    for item in items:
        if item.get_closest_marker("ros") or "in_domain" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("ros"))


def require_shared(path: Path) -> Path:
    """`path` under ../shared, or a skip that the test summary counts."""
    if not path.exists():
        pytest.skip(f"{path} is missing ({SHARED_MISSING})")
    return path


@pytest.hookimpl(wrapper=True)
def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """One line in the test summary when tests skipped because ../shared/data is missing (counted by reason)."""
    result = yield
    skipped = [r for r in terminalreporter.stats.get("skipped", []) if SHARED_MISSING in str(r.longrepr)]
    if skipped:
        where = "../shared/data" if SHARED == REPO.parent / "shared" else f"{SHARED / 'data'} (VPR_SHARED)"
        tests = "test" if len(skipped) == 1 else "tests"
        terminalreporter.write_line(f"{len(skipped)} {tests} skipped: {where} is missing (they read the real "
                                    "datasets); CI and a checkout beside shared/ run them")
    return result


def corridor_truth() -> list[set[int]]:
    """Corridor's ground truth: per query, the reference ids that count as correct (VPR-Bench's, shipped)."""
    rows = np.load(CORRIDOR_DATA / "ground_truth.npy")
    return [set(int(i) for i in row[row >= 0]) for row in rows]


def corridor_matrix(technique: str) -> np.ndarray:
    """VPR-Bench's (query, reference) similarity matrix of `technique` (HOG or CoHOG) on Corridor, float32."""
    return np.load(CORRIDOR_DATA / f"{technique}.npy")


@functools.cache
def _corridor_images(kind: str) -> tuple[np.ndarray, ...]:
    from vpr_msgs_py.dataset_bags import read_query_frames, read_reference_map

    bag = BAGS / "corridor"
    return tuple(read_reference_map(bag).images if kind == "ref" else [f.image for f in read_query_frames(bag)])


@functools.cache
def corridor_jpegs(kind: str) -> tuple[bytes, ...]:
    """Corridor's "query" or "ref" JPEG files' bytes in index order, as the bundled bags/corridor holds them."""
    from vpr_msgs_py.bags import read_messages
    from vpr_msgs_py.dataset import QUERY_COMPRESSED_TOPIC, REFERENCE_TOPIC
    from vpr_msgs_py.stamps import stamp_to_ns

    topic = REFERENCE_TOPIC if kind == "ref" else QUERY_COMPRESSED_TOPIC
    messages = [m for _, _, m in read_messages(BAGS / "corridor", [topic])]
    if kind == "ref":
        return tuple(bytes(m.compressed_image.data) for m in sorted(messages, key=lambda m: m.reference_id))
    return tuple(bytes(m.data) for m in sorted(messages, key=lambda m: stamp_to_ns(m.header.stamp)))


def corridor_images(kind: str) -> list[np.ndarray]:
    """Corridor's "query" or "ref" images in index order, decoded from the bundled bags/corridor (the original
    JPEG files' bytes); copies, so a test may change them."""
    return [image.copy() for image in _corridor_images(kind)]
