"""The technique node across processes: bad frames are skipped with a warning, good ones get ballots."""
from __future__ import annotations

import threading
import time
from collections import Counter

import cv2
import numpy as np
import pytest

from vpr_msgs_py.diagnostics import BALLOT_READERS, TECHNIQUE, parse_status_name

from helpers.graph import BAG, Graph, Recorder

pytestmark = pytest.mark.ros


@pytest.fixture
def graph(in_domain, tmp_path):
    g = Graph(in_domain, tmp_path)
    yield g
    g.stop_all()


def wait_for_technique(recorder: Recorder, publisher, what: str) -> None:
    """Until the technique is matched both ways: `publisher`'s images reach it, and its ballot writer has
    matched the recorder (`ballot_subscribers` on its /diagnostics)."""
    def ballot_readers() -> int:
        last = [dict((v.key, v.value) for v in s.values) for a in recorder.get("/diagnostics") for s in a.status
                if (name := parse_status_name(s.name)) and name.kind == TECHNIQUE]
        return int(last[-1].get(BALLOT_READERS, 0)) if last else 0

    recorder.wait_for(lambda: publisher.get_subscription_count() > 0 and ballot_readers() >= 1, 60, what)


def image_msg(stamp_sec: int, encoding="rgb8", height=120, width=160, step=None, data=None):
    from sensor_msgs.msg import Image

    msg = Image(encoding=encoding, height=height, width=width)
    msg.step = step if step is not None else width * 3
    msg.data = data if data is not None else bytes(np.random.default_rng(stamp_sec).integers(0, 255, height * msg.step, dtype=np.uint8))
    msg.header.stamp.sec = stamp_sec
    return msg


class SlowReads(Counter):
    """A Counter whose every read waits a millisecond before it returns: an unguarded `counts[k] += 1` on two
    threads then reads the same value twice and writes it back once, losing a count each time."""

    def __getitem__(self, key):
        value = super().__getitem__(key)
        time.sleep(0.001)
        return value


def test_frames_counted_at_once_by_the_callback_and_the_worker_are_all_counted(in_domain):
    """Before: the image callback and the worker thread both counted frames with `counts[k] += 1` and no lock,
    so a frame skipped on one while the other skipped one could go uncounted on /diagnostics. Here the
    callback receives frames that each make the one before stale (max_delay 0) while the worker skips frames
    of its own; every frame must be counted."""
    import rclpy

    from vpr_technique_nodes.technique_node import TechniqueNode

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = TechniqueNode(context=context)
        try:
            node.counts = SlowReads()
            node.values["max_delay"] = 0.0
            frames = 100
            callback = threading.Thread(target=lambda: [node.on_image(image_msg(i)) for i in range(frames)])
            worker = threading.Thread(target=node.skip, args=([image_msg(i) for i in range(frames)],))
            callback.start(), worker.start()
            callback.join(), worker.join()
            assert node.counts["received"] == frames
            assert node.counts["skipped"] == (frames - 1) + frames  # the callback's stale frames, the worker's
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_bad_frames_are_skipped_with_one_warning_each_and_good_frames_still_get_ballots(graph, tmp_path):
    from sensor_msgs.msg import Image
    from diagnostic_msgs.msg import DiagnosticArray
    from vpr_msgs.msg import Ballot

    refs = tmp_path / "refs"
    refs.mkdir()
    for i in range(5):
        cv2.imwrite(str(refs / f"{i:03d}.png"), np.random.default_rng(i).integers(0, 255, (120, 160, 3), dtype=np.uint8))
    graph.technique("sad", technique="sad", reference=str(refs), top_k=3)
    recorder = Recorder({"/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray})
    try:
        publisher = recorder.node.create_publisher(Image, "/vpr/query/image", 10)
        wait_for_technique(recorder, publisher, "the technique node to subscribe")
        bad = [image_msg(1, encoding="yuv422"), image_msg(2, data=b"\x00" * 100), image_msg(3, height=0, width=0, step=0, data=b""),
               image_msg(4, encoding="yuv422"), image_msg(5, step=10)]
        good = image_msg(9)
        for msg in bad + [good]:
            publisher.publish(msg)
            time.sleep(0.05)
        recorder.wait_for(lambda: len(recorder.get("/vpr/ballots")) >= 6, 20, "a ballot or abstention for each frame")
        ballots = recorder.get("/vpr/ballots")
        assert [b.header.stamp.sec for b in ballots] == [1, 2, 3, 4, 5, 9]
        assert all(len(b.ids) == 0 for b in ballots[:5])  # an abstention for each frame it could not read
        good_ballot = ballots[-1]
        assert good_ballot.technique == "sad" and len(good_ballot.ids) == 3 and good_ballot.reference_count == 5
        assert good_ballot.reference_set == f"{tmp_path.name}/refs"
    finally:
        recorder.close()
    graph.stop("sad")
    log = graph.log("sad")
    assert log.count("unsupported image encoding 'yuv422'") == 1  # rate-limited: one warning per kind
    assert "image data has 100 bytes, but height x step" in log
    assert "empty image" in log
    assert log.count("skipping such frames") == 3  # encoding, size (twice: 100 bytes, then step 10), empty


def test_a_reference_set_that_cannot_be_loaded_or_a_bad_parameter_stops_the_node_with_the_reason(graph, tmp_path):
    proc = graph.technique("hog", technique="hog", reference=str(tmp_path / "nowhere"))
    assert proc.wait(60) != 0
    assert "neither a dataset bag nor a folder of images" in graph.log("hog")
    proc = graph.technique("alexnet", technique="alexnet", reference=str(BAG))
    assert proc.wait(60) != 0
    assert "alexnet needs weights" in graph.log("alexnet")
    proc = graph.technique("sad", technique="sad", reference=str(BAG), image_qos="fast")
    assert proc.wait(60) == 2
    assert "parameter image_qos must be one of sensor_data, reliable, got 'fast'" in graph.log("sad")


def fatal_line(graph, name: str) -> str:
    lines = [line for line in graph.log(name).splitlines() if "FATAL" in line]
    assert len(lines) == 1 and "Traceback" not in graph.log(name), graph.log(name)
    return lines[0]


def test_a_misspelt_or_out_of_range_parameter_stops_the_node_with_one_line_and_exit_code_2(graph):
    """Before: `toop_k` passed silently, and top_k:=-3 was taken."""
    proc = graph.technique("misspelt", technique="sad", reference=str(BAG), toop_k=5)
    assert proc.wait(60) == 2
    line = fatal_line(graph, "misspelt")
    assert "unknown parameter(s) toop_k" in line and "valid: technique, top_k" in line
    proc = graph.technique("negative", technique="sad", reference=str(BAG), top_k=-3)
    assert proc.wait(60) == 2
    assert "parameter top_k must be an integer in [1, 100000], got -3" in fatal_line(graph, "negative")
    proc = graph.technique("other_own", technique="sad", reference=str(BAG), size=256)  # hog's, not sad's
    assert proc.wait(60) == 2
    assert "unknown parameter(s) size" in fatal_line(graph, "other_own")


def test_a_16_bit_png_does_not_stop_the_node_and_gets_a_ballot(graph):
    """Before: a valid 16-bit PNG on the compressed topic killed the hog node (cv2.error)."""
    from sensor_msgs.msg import CompressedImage
    from diagnostic_msgs.msg import DiagnosticArray
    from vpr_msgs.msg import Ballot

    graph.technique("hog", technique="hog", reference=str(BAG), top_k=5, compressed=True, image_qos="reliable")
    recorder = Recorder({"/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray})
    try:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        publisher = recorder.node.create_publisher(CompressedImage, "/vpr/query/image/compressed",
                                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        wait_for_technique(recorder, publisher, "the hog node to subscribe")
        deep = (np.random.default_rng(0).integers(0, 65535, (120, 160, 3))).astype(np.uint16)
        for stamp, image in ((1, deep), (2, deep[:, :, 0]), (3, (deep >> 8).astype(np.uint8))):
            msg = CompressedImage(format="png", data=cv2.imencode(".png", image)[1].tobytes())
            msg.header.stamp.sec = stamp
            publisher.publish(msg)  # one at a time: each is answered, none skipped
            recorder.wait_for(lambda: len(recorder.get("/vpr/ballots")) >= stamp, 30, f"the ballot of frame {stamp}")
        recorder.wait_for(lambda: len(recorder.get("/vpr/ballots")) >= 3, 30, "three ballots")
        ballots = recorder.get("/vpr/ballots")
        assert [b.header.stamp.sec for b in ballots] == [1, 2, 3] and all(len(b.ids) == 5 for b in ballots)
        assert ballots[0].ids.tolist() == ballots[2].ids.tolist()  # 16-bit keeps its high byte: the same image
        assert graph.procs["hog"].poll() is None
    finally:
        recorder.close()


def test_a_technique_slower_than_the_camera_answers_the_newest_frame_and_abstains_on_skipped_ones(graph):
    """Before: every frame was queued (or lost) and answered late; now each frame gets exactly one ballot:
    frames that waited longer than max_delay (20 ms here) behind newer ones are skipped with an abstention.
    cohog compares each frame with every one of the 111 references region by region (about 1 ms each), so it
    is slower than frames 2 ms apart on any machine."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from diagnostic_msgs.msg import DiagnosticArray
    from vpr_msgs.msg import Ballot

    graph.technique("cohog", technique="cohog", reference=str(BAG), top_k=5, image_qos="reliable", max_delay=0.02)
    recorder = Recorder({"/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray})
    try:
        publisher = recorder.node.create_publisher(Image, "/vpr/query/image",
                                                   QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        wait_for_technique(recorder, publisher, "the cohog node to subscribe")
        frames = 40
        for stamp in range(1, frames + 1):  # far faster than cohog's ~100 ms per frame
            publisher.publish(image_msg(stamp))
            time.sleep(0.002)
        settled(recorder, frames, 120)
        ballots = recorder.get("/vpr/ballots")
        stamps = [b.header.stamp.sec for b in ballots]
        assert sorted(stamps) == list(range(1, frames + 1))  # exactly one each
        answered = {b.header.stamp.sec for b in ballots if len(b.ids)}
        assert frames in answered  # the newest frame is always answered
        assert len(answered) < frames  # and some were skipped with an abstention
    finally:
        recorder.close()


def test_a_burst_of_frames_to_a_fast_technique_is_answered_in_full(graph):
    """A burst (a bag catching up, a process descheduled for a moment) is no reason to skip frames that the
    technique clears within max_delay (0.25 s by default)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from diagnostic_msgs.msg import DiagnosticArray
    from vpr_msgs.msg import Ballot

    graph.technique("sad", technique="sad", reference=str(BAG), top_k=5, image_qos="reliable")
    recorder = Recorder({"/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray})
    try:
        publisher = recorder.node.create_publisher(Image, "/vpr/query/image",
                                                   QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        wait_for_technique(recorder, publisher, "the sad node to subscribe")
        for stamp in range(1, 11):
            publisher.publish(image_msg(stamp))
        recorder.wait_for(lambda: len(recorder.get("/vpr/ballots")) >= 10, 30, "ten ballots")
        ballots = recorder.get("/vpr/ballots")
        assert [b.header.stamp.sec for b in ballots] == list(range(1, 11)) and all(len(b.ids) == 5 for b in ballots)
    finally:
        recorder.close()


def test_a_burst_longer_than_ten_frames_loses_no_frame(graph):
    """Before: the reliable image subscription kept the last 10 frames, so the burst that a publisher's
    history delivers after a stall (soak: 44 frames at once after a kill) lost all but the newest ones
    without a ballot or an abstention. Now every frame of the burst gets exactly one ballot."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from diagnostic_msgs.msg import DiagnosticArray
    from vpr_msgs.msg import Ballot

    graph.technique("sad", technique="sad", reference=str(BAG), top_k=5, image_qos="reliable")
    recorder = Recorder({"/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray})
    try:
        publisher = recorder.node.create_publisher(Image, "/vpr/query/image",
                                                   QoSProfile(depth=300, reliability=ReliabilityPolicy.RELIABLE))
        wait_for_technique(recorder, publisher, "the sad node to subscribe")
        frames = 150
        messages = [image_msg(stamp) for stamp in range(1, frames + 1)]
        for msg in messages:
            publisher.publish(msg)
        settled(recorder, frames, 60)
        assert sorted(b.header.stamp.sec for b in recorder.get("/vpr/ballots")) == list(range(1, frames + 1))
    finally:
        recorder.close()


def settled(recorder: Recorder, frames: int, limit_s: float) -> None:
    """Until the node has received `frames` frames and published a ballot or abstention for each (its
    /diagnostics counts), and they all reached the recorder: no later ballot can come."""
    def done() -> bool:
        counts = diagnostic_values(recorder)
        handled = sum(int(counts.get(k, 0)) for k in ("answered", "featureless", "skipped", "failed"))
        return int(counts.get("received", 0)) == frames == handled and len(recorder.get("/vpr/ballots")) >= frames

    recorder.wait_for(done, limit_s, f"a ballot or abstention for each of {frames} frames")


def diagnostic_values(recorder: Recorder) -> dict[str, str]:
    """The key/values of the technique's latest /diagnostics status."""
    found = [dict((v.key, v.value) for v in s.values) for a in recorder.get("/diagnostics") for s in a.status
             if (name := parse_status_name(s.name)) and name.kind == TECHNIQUE]
    return found[-1] if found else {}


def test_a_black_or_blank_frame_is_an_abstention_counted_featureless(graph):
    """Before: a black frame was decided as place 0 (hog's all-zero scores rank 0, 1, 2, ...)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from diagnostic_msgs.msg import DiagnosticArray
    from vpr_msgs.msg import Ballot
    from vpr_technique_nodes.reference import load_reference

    graph.technique("hog", technique="hog", reference=str(BAG), top_k=5, image_qos="reliable")
    recorder = Recorder({"/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray})
    try:
        publisher = recorder.node.create_publisher(Image, "/vpr/query/image",
                                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        wait_for_technique(recorder, publisher, "the hog node to subscribe")
        black = np.zeros((120, 160, 3), np.uint8)
        grey = np.clip(128 + np.random.default_rng(0).normal(0, 2, black.shape), 0, 255).astype(np.uint8)
        real = cv2.cvtColor(load_reference(BAG).images[40], cv2.COLOR_BGR2RGB)
        for stamp, image in enumerate((black, grey, real), start=1):
            publisher.publish(image_msg(stamp, data=image.tobytes()))
        recorder.wait_for(lambda: len(recorder.get("/vpr/ballots")) >= 3, 30, "three ballots")
        ballots = {b.header.stamp.sec: b for b in recorder.get("/vpr/ballots")}
        assert len(ballots[1].ids) == 0 and len(ballots[2].ids) == 0  # abstentions
        assert ballots[3].ids.tolist()[0] == 40 and len(ballots[3].ids) == 5
        recorder.wait_for(lambda: diagnostic_values(recorder).get("featureless") == "2", 10,
                          "featureless 2 on /diagnostics")
        assert diagnostic_values(recorder)["answered"] == "1"
        statuses = [s for a in recorder.get("/diagnostics") for s in a.status if (name := parse_status_name(s.name)) and name.kind == TECHNIQUE]
        assert any("2 frames featureless" in s.message for s in statuses)  # WARN in the report that counted them
    finally:
        recorder.close()
    graph.stop("hog")
    assert len([line for line in graph.log("hog").splitlines() if "featureless" in line]) == 1  # rate-limited


def test_a_full_cache_folder_leaves_the_node_running_with_one_warning(graph, tmp_path):
    """Before: cache_dir:= a tiny tmpfs stopped the node with FATAL "3965031 requested and 2016 written".
    Root only (it mounts a 64 KiB tmpfs)."""
    import os
    import subprocess

    from diagnostic_msgs.msg import DiagnosticArray
    from helpers.graph import params

    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    tiny = tmp_path / "tiny"
    tiny.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(tiny)]).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        proc = graph.start("hog", "vpr_technique_nodes.technique_node", "--ros-args", "-r", "__node:=hog",
                           *params(technique="hog", reference=str(BAG), cache_dir=str(tiny)))
        recorder = Recorder({"/diagnostics": DiagnosticArray})
        try:
            recorder.wait_for(lambda: diagnostic_values(recorder) or proc.poll() is not None, 60,
                              "the node's diagnostics (configured) or its exit")
            assert proc.poll() is None, graph.log("hog")
        finally:
            recorder.close()
        graph.stop("hog")
        assert list(tiny.iterdir()) == []  # no partial cache file
    finally:
        subprocess.run(["umount", str(tiny)], check=True)
    log = graph.log("hog")
    warnings = [line for line in log.splitlines() if "WARN" in line]
    assert len(warnings) == 1 and str(tiny) in warnings[0] and "no space left" in warnings[0].lower(), log
    assert "FATAL" not in log and "described" in log
