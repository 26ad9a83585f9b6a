"""`vpr-import dataset` and `vpr-import ballots`: natural order, validation before writing, atomic output,
and the bag layout that plays without idle gaps."""
from __future__ import annotations

import errno
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import CORRIDOR, PRECOMPUTED, SHARED, corridor_jpegs, require_shared
from vpr_msgs_py.bags import read_messages
from vpr_msgs_py.dataset import (GROUND_TRUTH_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC, REFERENCE_TOPIC,
                                 query_stamp_ns)
from vpr_voter.importers.cli import main as import_main

NORDLAND = SHARED / "data" / "nordland"


def bag_contents(bag: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for topic, log_ns, msg in read_messages(bag):
        out.setdefault(topic, []).append((log_ns, msg))
    return out


def small_dataset(tmp_path: Path, names: list[str], truth_rows=None) -> Path:
    """A VPR-Bench-like folder from Corridor's first images, under `names` (queries and references)."""
    source = corridor_jpegs("query")  # the original JPEG files, from bags/corridor
    root = tmp_path / "toy"
    for kind in ("query", "ref"):
        (root / kind).mkdir(parents=True)
        for name, data in zip(names, source):
            (root / kind / name).write_bytes(data)
    rows = truth_rows if truth_rows is not None else [[i] for i in range(len(names))]
    truth = np.empty((len(rows), 2), dtype=object)
    for q, row in enumerate(rows):
        truth[q, 0], truth[q, 1] = q, np.array(row)
    np.save(root / "ground_truth_new.npy", truth, allow_pickle=True)
    return root


def nothing_written(out: Path) -> bool:
    return not out.exists() and not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]


def test_unpadded_names_are_read_in_natural_order_so_each_query_meets_its_own_ground_truth(tmp_path):
    """Nordland's 0.jpg ... 999.jpg: text order would put 100.jpg at index 2 and pair it with row 2."""
    dataset = require_shared(NORDLAND)
    assert import_main(["dataset", str(dataset), str(tmp_path / "nordland")]) == 0
    contents = bag_contents(tmp_path / "nordland")
    queries = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for _, m in contents[QUERY_COMPRESSED_TOPIC]}
    references = {m.reference_id: m for _, m in contents[REFERENCE_TOPIC]}
    truth = {m.query_index: m for _, m in contents[GROUND_TRUTH_TOPIC]}
    for index in (2, 10, 11, 100, 999):
        assert bytes(queries[query_stamp_ns(index)].data) == (dataset / "query" / f"{index}.jpg").read_bytes(), index
        assert bytes(references[index].compressed_image.data) == (dataset / "ref" / f"{index}.jpg").read_bytes(), index
    assert list(truth[2].correct_ids) == [1, 2, 3] and list(truth[999].correct_ids) == [998, 999]


def test_names_without_numbers_keep_text_order_and_the_importer_says_so(tmp_path, capsys):
    dataset = small_dataset(tmp_path, ["b.jpg", "a.jpg", "c.jpg"])
    assert import_main(["dataset", str(dataset), str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "some names hold no number" in err and "keep text order" in err
    refs = {m.reference_id: bytes(m.compressed_image.data) for _, m in bag_contents(tmp_path / "out")[REFERENCE_TOPIC]}
    assert refs[0] == (dataset / "ref" / "a.jpg").read_bytes()


def test_the_map_plays_just_before_the_queries_without_an_idle_gap(tmp_path):
    dataset = small_dataset(tmp_path, [f"{i}.jpg" for i in range(12)])
    assert import_main(["dataset", str(dataset), str(tmp_path / "out")]) == 0
    log = sorted(t for topic, t, _ in read_messages(tmp_path / "out"))
    refs = sorted(t for topic, t, _ in read_messages(tmp_path / "out", [REFERENCE_TOPIC]))
    queries = sorted(t for topic, t, _ in read_messages(tmp_path / "out", [QUERY_COMPRESSED_TOPIC]))
    assert max(np.diff(log)) <= 100_000_000  # 0.1 s, the query period (it was ~3 years)
    assert refs[-1] < queries[0] == query_stamp_ns(0)  # the map first, queries still on the grid


@pytest.mark.parametrize("raw", [False, True])
def test_an_unreadable_image_is_an_error_and_nothing_is_written(tmp_path, capsys, raw):
    dataset = small_dataset(tmp_path, [f"{i}.jpg" for i in range(6)])
    (dataset / "query" / "4.jpg").write_bytes(b"not a jpeg")
    out = tmp_path / "out"
    assert import_main(["dataset", str(dataset), str(out)] + (["--raw"] if raw else [])) == 2
    assert "4.jpg does not decode as an image" in capsys.readouterr().err
    assert nothing_written(out)


def test_ground_truth_naming_a_reference_beyond_the_map_is_an_error(tmp_path, capsys):
    dataset = small_dataset(tmp_path, [f"{i}.jpg" for i in range(4)], truth_rows=[[0], [1], [2, 9], [3]])
    out = tmp_path / "out"
    assert import_main(["dataset", str(dataset), str(out)]) == 2
    assert "row 2 names reference id 9, but the map has 4 references" in capsys.readouterr().err
    assert nothing_written(out)


def test_ballots_refuse_top_k_0_and_ground_truth_beyond_the_matrices(tmp_path, capsys):
    precomputed = require_shared(PRECOMPUTED)
    out = tmp_path / "ballots"
    assert import_main(["ballots", str(precomputed), str(out), "--top-k", "0", "--techniques", "HOG"]) == 2
    assert "--top-k 0" in capsys.readouterr().err and nothing_written(out)
    bad = np.load(CORRIDOR / "ground_truth_new.npy", allow_pickle=True, encoding="latin1")
    bad[5, 1] = np.array([111])
    np.save(tmp_path / "gt.npy", bad, allow_pickle=True)
    assert import_main(["ballots", str(precomputed), str(out), "--techniques", "HOG", "--ground-truth",
                        str(tmp_path / "gt.npy")]) == 2
    assert "row 5 names reference id 111, but the map has 111 references" in capsys.readouterr().err
    assert nothing_written(out)


def test_an_existing_output_is_refused_and_left_as_it_was(tmp_path, capsys):
    dataset = small_dataset(tmp_path, [f"{i}.jpg" for i in range(3)])
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    assert import_main(["dataset", str(dataset), str(out)]) == 2
    assert "exists already" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


def test_a_full_disk_while_writing_is_one_line_and_leaves_nothing_behind(tmp_path, monkeypatch, capsys):
    from vpr_msgs_py.bags import BagWriter

    dataset = small_dataset(tmp_path, [f"{i}.jpg" for i in range(6)])
    original, written = BagWriter.write, []

    def failing(self, *args):
        written.append(args[0])
        if len(written) == 8:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return original(self, *args)

    monkeypatch.setattr(BagWriter, "write", failing)
    out = tmp_path / "deep" / "out"
    assert import_main(["dataset", str(dataset), str(out)]) == 2
    err = capsys.readouterr().err
    assert f"cannot write {out}: no space left in {out.parent}" in err and len(err.strip().splitlines()) == 1
    assert len(written) == 8 and not (tmp_path / "deep").exists()


def test_a_full_tmpfs_is_one_line_and_leaves_nothing_behind(tmp_path, capsys):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    dataset = small_dataset(tmp_path, [f"{i}.jpg" for i in range(12)])
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (no CAP_SYS_ADMIN)")
    try:
        assert sum(p.stat().st_size for p in dataset.rglob("*.jpg")) > 64 * 1024  # it cannot fit
        out = disk / "out"
        assert import_main(["dataset", str(dataset), str(out)]) == 2
        err = capsys.readouterr().err
        assert f"cannot write {out}: no space left in {disk}" in err and len(err.strip().splitlines()) == 1
        assert list(disk.iterdir()) == []
    finally:
        subprocess.run(["umount", "--lazy", str(disk)], check=True)  # even while a failed run holds a file open


@pytest.mark.parametrize("names", [["9.750.jpg", "12.250.jpg", "12.500.jpg", "100.125.jpg"],
                                   ["1.9.jpg", "1.95.jpg", "2.05.jpg", "10.5.jpg"]])
def test_decimal_names_are_ordered_as_decimals_so_each_query_meets_its_own_ground_truth(tmp_path, names):
    """SEC.NANOSEC names: text order and the order of their last integer (750, 250, 500, 125) both differ."""
    assert sorted(names) != names and sorted(names, key=lambda n: int(n.split(".")[1])) != names
    dataset = small_dataset(tmp_path, names)  # listed in decimal order: query i is names[i], truth row i = [i]
    assert import_main(["dataset", str(dataset), str(tmp_path / "out")]) == 0
    contents = bag_contents(tmp_path / "out")
    queries = [bytes(m.data) for _, m in sorted(contents[QUERY_COMPRESSED_TOPIC], key=lambda x: x[0])]
    references = {m.reference_id: bytes(m.compressed_image.data) for _, m in contents[REFERENCE_TOPIC]}
    for i, name in enumerate(names):
        assert queries[i] == (dataset / "query" / name).read_bytes(), name
        assert references[i] == (dataset / "ref" / name).read_bytes(), name


def test_names_whose_decimal_and_stamp_orders_differ_are_refused(tmp_path, capsys):
    """12.5 vs 12.25: as decimals 12.25 < 12.5, as SEC.NANOSEC 12 s + 5 ns < 12 s + 25 ns; no guess."""
    dataset = small_dataset(tmp_path, ["12.25.jpg", "12.5.jpg", "13.0.jpg"])
    out = tmp_path / "out"
    assert import_main(["dataset", str(dataset), str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{dataset / 'query'}: 12.25.jpg and 12.5.jpg are ordered one way as decimals" in err
    assert "zero-pad" in err and len(err.strip().splitlines()) == 1 and nothing_written(out)


def test_the_raw_layout_stores_images_and_the_player_reads_both(tmp_path):
    from vpr_voter.graph.player import query_frames

    dataset = small_dataset(tmp_path, [f"{i}.jpg" for i in range(3)])
    assert import_main(["dataset", str(dataset), str(tmp_path / "raw"), "--raw"]) == 0
    assert import_main(["dataset", str(dataset), str(tmp_path / "jpeg")]) == 0
    assert QUERY_TOPIC in bag_contents(tmp_path / "raw")
    raw, jpeg = query_frames(tmp_path / "raw"), query_frames(tmp_path / "jpeg")
    assert [f[0] for f in raw] == [f[0] for f in jpeg] == [query_stamp_ns(i) for i in range(3)]
    assert all(np.array_equal(a[2], b[2]) for a, b in zip(raw, jpeg))
