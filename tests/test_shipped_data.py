"""The data the tests read where ../shared is missing (issue 24): the shipped Corridor arrays and bag images are
VPR-Bench's, route-campus is rebuilt from the bundled map bag, the tests that read them run without ../shared,
and the test summary counts the ones that still skip."""
from __future__ import annotations

import csv
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

import helpers.robot_bag as robot_bag
from conftest import (CORRIDOR, CORRIDOR_DATA, PRECOMPUTED, REPO, corridor_images, corridor_jpegs, corridor_matrix,
                      corridor_truth, require_shared)
from vpr_msgs_py.dataset_bags import read_reference_map

pytest_plugins = ["pytester"]


def test_the_shipped_corridor_arrays_are_plain_numbers_with_vpr_benchs_licence():
    for name in ("HOG", "CoHOG"):
        matrix = np.load(CORRIDOR_DATA / f"{name}.npy")  # allow_pickle=False: a pickle would be refused
        assert matrix.shape == (111, 111) and matrix.dtype == np.float32 and np.isfinite(matrix).all()
    truth = corridor_truth()
    assert len(truth) == 111 and all(truth) and all(0 <= i < 111 for row in truth for i in row)
    assert "MIT License" in (CORRIDOR_DATA / "LICENSE-VPR-Bench").read_text()


def test_the_shipped_corridor_arrays_equal_vpr_benchs_files():
    require_shared(PRECOMPUTED)
    for name in ("HOG", "CoHOG"):
        theirs = np.load(PRECOMPUTED / name / "precomputed_data_corrected.npy", allow_pickle=True, encoding="latin1")[3]
        assert np.array_equal(corridor_matrix(name), np.asarray(theirs, np.float32)), name
    rows = np.load(require_shared(CORRIDOR / "ground_truth_new.npy"), allow_pickle=True, encoding="latin1")
    assert [int(r[0]) for r in rows] == list(range(111))
    assert corridor_truth() == [set(int(i) for i in r[1]) for r in rows]


@pytest.mark.parametrize("kind", ["query", "ref"])
def test_the_bundled_corridor_bag_decodes_to_the_original_images(kind):
    files = sorted(require_shared(CORRIDOR / kind).glob("*.jpg"))
    images = corridor_images(kind)
    assert len(images) == len(files) == 111
    assert corridor_jpegs(kind) == tuple(p.read_bytes() for p in files)
    for image, path in zip(images, files):
        assert np.array_equal(image, cv2.imread(str(path))), path


@pytest.fixture
def campus_from_the_bag(monkeypatch, tmp_path):
    """`campus_folder` as on a clone without ../shared (route-campus missing)."""
    monkeypatch.setattr(robot_bag, "CAMPUS", tmp_path / "missing" / "route-campus")
    robot_bag.campus_folder.cache_clear()
    yield robot_bag.campus_folder()
    robot_bag.campus_folder.cache_clear()


def test_without_shared_route_campus_is_the_bundled_maps_72_posed_places(campus_from_the_bag):
    folder = campus_from_the_bag
    assert folder.name == "route-campus" and not robot_bag.campus_is_real()
    files, route = robot_bag.campus_route()
    assert [f.name for f in files] == [f"image_{i}.png" for i in range(72)] and route.shape == (72, 3)
    found = read_reference_map(robot_bag.CAMPUS_MAP)
    poses = np.array(found.poses)
    assert np.allclose(route[:, :2], poses[:, :2], rtol=0, atol=1e-9)
    assert np.allclose(np.cos(route[:, 2] / 2), np.abs(poses[:, 6]), atol=1e-9)  # yaw about z, as the quaternion
    for i in (0, 10, 71):
        assert np.array_equal(cv2.imread(str(files[i]), cv2.IMREAD_COLOR), found.images[i])


def test_the_bags_places_are_route_campus_within_its_interpolation_and_jpeg(campus_from_the_bag):
    real = require_shared(robot_bag.SHARED / "data" / "route-campus")
    rows = sorted(csv.reader(open(real / "data.csv")), key=lambda r: int(r[0].split("_")[1].split(".")[0]))
    truth = np.array([[float(v) for v in r[1:4]] for r in rows])
    files, route = robot_bag.campus_route()
    assert np.abs(route[:, :2] - truth[:, :2]).max() < 0.05
    assert np.abs(np.remainder(route[:, 2] - truth[:, 2] + np.pi, 2 * np.pi) - np.pi).max() < 0.02
    for i in (0, 35, 71):
        ours, theirs = (cv2.imread(str(p)).astype(np.int16) for p in (files[i], real / f"image_{i}.png"))
        assert ours.shape == theirs.shape and np.abs(ours - theirs).mean() < 4.0  # the bag's JPEG, quality 85


SHARED_TESTS = """
import pytest
from conftest import SHARED, require_shared

@pytest.mark.parametrize("n", range(3))
def test_real(n):
    require_shared(SHARED / "data" / "x")

def test_other():
    pytest.skip("for another reason")

def test_plain():
    pass
"""


@pytest.fixture
def suite(pytester):
    pytester.makeconftest((REPO / "tests" / "conftest.py").read_text())
    pytester.makepyfile(test_shared=SHARED_TESTS)
    return pytester


def test_the_summary_counts_the_tests_that_skip_because_shared_is_missing(suite, monkeypatch):
    monkeypatch.setenv("VPR_SHARED", str(suite.path / "nonexistent"))
    result = suite.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=1, skipped=4)
    lines = [line for line in result.outlines if "skipped: " in line and "real datasets" in line]
    assert lines == [f"3 tests skipped: {suite.path / 'nonexistent' / 'data'} (VPR_SHARED) is missing (they read the "
                     "real datasets); CI and a checkout beside shared/ run them"]
    one = suite.runpytest_subprocess("-p", "no:cacheprovider", "-k", "real and 0")
    assert "1 test skipped: " in one.stdout.str()
    monkeypatch.delenv("VPR_SHARED")  # the copied conftest's ../shared: a sibling of pytester's folder's parent
    assert not (suite.path.parent.parent / "shared").exists()
    default = suite.runpytest_subprocess("-p", "no:cacheprovider")
    assert "3 tests skipped: ../shared/data is missing (they read the real datasets)" in default.stdout.str()


def test_the_summary_says_nothing_when_shared_is_there(suite, monkeypatch):
    (suite.path / "shared" / "data" / "x").mkdir(parents=True)
    monkeypatch.setenv("VPR_SHARED", str(suite.path / "shared"))
    result = suite.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=4, skipped=1)
    assert "real datasets" not in result.stdout.str()


FAST_READERS = {  # test file: one test of it that reads route-campus or Corridor
    "test_import_folder.py": "test_the_whole_campus_folder_is_a_posed_map_numbered_by_the_integer_in_each_name",
    "test_import_route.py": "test_keyframes_every_few_metres",
    "test_dataset_bags.py": "test_technique_nodes_load_a_folder_in_the_importers_natural_order",
    "test_import_vprbench.py": "test_an_existing_output_is_refused_and_left_as_it_was",
    "test_techniques.py": "test_hog_agrees_with_vpr_bench",
}


def test_the_route_and_agreement_tests_run_without_shared(tmp_path):
    env = dict(os.environ, VPR_SHARED=str(tmp_path / "nonexistent"))
    tests = [f"{REPO / 'tests' / name}::{test}" for name, test in FAST_READERS.items()]
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", *tests], cwd=REPO,
                         env=env, capture_output=True, text=True, timeout=600)
    passed = run.returncode == 0 and f"{len(tests)} passed" in run.stdout and "skipped" not in run.stdout
    assert passed, run.stdout[-3000:]
