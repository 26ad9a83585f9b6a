"""`vpr-import route`: synthetic robot runs along route-campus (written with rosbags) into a map bag and
a query bag with ground truth from poses; every bad input is refused and nothing is written."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from helpers.robot_bag import campus_folder, campus_run
from vpr_msgs_py.bags import read_messages
from vpr_msgs_py.dataset import (GROUND_TRUTH_TOPIC, MAP_ORIGIN_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC,
                                 REFERENCE_TOPIC)
from vpr_msgs_py.dataset_bags import read_map_poses, read_query_frames, read_query_poses
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.importers.cli import main as import_main
from vpr_voter.stages.geometry import rotation_angle

MAP_IMAGES = range(0, 24)
ROUTE = ["--images", "/camera/image", "--poses", "/odom"]


def nothing_written(out: Path) -> bool:
    return not out.exists() and not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]


def make_map(tmp_path: Path, **options) -> tuple[Path, np.ndarray, np.ndarray]:
    run = campus_run(MAP_IMAGES, **options)
    stamps, truth = run.write(tmp_path / "run1")
    args = ["--images", run.image_topic, "--poses", run.pose_topic, "--name", "campus"]
    assert import_main(["route", str(tmp_path / "run1"), str(tmp_path / "map"), *args]) == 0
    return tmp_path / "map", stamps, truth


def test_a_mapping_run_becomes_a_posed_map_with_its_stamps_and_no_idle_gap(tmp_path):
    bag, stamps, truth = make_map(tmp_path)
    found = read_map_poses(bag)
    assert found.reference_set == "campus/ref" and found.frame_id == "map" and found.posed == len(MAP_IMAGES)
    poses = np.array(found.poses)
    assert np.abs(poses[:, :3] - truth[:, :3]).max() < 0.1  # interpolated between 20 Hz odometry samples
    assert rotation_angle(poses[:, 3:], truth[:, 3:]).max() < 0.02
    messages = list(read_messages(bag, [REFERENCE_TOPIC]))
    assert [stamp_to_ns(m.header.stamp) for _, _, m in messages] == stamps.tolist()  # original stamps
    log = [t for _, t, _ in messages]
    assert np.diff(log).max() <= 1_000_000 and log[0] == stamps[0]  # logged 1 ms apart: plays at once


@pytest.mark.parametrize("pose_type, image_type, storage", [
    ("posestamped", "raw", "sqlite3"), ("posecov", "compressed", "mcap"), ("navsat", "compressed", "sqlite3")])
def test_every_pose_type_image_type_and_storage_is_read(tmp_path, pose_type, image_type, storage):
    bag, _, truth = make_map(tmp_path, pose_type=pose_type, image_type=image_type, storage=storage, pose_rate=7.0,
                             pose_topic="/pose")
    found = read_map_poses(bag)
    poses = np.array(found.poses)
    if pose_type == "navsat":  # ENU around the first fix: the route shifted by its first point
        assert found.origin is not None and [t for t, _, _ in read_messages(bag, [MAP_ORIGIN_TOPIC])]
        assert np.abs(poses[:, :2] - (truth[:, :2] - truth[0, :2])).max() < 0.3
    else:
        assert np.abs(poses[:, :3] - truth[:, :3]).max() < 0.3
        assert rotation_angle(poses[:, 3:], truth[:, 3:]).max() < 0.05
    image = next(m for _, _, m in read_messages(bag, [REFERENCE_TOPIC]))
    assert (len(image.image.data) > 0) == (image_type == "raw")
    assert (len(image.compressed_image.data) > 0) == (image_type != "raw")


def test_keyframes_every_few_metres(tmp_path):
    run = campus_run(MAP_IMAGES)
    run.write(tmp_path / "run1")
    assert import_main(["route", str(tmp_path / "run1"), str(tmp_path / "map"), *ROUTE, "--keyframe-distance", "7"]) == 0
    poses = np.array(read_map_poses(tmp_path / "map").poses)
    steps = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1)
    assert 4 <= len(poses) < len(MAP_IMAGES) / 2 and steps.min() >= 7.0


def test_images_outside_the_poses_are_dropped_and_counted(tmp_path, capsys):
    run = campus_run(MAP_IMAGES, pose_margin=(-2.5, -1.5))  # poses start 2.5 s after the first image
    run.write(tmp_path / "run1")
    assert import_main(["route", str(tmp_path / "run1"), str(tmp_path / "map"), *ROUTE]) == 0
    captured = capsys.readouterr()
    assert "5 images outside the poses' span were dropped (3 before the first pose, 2 after the last)" in captured.err
    assert "references 19" in captured.out and read_map_poses(tmp_path / "map").posed == len(MAP_IMAGES) - 5


def test_a_later_run_becomes_queries_with_ground_truth_from_poses(tmp_path):
    bag, _, map_truth = make_map(tmp_path)
    run = campus_run(range(1, 24, 2), second_visit=True, offset=(1.0, -0.5), image_type="raw", pose_type="posecov",
                     pose_topic="/amcl_pose", pose_rate=5.0, start_ns=1_800_000_000 * 10**9)
    stamps, truth = run.write(tmp_path / "run2")
    out = tmp_path / "queries"
    assert import_main(["route", str(tmp_path / "run2"), str(out), "--images", "/camera/image", "--poses", "/amcl_pose",
                        "--map", str(bag), "--gt-radius", "5"]) == 0
    ground = {stamp_to_ns(m.header.stamp): m for _, _, m in read_messages(out, [GROUND_TRUTH_TOPIC])}
    assert sorted(ground) == stamps.tolist()  # the robot's own stamps
    for q, stamp in enumerate(stamps):
        expected = [i for i in range(len(map_truth)) if math.hypot(*(map_truth[i, :2] - truth[q, :2])) <= 5.0]
        assert list(ground[stamp].correct_ids) == expected and ground[stamp].query_index == q
        assert ground[stamp].reference_set == "campus/ref"
    poses = read_query_poses(out)
    assert np.abs(np.array([poses[s][:3] for s in stamps]) - truth[:, :3]).max() < 0.4
    frames = read_query_frames(out)
    assert [f.stamp_ns for f in frames] == stamps.tolist() and frames[0].image.shape == (240, 426, 3)
    topics = {t for t, _, _ in read_messages(out)}
    assert QUERY_TOPIC in topics and QUERY_COMPRESSED_TOPIC not in topics  # raw images stay raw
    log = sorted(t for _, t, _ in read_messages(out))
    assert np.diff(log).max() <= 2 * 10**9  # the run's own 1 image per second: no idle gap


def test_the_ground_truth_angle_narrows_the_correct_references(tmp_path):
    bag, _, _ = make_map(tmp_path)
    run = campus_run(range(0, 24, 3), second_visit=True, start_ns=1_800_000_000 * 10**9)
    run.waypoints[:, 2] += math.pi  # the same places, looking back
    run.write(tmp_path / "run2")
    args = ["route", str(tmp_path / "run2"), "", *ROUTE, "--map", str(bag), "--gt-radius", "5"]
    assert import_main([*args[:2], str(tmp_path / "any"), *args[3:]]) == 0
    assert import_main([*args[:2], str(tmp_path / "ahead"), *args[3:], "--gt-angle", "30"]) == 0
    anywhere = [len(m.correct_ids) for _, _, m in read_messages(tmp_path / "any", [GROUND_TRUTH_TOPIC])]
    ahead = [len(m.correct_ids) for _, _, m in read_messages(tmp_path / "ahead", [GROUND_TRUTH_TOPIC])]
    assert min(anywhere) >= 1 and max(ahead) == 0


def test_gnss_queries_are_converted_around_the_maps_origin(tmp_path):
    bag, _, _ = make_map(tmp_path, pose_type="navsat", pose_topic="/fix")
    run = campus_run(range(10, 20), second_visit=True, pose_type="navsat", pose_topic="/fix", start_ns=1_800_000_000 * 10**9)
    run.write(tmp_path / "run2")
    out = tmp_path / "queries"
    assert import_main(["route", str(tmp_path / "run2"), str(out), "--images", "/camera/image", "--poses", "/fix",
                        "--map", str(bag), "--gt-radius", "2"]) == 0
    correct = [list(m.correct_ids) for _, _, m in read_messages(out, [GROUND_TRUTH_TOPIC])]
    assert correct == [[i] for i in range(10, 20)]  # each query at its map place, not around its own first fix


def bad_pose(i, msg):
    if i == 30:
        msg.pose.pose.position.x = float("nan")
    return msg


def bad_image(i, msg):
    if i == 3:
        msg.data = np.frombuffer(b"\xff\xd8 not really a jpeg", np.uint8)
    return msg


@pytest.mark.parametrize("options, args, message", [
    ({}, ["--images", "/camera/missing", "--poses", "/odom"],
     "has no topic /camera/missing (--images); its topics of a fitting type: /camera/image (sensor_msgs/msg/CompressedImage)"),
    ({}, ["--images", "/camera/image", "--poses", "/camera/image"],
     "--poses /camera/image is sensor_msgs/msg/CompressedImage"),
    ({"pose_margin": (-9.0, 5.0)}, ROUTE, "no image of /camera/image lies within the poses of /odom"),
    ({"extra": {"pose": bad_pose}}, ROUTE, "/odom message 30 (stamp"),
    ({"extra": {"image": bad_image}}, ROUTE, "image 3 on /camera/image (stamp"),
])
def test_bad_robot_bags_are_errors_that_name_the_problem_and_nothing_is_written(tmp_path, capsys, options, args, message):
    campus_run(range(0, 8), **options).write(tmp_path / "run1")
    out = tmp_path / "map"
    assert import_main(["route", str(tmp_path / "run1"), str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert nothing_written(out)


def test_bad_options_and_maps_are_refused_before_anything_is_written(tmp_path, capsys):
    bag, _, _ = make_map(tmp_path)
    campus_run(range(0, 8), pose_type="navsat", pose_topic="/fix", start_ns=1_800_000_000 * 10**9).write(tmp_path / "run2")
    run2 = ["route", str(tmp_path / "run2"), str(tmp_path / "q")]
    cases = [
        ([*run2, "--images", "/camera/image", "--poses", "/fix", "--map", str(bag), "--gt-radius", "0"], "the radius must be > 0"),
        ([*run2, "--images", "/camera/image", "--poses", "/fix", "--map", str(bag), "--gt-radius", "-2"], "the radius must be > 0"),
        ([*run2, "--images", "/camera/image", "--poses", "/fix", "--map", str(bag)], "--map needs --gt-radius"),
        ([*run2, "--images", "/camera/image", "--poses", "/fix", "--gt-radius", "5"], "need --map MAP_BAG"),
        ([*run2, "--images", "/camera/image", "--poses", "/fix", "--map", str(bag), "--gt-radius", "5"],
         "holds GNSS fixes, but the map"),
        ([*run2, "--images", "/camera/image", "--poses", "/fix", "--keyframe-distance", "-1"], "must be >= 0"),
        (["route", str(tmp_path / "run2"), str(bag), "--images", "/camera/image", "--poses", "/fix"], "exists already"),
        ([*run2, "--images", "/camera/image", "--poses", "/fix", "--map", str(tmp_path / "run2"), "--gt-radius", "5"],
         "not a map"),
    ]
    for argv, message in cases:
        assert import_main(argv) == 2, argv
        assert message in capsys.readouterr().err, (argv, message)
        assert nothing_written(tmp_path / "q")
    unposed = tmp_path / "unposed"
    assert import_main(["folder", str(campus_folder()), str(unposed)]) == 0
    assert import_main([*run2, "--images", "/camera/image", "--poses", "/fix", "--map", str(unposed), "--gt-radius", "5"]) == 2
    assert "has no poses" in capsys.readouterr().err and nothing_written(tmp_path / "q")


def test_a_ros1_bag_is_read_too(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    from helpers.robot_bag import campus_route

    store = get_typestore(Stores.ROS1_NOETIC)
    T = store.types
    files, route = campus_route()

    def header(t):
        return T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
                                        frame_id="map")

    records = []
    with Writer(tmp_path / "run.bag") as writer:
        camera = writer.add_connection("/cam", "sensor_msgs/msg/CompressedImage", typestore=store)
        pose = writer.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=store)
        for i in range(4):
            t = 10**18 + i * 10**9
            x, y, yaw = route[i]
            for dt in (-300_000_000, 300_000_000):  # poses 0.3 s around each image, at the image's place
                place = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                                                                 w=math.cos(yaw / 2)))
                msg = T["geometry_msgs/msg/PoseStamped"](header=header(t + dt), pose=place)
                records.append((t + dt, pose, store.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped")))
            msg = T["sensor_msgs/msg/CompressedImage"](header=header(t), format="png", data=np.frombuffer(files[i].read_bytes(), np.uint8))
            records.append((t, camera, store.serialize_ros1(msg, "sensor_msgs/msg/CompressedImage")))
        for t, connection, data in sorted(records, key=lambda r: r[0]):
            writer.write(connection, t, data)
    assert import_main(["route", str(tmp_path / "run.bag"), str(tmp_path / "map"), "--images", "/cam", "--poses", "/pose"]) == 0
    found = read_map_poses(tmp_path / "map")
    assert found.reference_set == "run/ref" and np.allclose(np.array(found.poses)[:, :2], route[:4, :2])
