"""vpr_msgs_py validation: malformed ballots are rejected with an error that names the problem."""
import numpy as np
import pytest

from vpr_msgs_py import BallotData, InvalidBallotError, ns_to_stamp, stamp_to_ns


def ballot(**overrides):
    fields = dict(stamp_ns=5, technique="hog", reference_set="corridor", ids=[3, 1, 2], scores=[0.9, 0.5, 0.1])
    fields.update(overrides)
    return BallotData(**fields)


def test_a_good_ballot_is_kept_as_uint32_ids_and_float32_scores():
    b = ballot()
    assert b.ids.dtype == np.uint32 and b.ids.tolist() == [3, 1, 2]
    assert b.scores.dtype == np.float32 and b.k == 3


def test_an_empty_ballot_is_valid():
    assert ballot(ids=[], scores=[]).k == 0


@pytest.mark.parametrize(
    "overrides, words",
    [
        (dict(ids=[1, 2], scores=[0.1]), "2 ids but 1 scores"),
        (dict(scores=[0.9, float("nan"), 0.1]), "NaN or infinite"),
        (dict(scores=[0.9, float("inf"), 0.1]), "NaN or infinite"),
        (dict(ids=[3, 1, 3]), "[3] more than once"),
        (dict(technique=""), "empty technique name"),
        (dict(ids=[3, -1, 2]), "outside [0, 2**32)"),
        (dict(ids=[0.5, 1.0, 2.0]), "must be integers"),
        (dict(ids=[3, 1, 20], reference_count=10), "only 10 references"),
    ],
)
def test_malformed_ballots_are_rejected_naming_the_problem(overrides, words):
    with pytest.raises(InvalidBallotError) as caught:
        ballot(**overrides)
    assert words in str(caught.value)
    assert isinstance(caught.value, ValueError)


def test_stamps_round_trip_through_nanoseconds():
    class Time:
        sec, nanosec = ns_to_stamp(12_345_678_901)

    assert (Time.sec, Time.nanosec) == (12, 345_678_901)
    assert stamp_to_ns(Time) == 12_345_678_901
    with pytest.raises(ValueError, match="negative"):
        ns_to_stamp(-1)
