"""`vpr-import folder`: a posed image folder (route-campus) into a map bag, or with --map into a query bag that
vpr-evaluate reads; every bad CSV and option is refused."""
from __future__ import annotations

import errno
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
from csv import DictReader
from pathlib import Path

import numpy as np
import pytest

from helpers.robot_bag import campus_folder, campus_route
from vpr_msgs_py.bags import read_messages
from vpr_msgs_py.dataset import GROUND_TRUTH_TOPIC, QUERY_COMPRESSED_TOPIC, REFERENCE_TOPIC, query_stamp_ns
from vpr_msgs_py.dataset_bags import read_map_poses, read_query_poses
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.importers.cli import main as import_main
from vpr_voter.stages.geometry import yaw_of


def small_campus(tmp_path: Path, count: int = 12) -> tuple[Path, Path]:
    """The first `count` route-campus images (image_0 ... image_11: text order differs) and a CSV of them."""
    campus = campus_folder()
    folder = tmp_path / "campus"
    folder.mkdir()
    rows = (campus / "data.csv").read_text().splitlines()
    keep = [r for r in rows if int(r.split(",")[0].split("_")[1].split(".")[0]) < count]
    for row in keep:
        shutil.copy(campus / row.split(",")[0], folder)
    csv = tmp_path / "poses.csv"
    csv.write_text("\n".join(keep) + "\n")
    return folder, csv


def nothing_written(out: Path) -> bool:
    return not out.exists() and not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]


def test_the_whole_campus_folder_is_a_posed_map_numbered_by_the_integer_in_each_name(tmp_path):
    campus = campus_folder()
    assert import_main(["folder", str(campus), str(tmp_path / "map"), "--poses", str(campus / "data.csv")]) == 0
    files, route = campus_route()
    found = read_map_poses(tmp_path / "map")
    assert found.reference_set == "route-campus/ref" and found.posed == 72
    for i in (0, 2, 10, 71):
        x, y, z = found.poses[i][:3]
        assert (x, y, z) == pytest.approx((route[i, 0], route[i, 1], 0.0))
        assert yaw_of(found.poses[i][3:])[0] == pytest.approx(math.remainder(route[i, 2], 2 * math.pi))
    data = {m.reference_id: bytes(m.compressed_image.data) for _, _, m in read_messages(tmp_path / "map", [REFERENCE_TOPIC])}
    assert data[2] == (campus / "image_2.png").read_bytes() and data[10] == (campus / "image_10.png").read_bytes()


def test_a_csv_with_a_header_and_full_quaternions_is_read(tmp_path):
    folder, _ = small_campus(tmp_path, 3)
    csv = tmp_path / "q.csv"
    csv.write_text("name,x,y,z,qx,qy,qz,qw\n# a comment\nimage_0.png,1,2,3,0,0,0,1\n\nimage_1.png,4,5,6,0,0,1,0\n"
                   "image_2.png,7,8,9,0,0,0,2\n")
    assert import_main(["folder", str(folder), str(tmp_path / "map"), "--poses", str(csv), "--name", "toy"]) == 0
    found = read_map_poses(tmp_path / "map")
    assert found.reference_set == "toy/ref"
    assert found.poses[1] == pytest.approx((4, 5, 6, 0, 0, 1, 0)) and found.poses[2] == pytest.approx((7, 8, 9, 0, 0, 0, 1))


def test_without_poses_the_map_is_unposed(tmp_path):
    folder, _ = small_campus(tmp_path, 3)
    assert import_main(["folder", str(folder), str(tmp_path / "map")]) == 0
    assert read_map_poses(tmp_path / "map").poses == [None, None, None]


@pytest.mark.parametrize("edit, message", [
    (lambda f, c: c.write_text(c.read_text() + "image_99.png,1,2,3\n"), "row for image_99.png, which is not an image of"),
    (lambda f, c: c.write_text("\n".join(r for r in c.read_text().splitlines() if not r.startswith("image_7.png,"))),
     "image_7.png has no row in"),
    (lambda f, c: c.write_text(c.read_text().replace("image_3.png,", "image_3.png,nan,", 1)), "has 5 fields"),
    (lambda f, c: c.write_text(c.read_text().replace(c.read_text().splitlines()[3].split(",")[1], "nan", 1)),
     "holds NaN or infinity"),
    (lambda f, c: c.write_text(c.read_text() + c.read_text().splitlines()[0] + "\n"), "repeats image_0.png"),
    (lambda f, c: (f / "image_5.png").write_bytes(b"\x89PNG broken"), "image_5.png does not decode"),
])
def test_bad_input_is_an_error_that_names_it_and_nothing_is_written(tmp_path, capsys, edit, message):
    folder, csv = small_campus(tmp_path)
    edit(folder, csv)
    out = tmp_path / "map"
    assert import_main(["folder", str(folder), str(out), "--poses", str(csv)]) == 2
    assert message in capsys.readouterr().err
    assert nothing_written(out)


def test_an_existing_output_is_refused(tmp_path, capsys):
    folder, csv = small_campus(tmp_path, 2)
    (tmp_path / "map").mkdir()
    assert import_main(["folder", str(folder), str(tmp_path / "map"), "--poses", str(csv)]) == 2
    assert "exists already" in capsys.readouterr().err and not any((tmp_path / "map").iterdir())


@pytest.mark.parametrize("link, message", [
    ("image_99.png", "image_99.png is a symbolic link loop"),
    ("missing.png", "image_99.png is a symbolic link to missing.png, which does not exist"),
])
def test_a_symbolic_link_loop_or_dangling_link_is_refused_by_name(tmp_path, capsys, link, message):
    folder, _ = small_campus(tmp_path, 3)
    (folder / "image_99.png").symlink_to(link)
    out = tmp_path / "map"
    assert import_main(["folder", str(folder), str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{folder}/{message}" in err and len(err.strip().splitlines()) == 1 and nothing_written(out)


def test_a_full_disk_while_writing_is_one_line_and_leaves_nothing_behind(tmp_path, monkeypatch, capsys):
    from vpr_msgs_py.bags import BagWriter

    folder, csv = small_campus(tmp_path, 4)

    def full(self, *args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(BagWriter, "write", full)
    out = tmp_path / "maps" / "map"
    assert import_main(["folder", str(folder), str(out), "--poses", str(csv)]) == 2
    err = capsys.readouterr().err
    assert f"cannot write {out}: no space left in {out.parent}" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "maps").exists()


def test_a_killed_import_leaves_a_staging_folder_that_the_next_import_removes(tmp_path):
    """kill -9 runs no cleanup; the next import into the same output removes what the dead run staged,
    and leaves a live run's staging folder and folders it did not write alone."""
    folder, csv = small_campus(tmp_path, 3)
    out = tmp_path / "map"
    killed = subprocess.run([sys.executable, "-c", KILLED_IMPORT, str(out)], capture_output=True, text=True)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".map.importing-")]
    assert len(stale) == 1 and (stale[0] / "map" / "half.mcap").exists()
    foreign = tmp_path / ".map.importing-mine"  # not vpr-import's: no marker
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    live = tmp_path / ".map.importing-live"  # a run still writing: this process
    live.mkdir()
    (live / ".vpr-import").write_text(json.dumps({"written_by": "vpr-import", "host": socket.gethostname(),
                                                  "pid": os.getpid()}))
    assert import_main(["folder", str(folder), str(out), "--poses", str(csv)]) == 0
    assert not stale[0].exists() and (foreign / "notes.txt").exists() and (live / ".vpr-import").exists()
    assert len(read_map_poses(out).poses) == 3


KILLED_IMPORT = """
import os, signal, sys
from vpr_voter.importers.output import staged_bag
with staged_bag(sys.argv[1]) as target:
    target.mkdir()
    (target / "half.mcap").write_bytes(b"half a bag")
    os.kill(os.getpid(), signal.SIGKILL)
"""


# Query bags: `vpr-import folder DIR QUERY_OUT --poses CSV --map MAP --gt-radius R [--gt-angle DEG]`

def campus_half(tmp_path: Path, name: str, parity: int) -> tuple[Path, Path]:
    """A folder of route-campus's images whose number N has N % 2 == parity, and a CSV of their rows."""
    campus = campus_folder()
    folder = tmp_path / name
    folder.mkdir()
    rows = [r for r in (campus / "data.csv").read_text().splitlines()
            if int(r.split(",")[0].split("_")[1].split(".")[0]) % 2 == parity]
    for row in rows:
        shutil.copy(campus / row.split(",")[0], folder)
    csv = tmp_path / f"{name}.csv"
    csv.write_text("\n".join(rows) + "\n")
    return folder, csv


def even_map_odd_queries(tmp_path: Path) -> tuple[Path, Path, Path]:
    """The even images imported as a posed map bag; the odd images' folder and CSV (the later run)."""
    map_folder, map_csv = campus_half(tmp_path, "mapping", 0)
    assert import_main(["folder", str(map_folder), str(tmp_path / "map"), "--poses", str(map_csv),
                        "--name", "campus"]) == 0
    query_folder, query_csv = campus_half(tmp_path, "later", 1)
    return tmp_path / "map", query_folder, query_csv


def csv_route(csv: Path) -> np.ndarray:
    """(N, 3) x, y, yaw of a CSV's rows, ordered by the image number."""
    rows = sorted((r.split(",") for r in csv.read_text().splitlines()),
                  key=lambda r: int(r[0].split("_")[1].split(".")[0]))
    return np.array([[float(v) for v in r[1:4]] for r in rows])


@pytest.mark.slow
def test_a_later_folder_becomes_a_query_bag_whose_ground_truth_is_the_csvs_and_which_evaluates(tmp_path):
    from vpr_voter.evaluation.cli import main as evaluate_main

    map_bag, query_folder, query_csv = even_map_odd_queries(tmp_path)
    queries = tmp_path / "queries"
    assert import_main(["folder", str(query_folder), str(queries), "--poses", str(query_csv), "--map", str(map_bag),
                        "--gt-radius", "5"]) == 0
    map_route, query_route = csv_route(tmp_path / "mapping.csv"), csv_route(query_csv)
    stamps = [query_stamp_ns(i) for i in range(len(query_route))]  # folder images have no stamps: the query grid
    ground = {stamp_to_ns(m.header.stamp): m for _, _, m in read_messages(queries, [GROUND_TRUTH_TOPIC])}
    assert sorted(ground) == stamps
    for q, stamp in enumerate(stamps):
        expected = [k for k in range(len(map_route)) if math.hypot(*(map_route[k, :2] - query_route[q, :2])) <= 5.0]
        assert list(ground[stamp].correct_ids) == expected and ground[stamp].query_index == q
        assert ground[stamp].reference_set == "campus/ref"
    poses = read_query_poses(queries)
    assert sorted(poses) == stamps
    assert np.array([poses[s][:2] for s in stamps]) == pytest.approx(query_route[:, :2])
    yaws = [math.remainder(yaw, 2 * math.pi) for yaw in query_route[:, 2]]
    assert [yaw_of(poses[s][3:])[0] for s in stamps] == pytest.approx(yaws)
    frames = {stamp_to_ns(m.header.stamp): bytes(m.data)
              for _, _, m in read_messages(queries, [QUERY_COMPRESSED_TOPIC])}
    assert sorted(frames) == stamps and frames[stamps[4]] == (query_folder / "image_9.png").read_bytes()
    assert REFERENCE_TOPIC not in {t for t, _, _ in read_messages(queries)}  # the map stays in its own bag

    out = tmp_path / "report"
    assert evaluate_main([str(queries), "--map", str(map_bag), "--techniques", "sad", "--top-k", "1,5",
                          "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["localisation"]["queries_with_pose"] == len(stamps)
    with open(out / "decisions.csv", newline="") as f:
        decisions = [row for row in DictReader(f) if row["rule"] == "plurality"]
    for k in ("1", "5"):
        winners = {int(row["frame"]): int(row["reference_id"]) for row in decisions if row["k"] == k}
        assert sorted(winners) == list(range(len(stamps)))
        # the report's figures against the CSVs: a winner is correct when it lies within 5 m of the query
        errors = [math.hypot(*(map_route[w, :2] - query_route[q, :2])) for q, w in winners.items()]
        within = sum(e <= 5.0 for e in errors) / len(errors)
        for entry in (report["by_k"][k]["rules"]["plurality"], report["by_k"][k]["techniques"]["sad"]):
            assert entry["accuracy"] == pytest.approx(within, abs=1e-6) and entry["accuracy"] > 0
        located = report["localisation"]["by_k"][k]
        assert located["rules"]["plurality"]["recall_within_m"]["5"] == pytest.approx(within, abs=1e-6)
        assert located["rules"]["plurality"]["median_error_m"] == pytest.approx(np.median(errors), abs=1e-4)
        assert located["techniques"]["sad"]["decided"] == len(stamps)
    assert "## Localisation" in (out / "summary.md").read_text()


def test_a_query_far_from_every_map_pose_gets_an_empty_ground_truth_and_a_note(tmp_path, capsys):
    map_bag, query_folder, query_csv = even_map_odd_queries(tmp_path)
    rows = [r if not r.startswith("image_5.png,") else "image_5.png,1000,-1000,0.5"  # off the map: query 2 (1, 3, 5)
            for r in query_csv.read_text().splitlines()]
    query_csv.write_text("\n".join(rows) + "\n")
    queries = tmp_path / "queries"
    capsys.readouterr()
    assert import_main(["folder", str(query_folder), str(queries), "--poses", str(query_csv), "--map", str(map_bag),
                        "--gt-radius", "5"]) == 0
    captured = capsys.readouterr()
    assert f"1 of {len(rows)} queries have no reference within 5.0 m (empty ground truth" in captured.err
    assert f"queries {len(rows)}" in captured.out and "queries without a reference within radius 1" in captured.out
    correct = {m.query_index: list(m.correct_ids) for _, _, m in read_messages(queries, [GROUND_TRUTH_TOPIC])}
    assert correct[2] == [] and all(correct[q] for q in correct if q != 2) and len(correct) == len(rows)


def test_the_ground_truth_angle_narrows_folder_queries_too(tmp_path):
    map_bag, query_folder, query_csv = even_map_odd_queries(tmp_path)
    rows = [r.split(",") for r in query_csv.read_text().splitlines()]
    turned = [f"{n},{x},{y},{float(yaw) + math.pi!r}" for n, x, y, yaw in rows]
    query_csv.write_text("\n".join(turned) + "\n")  # the same places, looking back
    args = ["folder", str(query_folder), "", "--poses", str(query_csv), "--map", str(map_bag), "--gt-radius", "5"]
    assert import_main([*args[:2], str(tmp_path / "any"), *args[3:]]) == 0
    assert import_main([*args[:2], str(tmp_path / "ahead"), *args[3:], "--gt-angle", "30"]) == 0
    anywhere = [len(m.correct_ids) for _, _, m in read_messages(tmp_path / "any", [GROUND_TRUTH_TOPIC])]
    ahead = [len(m.correct_ids) for _, _, m in read_messages(tmp_path / "ahead", [GROUND_TRUTH_TOPIC])]
    assert min(anywhere) >= 1 and max(ahead) == 0


def test_bad_query_options_and_maps_are_refused_before_anything_is_written(tmp_path, capsys):
    from helpers.robot_bag import campus_run

    map_bag, query_folder, query_csv = even_map_odd_queries(tmp_path)
    unposed = tmp_path / "unposed"
    assert import_main(["folder", str(tmp_path / "mapping"), str(unposed)]) == 0
    campus_run(range(0, 6), pose_type="navsat", pose_topic="/fix").write(tmp_path / "gnss_run")
    assert import_main(["route", str(tmp_path / "gnss_run"), str(tmp_path / "gnss_map"), "--images", "/camera/image",
                        "--poses", "/fix"]) == 0
    q = tmp_path / "q"
    later = ["folder", str(query_folder), str(q)]
    poses = ["--poses", str(query_csv)]
    cases = [
        ([*later, *poses, "--map", str(map_bag)], "--map needs --gt-radius"),
        ([*later, *poses, "--gt-radius", "5"], "need --map MAP_BAG"),
        ([*later, *poses, "--gt-angle", "30"], "need --map MAP_BAG"),
        ([*later, *poses, "--map", str(map_bag), "--gt-radius", "0"], "the radius must be > 0"),
        ([*later, *poses, "--map", str(map_bag), "--gt-radius", "-2"], "the radius must be > 0"),
        ([*later, *poses, "--map", str(map_bag), "--gt-radius", "5", "--gt-angle", "200"], "must be in (0, 180]"),
        ([*later, "--map", str(map_bag), "--gt-radius", "5"], "--map needs --poses"),
        ([*later, *poses, "--map", str(unposed), "--gt-radius", "5"], "has no poses"),
        ([*later, *poses, "--map", str(tmp_path / "gnss_map"), "--gt-radius", "5"], "is in an ENU frame of GNSS fixes"),
        ([*later, *poses, "--map", str(tmp_path / "gnss_run"), "--gt-radius", "5"], "not a map"),
        ([*later, *poses, "--map", str(tmp_path / "nowhere"), "--gt-radius", "5"], "nowhere is not a rosbag2 bag"),
        (["folder", str(query_folder), str(map_bag), *poses, "--map", str(map_bag), "--gt-radius", "5"],
         "exists already"),
    ]
    capsys.readouterr()
    for argv, message in cases:
        assert import_main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, (argv, message, err)
        assert nothing_written(q)


def test_a_bad_query_csv_is_refused_as_for_a_map(tmp_path, capsys):
    map_bag, query_folder, query_csv = even_map_odd_queries(tmp_path)
    query_csv.write_text(query_csv.read_text() + "image_99.png,1,2,3\n")
    capsys.readouterr()
    q = tmp_path / "q"
    assert import_main(["folder", str(query_folder), str(q), "--poses", str(query_csv), "--map", str(map_bag),
                        "--gt-radius", "5"]) == 2
    assert "row for image_99.png, which is not an image of" in capsys.readouterr().err and nothing_written(q)


def test_the_help_says_folder_queries_are_stamped_on_a_fixed_grid(capsys):
    with pytest.raises(SystemExit):
        import_main(["folder", "--help"])
    assert "fixed grid" in " ".join(capsys.readouterr().out.split())
