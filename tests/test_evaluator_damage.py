"""vpr-evaluate and the bag reader on damaged input (issue 23): a bag whose .mcap file is partly
overwritten, a topic of the wrong type, a full disk, Ctrl-C while the rules vote, and JPEGs with
random bytes inside. Each is refused with one line (exit code 2, 130 for Ctrl-C) and leaves nothing
half-written, or is used and named in the report."""
from __future__ import annotations

import dataclasses
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from helpers.ballot_bags import header, write_ballots
from vpr_msgs_py.bags import BagError, BagWriter, read_messages, topics_of
from vpr_msgs_py.dataset import BALLOT_TOPIC, QUERY_COMPRESSED_TOPIC, REFERENCE_TOPIC, query_stamp_ns
from vpr_voter.evaluation.cli import main as evaluate_main

BALLOTS = REPO / "bags" / "corridor_ballots"
DATASET = REPO / "bags" / "corridor"


def no_staging_left(parent: Path) -> bool:
    return not [p for p in parent.iterdir() if ".report." in p.name]


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


# 1. A bag whose .mcap file is overwritten with zeros from a third of its length: rosbags stops there
# without an error, so the evaluator saw 40 of 111 queries and said nothing.

def zeroed_bag(tmp_path: Path) -> Path:
    bag = tmp_path / "damaged"
    shutil.copytree(BALLOTS, bag)  # never the bundled bag itself
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    data[len(data) // 3 : len(data) // 3 + 65536] = bytes(65536)
    mcap.write_bytes(data)
    return bag


def readable_and_counted(bag: Path) -> tuple[int, int]:
    """(messages rosbags yields before it stops, messages metadata.yaml counts): the oracle."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        read = 0
        try:
            for _ in reader.messages():
                read += 1
        except Exception:  # noqa: BLE001 - only the count matters here
            pass
        return read, reader.message_count


def test_a_bag_read_short_is_refused_naming_how_much_was_read(tmp_path, capsys):
    bag = zeroed_bag(tmp_path)
    read, counted = readable_and_counted(bag)
    assert 0 < read < counted  # the damage this test is about: a short read without an error
    assert evaluate_main([str(bag), "--out", str(tmp_path / "report"), "--quiet"]) == 2
    line = one_line(capsys.readouterr().err)
    assert str(bag) in line and f"{read} of {counted} messages" in line and "--allow-partial" in line
    assert not (tmp_path / "report").exists() and no_staging_left(tmp_path)


def test_the_bag_reader_raises_on_a_short_read_and_records_it_when_asked(tmp_path):
    from vpr_msgs_py.bags import PartialBagError

    bag = zeroed_bag(tmp_path)
    read, counted = readable_and_counted(bag)
    with pytest.raises(PartialBagError, match=f"{read} of {counted} messages"):
        list(read_messages(bag))
    short: list = []
    assert len(list(read_messages(bag, short_reads=short))) == read
    assert [(s.read_total, s.expected_total) for s in short] == [(read, counted)]
    assert len(list(read_messages(BALLOTS, short_reads=short))) == counted and len(short) == 1  # whole: none added


def test_allow_partial_evaluates_what_was_read_and_says_how_much(tmp_path, capsys):
    bag, out = zeroed_bag(tmp_path), tmp_path / "report"
    read, counted = readable_and_counted(bag)
    assert evaluate_main([str(bag), "--out", str(out), "--quiet", "--allow-partial"]) == 0
    assert f"{read} of {counted} messages" in capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    frames = len({int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec)
                  for _, _, m in read_messages(bag, [BALLOT_TOPIC], short_reads=[])})
    assert report["frames"] == frames < 111
    [partial] = report["damaged_input"]["partial_bags"]
    assert (partial["read"], partial["expected"]) == (read, counted)
    summary = (out / "summary.md").read_text()
    assert "Damaged input" in summary and f"{read} of {counted} messages" in summary


# 2. A topic of the project's conventions carrying another type: AttributeError traceback before.

def test_ballots_of_another_type_are_refused_naming_topic_and_types(tmp_path, capsys):
    bag = tmp_path / "strings"
    with BagWriter(bag) as writer:
        text = writer.types["std_msgs/msg/String"](data="hello")
        writer.write(BALLOT_TOPIC, "std_msgs/msg/String", text, query_stamp_ns(0))
    assert evaluate_main([str(bag), "--out", str(tmp_path / "report"), "--quiet"]) == 2
    line = one_line(capsys.readouterr().err)
    assert BALLOT_TOPIC in line and "std_msgs/msg/String" in line and "vpr_msgs/msg/Ballot" in line
    assert not (tmp_path / "report").exists()
    with pytest.raises(BagError, match="std_msgs/msg/String"):
        list(read_messages(bag, [BALLOT_TOPIC]))


# 3. A full disk while the report is written: OSError traceback and the staging folder left before.

def test_a_full_disk_while_writing_is_one_line_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    from vpr_voter.evaluation import report as report_module

    def full(staging: Path, *args, **kwargs):
        (staging / "report.html").write_text("<html>half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(staging / "report.html"))

    monkeypatch.setattr(report_module, "write_html", full)
    bag, out = write_ballots(tmp_path / "bag", 4), tmp_path / "report"
    assert evaluate_main([str(bag), "--out", str(out), "--rules", "borda", "--top-k", "2", "--quiet"]) == 2
    line = one_line(capsys.readouterr().err)
    assert str(out) in line and "no space left" in line.lower()
    assert not out.exists() and no_staging_left(tmp_path)


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tmpfs needs root")
def test_a_really_full_disk_is_one_line_and_leaves_nothing(tmp_path, capsys):
    disk = tmp_path / "tiny"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)], capture_output=True,
                             text=True)
    if mounted.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        assert evaluate_main([str(BALLOTS), "--out", str(disk / "report"), "--quiet"]) == 2
        line = one_line(capsys.readouterr().err)
        assert str(disk / "report") in line and "no space left" in line.lower()
        assert list(disk.iterdir()) == []
    finally:
        subprocess.run(["umount", str(disk)], check=True)


# 4. Ctrl-C while the rules vote: `SystemError: CPUDispatcher(...) returned a result with an exception
# set` (the KeyboardInterrupt raised inside a compiled kernel call) before.

@pytest.fixture(scope="module")
def large_ballots(tmp_path_factory) -> Path:
    """3,000 frames of 8 techniques' top-20 of 200 references: seconds of voting for --rules all."""
    path = tmp_path_factory.mktemp("large") / "ballots"
    rng = np.random.default_rng(23)
    with BagWriter(path) as bag:
        t = bag.types
        for q in range(3000):
            stamp = query_stamp_ns(q)
            for n in range(8):
                msg = t["vpr_msgs/msg/Ballot"](header=header(t, stamp), technique=f"t{n}", reference_set="large/ref",
                                               ids=rng.permutation(200)[:20].astype(np.uint32),
                                               scores=np.linspace(1.0, 0.05, 20, dtype=np.float32), compute_time=0.0,
                                               reference_count=200)
                bag.write(BALLOT_TOPIC, "vpr_msgs/msg/Ballot", msg, stamp)
    return path


@pytest.mark.slow
@pytest.mark.extended
def test_ctrl_c_while_voting_says_interrupted_exits_130_and_leaves_nothing(tmp_path, large_ballots):
    out = tmp_path / "report"
    # sixteen Ks of every rule: about a minute of voting after its progress bar appears, so the signal lands in
    # it even when this process is starved for seconds (at one K the run once ended before the signal came)
    ks = ",".join(str(k) for k in range(20, 4, -1))
    process = subprocess.Popen([sys.executable, "-m", "vpr_voter.evaluation.cli", str(large_ballots), "--rules", "all",
                                "--top-k", ks, "--out", str(out)], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
    said: list[bytes] = []
    reader = threading.Thread(target=lambda: said.extend(iter(lambda: process.stderr.read1(4096), b"")), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 300  # numba compiles the kernels first when its cache is cold
        while b"K:" not in b"".join(said):  # the progress bar of the voting (report.evaluate)
            assert process.poll() is None and time.monotonic() < deadline, b"".join(said).decode()
            time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        code = process.wait(timeout=120)
    finally:
        process.kill()
    reader.join(timeout=10)
    err = b"".join(said).decode(errors="replace")
    assert code == 130, err
    assert "interrupted" in err and "Traceback" not in err and "SystemError" not in err
    assert not out.exists() and no_staging_left(tmp_path)


def test_an_interrupt_surfacing_from_a_compiled_kernel_is_an_interruption(tmp_path, monkeypatch, capsys):
    """The form numba's dispatcher gives it: a SystemError caused by the KeyboardInterrupt."""
    from vpr_voter.evaluation import report as report_module

    def interrupted_kernel(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as error:
            raise SystemError("CPUDispatcher(<function borda>) returned a result with an exception set") from error

    monkeypatch.setattr(report_module, "vote_batch", interrupted_kernel)
    bag, out = write_ballots(tmp_path / "bag", 4), tmp_path / "report"
    assert evaluate_main([str(bag), "--out", str(out), "--rules", "borda", "--top-k", "2", "--quiet"]) == 130
    assert "interrupted" in one_line(capsys.readouterr().err)
    assert not out.exists() and no_staging_left(tmp_path)


# 5. JPEGs with 4 KiB of random bytes inside: cv2.imdecode gives a picture and libjpeg prints
# "Corrupt JPEG data: ..." on stderr, and nothing else said so.

def damaged(data: bytes, seed: int) -> bytes:
    """`data` with 4 KiB of random bytes written over its middle third."""
    out = bytearray(data)
    start = len(out) // 3
    out[start : start + 4096] = np.random.default_rng(seed).integers(0, 256, 4096, np.uint8).tobytes()
    return bytes(out)


def corridor_jpegs() -> list[bytes]:
    return [bytes(m.data if topic == QUERY_COMPRESSED_TOPIC else m.compressed_image.data)
            for topic, _, m in read_messages(DATASET, [QUERY_COMPRESSED_TOPIC, REFERENCE_TOPIC])]


def libjpeg_says(jpegs: list[bytes], folder: Path) -> list[str]:
    """What libjpeg (through cv2.imdecode) prints on stderr for each JPEG, and that it gave a picture."""
    for i, data in enumerate(jpegs):
        (folder / f"{i}.jpg").write_bytes(data)
    script = ("import os, sys, cv2, numpy as np\n"
              f"for i in range({len(jpegs)}):\n"
              "    image = cv2.imdecode(np.fromfile(f'{i}.jpg', np.uint8), cv2.IMREAD_UNCHANGED)\n"
              "    sys.stderr.flush(); os.write(2, f'@@{i} {image is not None}\\n'.encode())\n")
    said = subprocess.run([sys.executable, "-c", script], cwd=folder, capture_output=True, text=True, check=True).stderr
    out, current = [""] * len(jpegs), []
    for line in said.splitlines():
        if line.startswith("@@"):
            i, decoded = line[2:].split()
            assert decoded == "True"  # a picture every time: the damage is silent to the caller
            out[int(i)], current = "\n".join(current), []
        else:
            current.append(line)
    return out


def test_jpeg_damage_finds_random_bytes_that_libjpeg_warns_about_and_passes_clean_images(tmp_path):
    from vpr_msgs_py.images import jpeg_damage

    clean = corridor_jpegs()
    assert [jpeg_damage(d) for d in clean] == [""] * len(clean)
    broken = [damaged(clean[i * 7], seed=i) for i in range(20)]
    warned = libjpeg_says(broken, tmp_path)
    assert all("Corrupt JPEG data" in w or "Premature end" in w for w in warned)
    assert all(jpeg_damage(d) for d in broken)
    assert "EOI" in jpeg_damage(clean[0][: len(clean[0]) // 2])  # truncated
    assert jpeg_damage(b"\x89PNG\r\n\x1a\n") == ""  # no SOI: not a JPEG, so not judged (nor decoded as one)


def dataset_with_damaged_jpegs(path: Path, queries: set[int], references: set[int]) -> Path:
    """bags/corridor with 4 KiB of random bytes inside the JPEGs of these queries and references."""
    from rosbags.rosbag2 import Reader

    query = 0
    with BagWriter(path) as bag, Reader(DATASET) as reader:
        for connection, t, raw in reader.messages():
            msg = bag.store.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == QUERY_COMPRESSED_TOPIC:
                if query in queries:
                    msg = dataclasses.replace(msg, data=np.frombuffer(damaged(bytes(msg.data), query), np.uint8))
                query += 1
            elif connection.topic == REFERENCE_TOPIC and int(msg.reference_id) in references:
                image = msg.compressed_image
                image = dataclasses.replace(image, data=np.frombuffer(damaged(bytes(image.data), 1000), np.uint8))
                msg = dataclasses.replace(msg, compressed_image=image)
            bag.write(connection.topic, connection.msgtype, msg, t)
    return path


def test_damaged_jpegs_in_a_dataset_bag_are_used_counted_and_named_in_the_report(tmp_path, capsys):
    bag, out = dataset_with_damaged_jpegs(tmp_path / "dataset", {5, 40}, {12}), tmp_path / "report"
    assert set(topics_of(bag)) == set(topics_of(DATASET))
    assert evaluate_main([str(bag), "--techniques", "hog", "--rules", "borda", "--top-k", "5", "--out", str(out),
                          "--quiet"]) == 0
    err = capsys.readouterr().err
    warning = [line for line in err.splitlines() if "damaged" in line]
    assert len(warning) == 1 and "3 damaged images" in warning[0]
    assert "query 5" in warning[0] and "query 40" in warning[0] and "reference 12" in warning[0]
    report = json.loads((out / "report.json").read_text())
    assert report["frames"] == 111  # used as they decode
    images = report["damaged_input"]["images"]
    assert [(e["image"], e["index"]) for e in images] == [("reference", 12), ("query", 5), ("query", 40)]
    assert images[1]["stamp_ns"] == query_stamp_ns(5) and all(e["problem"] for e in images)
    summary = (out / "summary.md").read_text()
    assert "Damaged input" in summary and "query 40" in summary and "reference 12" in summary
