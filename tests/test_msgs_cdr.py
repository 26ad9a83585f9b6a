"""rclpy's CDR bytes equal the rosbags typestore's for the same message, so offline bags replay live.

Fast CDR leaves alignment padding uninitialised (rosbags writes zeros), so the bytes are compared
everywhere but there; `helpers/cdr_padding.py` locates the padding from the message definition, and
a test below shows that the comparison still catches a single changed data byte.
"""
import numpy as np
import pytest

from vpr_msgs_py.convert import ballot_from_msg, ballot_to_bag
from vpr_msgs_py.stamps import ns_to_stamp
from vpr_msgs_py.typestore import vpr_typestore
from vpr_msgs_py import BallotData
from helpers.cdr_padding import equal_but_padding

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("vpr_msgs.msg")
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from vpr_msgs.msg import Ballot, PlaceMatch  # noqa: E402


def sample_ballot(k: int = 5) -> BallotData:
    rng = np.random.default_rng(k)
    return BallotData(
        stamp_ns=1_700_000_000_123_456_789,
        technique="cohog",
        reference_set="corridor/ref",
        ids=rng.permutation(100)[:k],
        scores=rng.random(k),
        compute_time=0.0123,
        reference_count=100,
        frame_id="camera",
    )


def live_ballot(data: BallotData) -> Ballot:
    """The rclpy Ballot of `data`, built as the technique node builds its ballots (the query image's header)."""
    msg = Ballot(technique=data.technique, reference_set=data.reference_set, ids=data.ids.tolist(),
                 scores=data.scores.tolist(), compute_time=float(data.compute_time),
                 reference_count=int(data.reference_count))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(data.stamp_ns)
    msg.header.frame_id = data.frame_id
    return msg


@pytest.mark.parametrize("k", [0, 1, 5, 20])
def test_ballot_cdr_bytes_are_identical(k):
    data = sample_ballot(k)
    store = vpr_typestore()
    ours = bytes(store.serialize_cdr(ballot_to_bag(data, store), "vpr_msgs/msg/Ballot"))
    theirs = serialize_message(live_ballot(data))
    assert equal_but_padding(ours, theirs, "vpr_msgs/msg/Ballot", store)
    back = ballot_from_msg(deserialize_message(ours, Ballot))
    assert back.ids.tolist() == data.ids.tolist() and back.scores.tolist() == data.scores.tolist()
    assert (back.technique, back.reference_set, back.compute_time) == (data.technique, data.reference_set, np.float32(0.0123))
    assert back.stamp_ns == data.stamp_ns and back.frame_id == "camera" and back.reference_count == 100


def test_place_match_cdr_bytes_are_identical():
    store = vpr_typestore()
    t = store.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=3, nanosec=7), frame_id="cam")
    fields = dict(reference_id=42, confidence=0.75, rule="schulze", refused_rule="kemeny", reference_set="corridor/ref",
                  voters=["hog", "sad"], missing=["cohog"], abstained=["calc"], rule_confidence=0.5,
                  sequence="hmm", sequence_confidence=0.25, decision_latency=0.001)
    bag_msg = t["vpr_msgs/msg/PlaceMatch"](
        header=header, ranking=np.array([42, 7], np.uint32), ranking_scores=np.array([2.0, 1.0], np.float32),
        sequence_ranking=np.array([42], np.uint32), sequence_scores=np.array([0.5], np.float32), **fields)
    live = PlaceMatch(ranking=[42, 7], ranking_scores=[2.0, 1.0], sequence_ranking=[42], sequence_scores=[0.5],
                      **fields)
    live.header.stamp.sec, live.header.stamp.nanosec, live.header.frame_id = 3, 7, "cam"
    ours = bytes(store.serialize_cdr(bag_msg, "vpr_msgs/msg/PlaceMatch"))
    assert equal_but_padding(ours, serialize_message(live), "vpr_msgs/msg/PlaceMatch", store)


def test_the_comparison_catches_one_changed_data_byte():
    data = sample_ballot(5)
    store = vpr_typestore()
    ours = bytearray(store.serialize_cdr(ballot_to_bag(data, store), "vpr_msgs/msg/Ballot"))
    theirs = serialize_message(live_ballot(data))
    ours[-1] ^= 1  # the last byte of reference_count
    assert not equal_but_padding(bytes(ours), theirs, "vpr_msgs/msg/Ballot", store)


def test_a_bag_ballot_deserialises_in_rclpy_with_every_field():
    data = sample_ballot(7)
    store = vpr_typestore()
    raw = bytes(store.serialize_cdr(ballot_to_bag(data, store), "vpr_msgs/msg/Ballot"))
    msg = deserialize_message(raw, Ballot)
    assert msg.technique == "cohog" and msg.reference_set == "corridor/ref"
    assert list(msg.ids) == data.ids.tolist()
    assert np.allclose(msg.scores, data.scores) and msg.compute_time == pytest.approx(0.0123)
