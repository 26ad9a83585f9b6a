"""Readers of the dataset bags (either layout), and the bundled bags: each plays without an idle gap."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from helpers.robot_bag import campus_folder
from vpr_msgs_py.bags import BagError, read_messages
from vpr_msgs_py.dataset import REFERENCE_TOPIC, image_order
from vpr_msgs_py.dataset_bags import (read_map_poses, read_query_frames, read_query_poses, read_reference_map,
                                      read_reference_poses)

BAGS = REPO / "bags"
CAMPUS_MAP, CAMPUS_QUERIES = BAGS / "campus" / "map", BAGS / "campus" / "queries"


def bundled_bags():
    return sorted(p.parent for p in BAGS.rglob("metadata.yaml"))


def test_every_bundled_bag_plays_without_an_idle_gap():
    """ros2 bag play sleeps through gaps in log time: the old Corridor bag had ~3 years between map and queries."""
    assert {p.relative_to(BAGS).as_posix() for p in bundled_bags()} >= {"corridor", "corridor_ballots", "campus/map",
                                                                         "campus/queries"}
    for bag in bundled_bags():
        log = np.array(sorted(t for _, t, _ in read_messages(bag)), np.int64)
        assert np.diff(log).max() <= 2_000_000_000, bag  # campus queries: the robot's 2 s between images


def test_reference_poses_are_read_without_decoding_any_image(monkeypatch):
    import cv2

    from vpr_msgs_py import images

    def refuse(*args, **kwargs):
        raise AssertionError("an image was decoded")

    for module, name in [(images, "decode_compressed"), (images, "decode_image"), (cv2, "imdecode")]:
        monkeypatch.setattr(module, name, refuse)
    poses = read_reference_poses(CAMPUS_MAP)
    assert len(poses) == 72 and all(p is not None and len(p) == 7 for p in poses)
    assert read_map_poses(CAMPUS_MAP).reference_set == "campus/ref"
    assert read_reference_poses(BAGS / "corridor") == [None] * 111


def test_either_layout_gives_the_map_and_the_queries():
    combined = read_reference_map(BAGS / "corridor")
    apart = read_reference_map(CAMPUS_MAP)
    assert len(combined.images) == 111 and combined.reference_set == "corridor/ref" and combined.poses == [None] * 111
    assert len(apart.images) == 72 and apart.images[0].shape == (240, 426, 3) and apart.poses[5] is not None
    assert len(read_query_frames(BAGS / "corridor")) == 111
    queries = read_query_frames(CAMPUS_QUERIES)
    poses = read_query_poses(CAMPUS_QUERIES)
    assert len(queries) == 36 and sorted(poses) == [f.stamp_ns for f in queries]
    assert read_query_poses(BAGS / "corridor") == {}


def test_a_map_bag_is_not_played_as_queries_and_a_ballots_bag_is_not_a_map():
    from vpr_voter.graph.player import query_frames

    with pytest.raises(BagError, match="is a map bag .* play or evaluate a query bag"):
        query_frames(CAMPUS_MAP)
    with pytest.raises(BagError, match="no reference images on /vpr/reference/image: it is not a map"):
        read_map_poses(BAGS / "corridor_ballots")


def test_technique_nodes_load_a_folder_in_the_importers_natural_order(tmp_path):
    from vpr_technique_nodes.reference import load_reference

    campus = campus_folder()
    for i in range(12):
        shutil.copy(campus / f"image_{i}.png", tmp_path)
    refs = load_reference(tmp_path)
    import cv2

    assert np.array_equal(refs.images[10], cv2.imread(str(campus / "image_10.png"), cv2.IMREAD_COLOR))
    assert np.array_equal(refs.images[2], cv2.imread(str(campus / "image_2.png"), cv2.IMREAD_COLOR))


def test_natural_order_of_names():
    assert image_order(["10.jpg", "2.jpg", "0.jpg"]) == (["0.jpg", "2.jpg", "10.jpg"], True)
    assert image_order(["image_10.png", "image_9.png"]) == (["image_9.png", "image_10.png"], True)
    assert image_order(["cam2_0010.jpg", "cam2_0009.jpg"]) == (["cam2_0009.jpg", "cam2_0010.jpg"], True)
    assert image_order(["b.jpg", "a.jpg", "1.jpg"]) == (["1.jpg", "a.jpg", "b.jpg"], False)


def test_a_map_with_a_gap_in_its_ids_is_refused(tmp_path):
    from vpr_msgs_py.bags import BagWriter

    with BagWriter(tmp_path / "gappy") as bag:
        for _, t, msg in read_messages(CAMPUS_MAP, [REFERENCE_TOPIC]):
            if msg.reference_id != 3:
                bag.write(REFERENCE_TOPIC, "vpr_msgs/msg/ReferenceImage", msg, t)
    with pytest.raises(BagError, match=r"reference ids are not 0..70 \(missing e.g. \[3\]\)"):
        read_reference_poses(tmp_path / "gappy")


def test_the_campus_demo_runs_techniques_and_the_voter_on_the_bundled_posed_map():
    from vpr_voter.graph.config import build, load_config

    graph = build(load_config(REPO / "src/vpr_voter/launch/campus.yaml"), REPO)
    nodes = [*graph.techniques, graph.voter]
    assert {Path(n.parameters["reference"]).resolve() for n in nodes} == {CAMPUS_MAP.resolve()}
    assert graph.voter.parameters["map_frame"] == "map" and graph.voter.parameters["pose_candidates"] == 5
    assert read_map_poses(CAMPUS_MAP).posed == 72
