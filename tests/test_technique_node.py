"""The technique node across processes: bad frames are skipped with a warning, good ones get ballots."""
from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from helpers.graph import BAG, Graph, Recorder

pytestmark = pytest.mark.ros


@pytest.fixture
def graph(in_domain, tmp_path):
    g = Graph(in_domain, tmp_path)
    yield g
    g.stop_all()


def image_msg(stamp_sec: int, encoding="rgb8", height=120, width=160, step=None, data=None):
    from sensor_msgs.msg import Image

    msg = Image(encoding=encoding, height=height, width=width)
    msg.step = step if step is not None else width * 3
    msg.data = data if data is not None else bytes(np.random.default_rng(stamp_sec).integers(0, 255, height * msg.step, dtype=np.uint8))
    msg.header.stamp.sec = stamp_sec
    return msg


def test_bad_frames_are_skipped_with_one_warning_each_and_good_frames_still_get_ballots(graph, tmp_path):
    from sensor_msgs.msg import Image
    from vpr_msgs.msg import Ballot

    refs = tmp_path / "refs"
    refs.mkdir()
    for i in range(5):
        cv2.imwrite(str(refs / f"{i:03d}.png"), np.random.default_rng(i).integers(0, 255, (120, 160, 3), dtype=np.uint8))
    graph.technique("sad", technique="sad", reference=str(refs), top_k=3)
    recorder = Recorder({"/vpr/ballots": Ballot})
    try:
        publisher = recorder.node.create_publisher(Image, "/vpr/query/image", 10)
        recorder.wait_for(lambda: publisher.get_subscription_count() > 0, 60, "the technique node to subscribe")
        time.sleep(0.5)
        bad = [image_msg(1, encoding="yuv422"), image_msg(2, data=b"\x00" * 100), image_msg(3, height=0, width=0, step=0, data=b""),
               image_msg(4, encoding="yuv422"), image_msg(5, step=10)]
        good = image_msg(9)
        for msg in bad + [good]:
            publisher.publish(msg)
            time.sleep(0.05)
        recorder.wait_for(lambda: recorder.get("/vpr/ballots"), 20, "a ballot for the good frame")
        time.sleep(0.5)
        ballots = recorder.get("/vpr/ballots")
        assert [b.header.stamp.sec for b in ballots] == [9]
        assert ballots[0].technique == "sad" and len(ballots[0].ids) == 3 and ballots[0].reference_count == 5
        assert ballots[0].reference_set == f"{tmp_path.name}/refs"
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
    assert "unknown image_qos 'fast'; valid: sensor_data, reliable" in graph.log("sad")
