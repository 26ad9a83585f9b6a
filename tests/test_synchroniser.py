"""The synchroniser as a state machine: time is passed in, nothing sleeps."""
import numpy as np
import pytest

from vpr_msgs_py import BallotData
from vpr_voter.synchroniser import SyncConfig, Synchroniser


def ballot(stamp, technique, ids=(1, 2), reference_set="corridor"):
    return BallotData(stamp, technique, reference_set, np.array(ids), np.linspace(1, 0, len(ids)))


def test_a_frame_is_decided_when_every_expected_ballot_is_in():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=1.0))
    assert sync.add(ballot(5, "hog"), now=0.0) == []
    [decision] = sync.add(ballot(5, "sad"), now=0.1)
    assert decision.stamp_ns == 5 and decision.voters == ("hog", "sad") and decision.missing == () and decision.complete


def test_timeout_decides_with_at_least_min_voters_and_names_the_missing():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad", "cohog"), timeout=1.0, min_voters=2))
    sync.add(ballot(5, "hog"), 0.0)
    sync.add(ballot(5, "sad"), 0.2)
    assert sync.poll(0.9) == []
    [decision] = sync.poll(1.0)
    assert decision.missing == ("cohog",) and not decision.complete
    assert sync.counts["cohog"]["missing"] == 1


def test_too_few_ballots_after_timeout_drop_the_frame_and_count_it():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=1.0, min_voters=2))
    sync.add(ballot(5, "hog"), 0.0)
    assert sync.poll(2.0) == []
    assert sync.frames["dropped"] == 1


def test_late_duplicate_and_foreign_reference_set_ballots_are_dropped_and_counted():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=1.0))
    sync.add(ballot(5, "hog", ids=(1, 2)), 0.0)
    sync.add(ballot(5, "hog", ids=(9, 8)), 0.1)  # second ballot of hog: the first wins
    sync.add(ballot(5, "sad", reference_set="other"), 0.1)
    [decision] = sync.add(ballot(5, "sad"), 0.2)
    assert decision.ballots[0].ids.tolist() == [1, 2]
    assert sync.add(ballot(5, "sad"), 0.3) == []  # after the decision: late
    assert sync.counts["hog"]["duplicate"] == 1
    assert sync.counts["sad"]["wrong_reference_set"] == 1
    assert sync.counts["sad"]["late"] == 1
    sync.malformed("cohog")
    assert sync.counts["cohog"]["malformed"] == 1


def test_decisions_come_out_in_stamp_order():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=1.0))
    sync.add(ballot(10, "hog"), 0.0)
    assert sync.add(ballot(20, "hog"), 0.0) == []
    assert sync.add(ballot(20, "sad"), 0.1) == []  # complete, but frame 10 is older and pending
    decisions = sync.add(ballot(10, "sad"), 0.2)
    assert [d.stamp_ns for d in decisions] == [10, 20]


def test_pending_frames_are_bounded_oldest_first_out():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=10.0, max_pending=3))
    out = []
    for stamp in range(1, 6):
        out += sync.add(ballot(stamp, "hog"), 0.0)
    assert [d.stamp_ns for d in out] == [1, 2] and len(sync.pending) == 3
    assert sync.frames["evicted"] == 2


def test_slop_joins_restamped_ballots():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=1.0, slop_ns=1000))
    sync.add(ballot(5000, "hog"), 0.0)
    [decision] = sync.add(ballot(5600, "sad"), 0.0)
    assert decision.stamp_ns == 5000 and len(decision.ballots) == 2


def test_learned_voters_wait_until_the_set_is_stable():
    sync = Synchroniser(SyncConfig(timeout=1.0))
    assert sync.add(ballot(1, "hog"), 0.0) == []  # hog just appeared: wait
    assert sync.add(ballot(1, "sad"), 0.5) == []
    [first] = sync.poll(1.0)  # frame 1 timed out with both
    assert first.voters == ("hog", "sad")
    sync.add(ballot(2, "hog"), 2.0)
    [second] = sync.add(ballot(2, "sad"), 2.1)  # set stable: decided as soon as complete
    assert second.stamp_ns == 2


def test_a_stopped_technique_is_missing_then_counted_back_in():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=1.0))
    sync.add(ballot(1, "hog"), 0.0)
    [d1] = sync.poll(1.0)
    assert d1.missing == ("sad",)
    sync.add(ballot(2, "hog"), 2.0)
    [d2] = sync.add(ballot(2, "sad"), 2.1)
    assert d2.missing == () and d2.complete


def test_invalid_configuration_is_refused():
    with pytest.raises(ValueError, match="min_voters"):
        SyncConfig(min_voters=0)


def test_latency_window_keeps_the_last_samples_in_fixed_memory():
    from vpr_voter.latency import LatencyWindow

    window = LatencyWindow(4)
    assert window.percentile(99) == 0.0 and len(window) == 0
    for seconds in [0.010, 0.001, 0.002, 0.003, 0.004, 0.005]:
        window.add(seconds)
    assert window.count == 6 and len(window) == 4
    assert window.maximum == 0.010  # over the whole run
    assert window.percentile(50) == np.percentile([0.002, 0.003, 0.004, 0.005], 50)  # the last four only
    assert window.percentile(100) == 0.005
    with pytest.raises(ValueError, match="at least one sample"):
        LatencyWindow(0)
