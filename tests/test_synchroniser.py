"""The synchroniser as a state machine: time is passed in, nothing sleeps."""
import numpy as np
import pytest

from vpr_msgs_py import BallotData
from vpr_voter.node.synchroniser import SyncConfig, Synchroniser


S = 1_000_000_000  # ns per second
TECHNIQUES = ("hog", "sad", "cohog")


def ballot(stamp, technique, ids=(1, 2), reference_set="corridor", reference_count=0):
    return BallotData(stamp, technique, reference_set, np.array(ids, dtype=np.int64), np.linspace(1, 0, len(ids)),
                      reference_count=reference_count)


def play(sync, first_stamp, frames, start_time, techniques=TECHNIQUES, period=0.1, skip=()):
    """Feed `frames` frames of every technique at `period` seconds, stamps from `first_stamp`; returns
    the decisions and the time after the last frame (polling as a node's timer does)."""
    decisions = []
    now = start_time
    for i in range(frames):
        stamp = first_stamp + int(i * period * S)
        for technique in techniques:
            if (i, technique) not in skip:
                decisions += sync.add(ballot(stamp, technique), now)
        now += period
        decisions += sync.poll(now)
    return decisions, now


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
    sync.reject("cohog")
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
    from vpr_voter.node.latency import LatencyWindow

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


def test_one_ballot_stamped_seconds_ahead_does_not_make_the_next_frames_late():
    """Before: the lone future frame timed out, was decided, and every later good frame was 'late'."""
    sync = Synchroniser(SyncConfig(timeout=0.5))
    decided, now = play(sync, 100 * S, 5, 0.0)
    future = 105 * S + S // 20  # 5 s ahead, between two frames: within max_stamp_jump, accepted
    sync.add(ballot(future, "hog"), now)
    more, now = play(sync, 100 * S + int(0.5 * S), 93, now)
    assert len([d for d in more if d.stamp_ns != future]) == 93  # every good frame decided
    assert sum(sync.counts[t]["late"] for t in TECHNIQUES) == 0


def test_a_ballot_stamped_years_ahead_is_rejected_and_counted():
    sync = Synchroniser(SyncConfig(timeout=0.5, max_stamp_jump_ns=10 * S))
    decided, now = play(sync, 100 * S, 5, 0.0)
    assert sync.add(ballot(100 * S + 3 * 365 * 86400 * S, "hog"), now) == []
    more, now = play(sync, 100 * S + int(0.5 * S), 93, now)
    assert len(more) == 93 and sync.counts["hog"]["stamp_jump"] == 1 and sync.frames["resets"] == 0


def test_playing_the_same_bag_twice_resets_once_and_decides_the_second_play():
    sync = Synchroniser(SyncConfig(timeout=0.5))
    first, now = play(sync, 1_600_000_000 * S, 111, 0.0)
    assert len(first) == 111
    second, now = play(sync, 1_600_000_000 * S, 111, now + 1.0)
    assert sync.frames["resets"] == 1 and len(sync.events) == 1 and "jumped back" in sync.events[0]
    assert len(second) >= 111 - 6  # decisions resume within one timeout (0.5 s = 5 frames)


def test_a_clock_jump_back_beyond_max_stamp_jump_resets_too():
    sync = Synchroniser(SyncConfig(timeout=0.5, max_stamp_jump_ns=10 * S))
    first, now = play(sync, 1000 * S, 20, 0.0)
    second, now = play(sync, 10 * S, 50, now)  # a clock reset to 10 s: far behind
    assert sync.frames["resets"] == 1 and len(second) >= 50 - 6


def test_a_stray_late_ballot_in_a_healthy_stream_does_not_reset():
    sync = Synchroniser(SyncConfig(timeout=0.5))
    decided, now = play(sync, 100 * S, 20, 0.0)
    for i in range(30):
        sync.add(ballot(100 * S, "hog"), now)  # the first frame again and again: late
        more, now = play(sync, 102 * S + int(i * 0.1 * S), 1, now)
        decided += more
    assert sync.frames["resets"] == 0 and sync.counts["hog"]["late"] == 30 and len(decided) == 50


def test_ballots_of_techniques_outside_voters_are_ignored_and_counted_unexpected():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=1.0))
    sync.add(ballot(5, "hog", ids=(1, 2)), 0.0)
    for name in ("made", "up", "names", "four"):
        sync.add(ballot(5, name, ids=(7, 8)), 0.0)
    [decision] = sync.add(ballot(5, "sad", ids=(1, 3)), 0.1)
    assert decision.voters == ("hog", "sad")
    assert all(sync.counts[n]["unexpected"] == 1 for n in ("made", "up", "names", "four"))


def test_a_rogue_reference_set_arriving_first_does_not_win_the_frame():
    """Before: the first ballot's reference set won the frame; the real ballots were dropped."""
    sync = Synchroniser(SyncConfig(timeout=1.0))
    sync.add(ballot(5, "rogue", ids=(99,), reference_set="elsewhere"), 0.0)
    for name in TECHNIQUES:
        sync.add(ballot(5, name), 0.0)
    [decision] = sync.poll(1.0)
    assert decision.reference_set == "corridor" and decision.voters == ("cohog", "hog", "sad")
    assert sync.reference_set == "corridor" and sync.counts["rogue"]["wrong_reference_set"] == 1
    sync.add(ballot(6, "rogue", ids=(99,), reference_set="elsewhere"), 2.0)  # fixed from now on
    assert sync.counts["rogue"]["wrong_reference_set"] == 2


def test_a_configured_reference_set_drops_every_other_set():
    sync = Synchroniser(SyncConfig(voters=("hog",), reference_set="corridor"))
    assert sync.add(ballot(5, "hog", reference_set="other"), 0.0) == []
    [decision] = sync.add(ballot(5, "hog"), 0.1)
    assert decision.reference_set == "corridor" and sync.counts["hog"]["wrong_reference_set"] == 1


def test_ids_beyond_the_reference_count_are_rejected_whatever_the_ballot_says():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), reference_set="corridor", reference_count=111))
    sync.add(ballot(5, "hog", ids=(1, 2), reference_count=0), 0.0)
    sync.add(ballot(5, "sad", ids=(1, 500), reference_count=0), 0.0)  # says nothing, names id 500
    sync.add(ballot(5, "sad", ids=(1, 5), reference_count=1000), 0.0)  # claims a bigger map
    [decision] = sync.poll(2.0)
    assert decision.voters == ("hog",) and sync.counts["sad"]["malformed"] == 1
    assert sync.counts["sad"]["wrong_reference_set"] == 1


def test_the_reference_count_is_learned_from_the_first_frame():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad")))
    sync.add(ballot(5, "hog", reference_count=111), 0.0)
    sync.add(ballot(5, "sad", reference_count=111), 0.0)
    assert sync.reference_count == 111
    sync.add(ballot(6, "hog", ids=(200,), reference_count=0), 0.1)
    assert sync.counts["hog"]["malformed"] == 1


def test_an_empty_ballot_is_an_abstention_not_a_duplicate_blocker():
    """Before: an empty ballot took the technique's place, and its real ballot was a 'duplicate'."""
    sync = Synchroniser(SyncConfig(voters=TECHNIQUES, timeout=1.0))
    sync.add(ballot(5, "hog", ids=()), 0.0)
    sync.add(ballot(5, "sad"), 0.0)
    assert sync.add(ballot(5, "hog", ids=(3, 4)), 0.1) == []
    [decision] = sync.add(ballot(5, "cohog"), 0.2)
    assert decision.voters == TECHNIQUES[::-1][:1] + ("hog", "sad") and decision.abstained == ()
    assert sync.counts["hog"]["duplicate"] == 0


def test_an_abstention_completes_a_frame_without_voting():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=10.0))
    sync.add(ballot(5, "sad"), 0.0)
    [decision] = sync.add(ballot(5, "hog", ids=()), 0.1)  # no waiting for the timeout
    assert decision.voters == ("sad",) and decision.abstained == ("hog",) and decision.missing == ()
    assert sync.counts["hog"]["abstained"] == 1


def test_frames_no_technique_sent_a_ballot_for_are_counted():
    sync = Synchroniser(SyncConfig(voters=TECHNIQUES, timeout=0.5))
    skip = {(i, t) for i in range(20, 32) for t in TECHNIQUES}  # 12 frames lost to everyone
    decided, now = play(sync, 100 * S, 60, 0.0, skip=skip)
    assert len(decided) == 48 and sync.frames["unseen"] == 12


def test_configuration_changes_apply_from_the_next_ballot():
    from dataclasses import replace

    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=10.0))
    sync.add(ballot(5, "hog"), 0.0)
    sync.configure(replace(sync.config, voters=("hog",)))
    [decision] = sync.poll(0.1)
    assert decision.voters == ("hog",)
    sync.configure(replace(sync.config, timeout=0.5, min_voters=2))
    sync.add(ballot(6, "hog"), 1.0)
    assert sync.poll(1.6) == [] and sync.frames["dropped"] == 1


# --- issue 23: what a peer on the ROS domain can do ---------------------------------------------------------


def test_twenty_thousand_made_up_names_keep_the_tracked_techniques_and_the_statuses_bounded():
    """Before: 20,000 random names grew the voter by 28 MiB and one /diagnostics array to 5,727 statuses."""
    from vpr_voter.node.latency import LatencyWindow
    from vpr_voter.node.core import VoterCore, VotingSettings
    from vpr_voter.node.diagnostics import VoterDiagnostics

    core = VoterCore(SyncConfig(timeout=0.5), VotingSettings(rule="plurality"))
    sync, cap = core.sync, core.sync.config.max_techniques
    decided, now = play(sync, 100 * S, 5, 0.0)
    rng = np.random.default_rng(23)
    names = ["".join(rng.choice(list("abcdefghijklmnopqrstuvwxyz"), 12)) for _ in range(20_000)]
    for i, name in enumerate(names):
        sync.add(ballot(100 * S + int(rng.integers(0, 10 * S)), name), now + i * 1e-5)
        if i % 1000 == 999:
            sync.reject(name)  # a malformed ballot of a new (untracked) name goes to the aggregate too
    statuses = VoterDiagnostics("/voter").statuses(core, "plurality", LatencyWindow(4), LatencyWindow(4))
    assert len(sync.tracked) == cap and set(TECHNIQUES) <= set(sync.tracked)  # the first names keep their places
    assert len(sync.counts) <= cap and len(sync.seen) <= cap and len(sync.technique_newest) <= cap
    assert len(statuses) == cap + 1 and sync.frames["technique_limit"] == len(names) + 20 - (cap - len(TECHNIQUES))
    decisions = statuses[-1]
    assert decisions.level == "WARN" and "technique_limit" in decisions.message
    assert dict(decisions.values)["techniques_tracked"] == ", ".join(sorted(sync.tracked))
    assert len(sync.events) == 1 and "technique_limit" in sync.events[0]
    more, now = play(sync, 110 * S, 80, now + 1.0)  # the graph's own techniques still vote (once the names stop)
    voted = {d.stamp_ns for d in more + sync.poll(now + 1.0) if set(TECHNIQUES) <= set(d.voters)}
    assert {110 * S + i * S // 10 for i in range(60, 80)} <= voted


def test_a_new_name_takes_the_place_of_a_long_silent_one_when_the_table_is_full():
    sync = Synchroniser(SyncConfig(timeout=0.5, max_techniques=4))
    for i, name in enumerate(("a", "b", "c", "d")):
        sync.add(ballot(100 * S, name), 0.0 + i * 0.01)
    sync.add(ballot(100 * S, "hog"), 1.0)  # every place taken by a live name: dropped
    assert "hog" not in sync.tracked and sync.frames["technique_limit"] == 1
    sync.add(ballot(101 * S, "b"), 70.0)
    sync.add(ballot(101 * S, "hog"), 70.0)  # "a" has been silent for a minute: hog takes its place
    assert sorted(sync.tracked) == ["b", "c", "d", "hog"] and "a" not in sync.counts and "a" not in sync.expected()


def test_a_configured_voter_is_tracked_whatever_the_made_up_names_did():
    sync = Synchroniser(SyncConfig(voters=TECHNIQUES, timeout=0.5, max_techniques=4))
    for i in range(100):
        sync.add(ballot(100 * S, f"made{i}"), 0.0)
    assert sum(sync.counts[f"made{i}"]["unexpected"] for i in range(4)) == 4 and sync.frames["technique_limit"] == 96
    decided, now = play(sync, 100 * S, 5, 0.1)
    assert len(decided) == 5 and all(d.voters == ("cohog", "hog", "sad") for d in decided)


def test_a_technique_name_longer_than_the_limit_is_not_tracked():
    from vpr_voter.node.synchroniser import MAX_NAME_CHARS

    sync = Synchroniser(SyncConfig(timeout=0.5))
    assert sync.add(ballot(100 * S, "x" * (MAX_NAME_CHARS + 1)), 0.0) == [] and not sync.tracked
    assert sync.frames["technique_limit"] == 1


def rogue_first_then_the_graph(voters=(), rogue="rogue", techniques=TECHNIQUES):
    """A ballot naming evil/ref, alone and first, then 10 frames of `techniques` naming corridor."""
    sync = Synchroniser(SyncConfig(voters=voters, timeout=0.5))
    sync.add(ballot(99 * S, rogue, ids=(7,), reference_set="evil/ref", reference_count=8), 0.0)
    early = sync.poll(1.0)  # its frame timed out before any other ballot came
    decided, now = play(sync, 100 * S, 10, 1.0, techniques=techniques)
    return sync, early, decided + sync.poll(now + 1.0)


@pytest.mark.parametrize("voters, rogue", [((), "rogue"), (TECHNIQUES, "hog")])
def test_a_rogue_first_ballot_does_not_fix_the_reference_set(voters, rogue):
    """Before: the first decided frame fixed the set: a lone rogue ballot locked out all 10 frames."""
    sync, early, decided = rogue_first_then_the_graph(voters, rogue)
    assert [d.stamp_ns for d in decided if d.voters == ("cohog", "hog", "sad")] == [100 * S + i * S // 10 for i in
                                                                                    range(10)]
    assert sync.reference_set == "corridor" and all(d.reference_set == "corridor" for d in decided)
    assert sync.reference_count == 0  # the graph's ballots state none: the rogue's 8 was not learned


def test_a_one_technique_graph_learns_its_reference_set_over_the_first_frames():
    from vpr_voter.node.synchroniser import LEARN_FRAMES

    sync = Synchroniser(SyncConfig(timeout=0.5))
    out, now = [], 0.0
    for i in range(10):
        out += sync.add(ballot(100 * S + i * S // 10, "hog", reference_count=111), now)
        now += 0.1
        out += sync.poll(now)
        if len(out) < LEARN_FRAMES:
            assert sync.reference_set == "", len(out)
    out += sync.poll(now + 1.0)
    assert len(out) == 10 and all(d.reference_set == "corridor" and d.voters == ("hog",) for d in out)
    assert sync.reference_set == "corridor" and sync.reference_count == 111


def test_a_one_technique_graph_beside_a_rogue_set_waits_for_more_evidence_and_still_decides():
    sync, early, decided = rogue_first_then_the_graph(techniques=("hog",))
    assert sync.reference_set == ""  # one technique for each set: a tie
    assert len(decided) == 10 and all(d.reference_set == "corridor" and d.voters == ("hog",) for d in decided)


def test_many_techniques_fix_the_reference_set_at_the_first_frame():
    sync = Synchroniser(SyncConfig(timeout=0.5))
    decided, now = play(sync, 100 * S, 1, 0.0)
    decided += sync.poll(now + 1.0)
    assert len(decided) == 1 and sync.reference_set == "corridor"


def rogue_ahead(sync, frames, offset_s=8.5, ratchet=True, now=0.0):
    """hog, sad and cohog at 10 Hz, and a second publisher as "hog" every 0.1 s stamped `offset_s` ahead of
    the newest stamp on the topic (its own included when `ratchet`, else the graph's)."""
    decided, newest = [], 100 * S
    for i in range(frames):
        stamp = 100 * S + i * S // 10
        for technique in TECHNIQUES:
            decided += sync.add(ballot(stamp, technique), now)
        newest = max(newest, stamp)
        rogue = (newest if ratchet else stamp) + int(offset_s * S)
        decided += sync.add(ballot(rogue, "hog", ids=(66,)), now + 0.05)
        newest = max(newest, rogue) if ratchet else newest
        now += 0.1
        decided += sync.poll(now)
    return decided, now


@pytest.mark.parametrize("voters", [(), TECHNIQUES])
def test_a_second_hog_stamping_ahead_cannot_push_the_graph_out(voters):
    """Before: the rogue dragged the newest stamp ahead 8.5 s at a time: 49 of 50 frames were stamp jumps."""
    sync = Synchroniser(SyncConfig(voters=voters, timeout=0.5))
    decided, now = rogue_ahead(sync, 50)
    graph = [d for d in decided if d.stamp_ns < 108 * S]
    assert [d.stamp_ns for d in graph] == [100 * S + i * S // 10 for i in range(50)]
    assert all(d.voters == ("cohog", "hog", "sad") and d.ballots[1].ids.tolist() == [1, 2] for d in graph)
    assert sum(sync.counts[t]["stamp_jump"] for t in ("sad", "cohog")) == 0 and sync.counts["hog"]["stamp_jump"] >= 48


def test_two_techniques_hold_the_stamp_jump_check_between_them():
    """With two techniques the check runs from the interval between their newest stamps: one running
    ahead (or behind) cannot push the other out."""
    sync = Synchroniser(SyncConfig(timeout=0.5))
    now, decided = 0.0, []
    for i in range(60):
        stamp = 100 * S + i * S // 10
        decided += sync.add(ballot(stamp, "hog"), now)
        decided += sync.add(ballot(stamp + 9 * S + i * S, "made"), now)  # runs ahead a second a frame
        now += 0.1
        decided += sync.poll(now)
    decided += sync.poll(now + 1.0)
    assert sync.counts["hog"]["stamp_jump"] == 0
    assert [d.stamp_ns for d in decided if "hog" in d.voters] == [100 * S + i * S // 10 for i in range(60)]


def test_two_publishers_under_one_name_are_counted_and_warned():
    from vpr_voter.node.latency import LatencyWindow
    from vpr_voter.node.core import VoterCore, VotingSettings
    from vpr_voter.node.diagnostics import VoterDiagnostics

    core = VoterCore(SyncConfig(voters=TECHNIQUES, timeout=0.5), VotingSettings(rule="plurality"))
    diagnostics = VoterDiagnostics("/voter")
    rogue_ahead(core.sync, 20, ratchet=False)  # hog's stamps go back and forth
    statuses = {s.hardware_id: s for s in diagnostics.statuses(core, "plurality", LatencyWindow(4), LatencyWindow(4))}
    assert core.sync.counts["hog"]["two_sources"] >= 10
    assert statuses["hog"].level == "WARN" and "two_sources" in statuses["hog"].message
    assert all(core.sync.counts[t]["two_sources"] == 0 and statuses[t].level == "OK" for t in ("sad", "cohog"))
    assert len(core.sync.events) == 1 and "'hog'" in core.sync.events[0]


def test_two_different_ballots_of_one_technique_for_one_stamp_are_two_sources():
    sync = Synchroniser(SyncConfig(voters=("hog", "sad"), timeout=0.5))
    sync.add(ballot(5, "hog", ids=(1, 2)), 0.0)
    sync.add(ballot(5, "hog", ids=(1, 2)), 0.0)  # the same ballot again (a redelivery): a plain duplicate
    assert sync.counts["hog"]["two_sources"] == 0 and sync.counts["hog"]["duplicate"] == 1
    sync.add(ballot(5, "hog", ids=(9, 8)), 0.0)
    sync.add(ballot(6, "sad", ids=(1, 2)), 0.0)
    sync.add(ballot(6, "sad", ids=(1, 2), reference_set="elsewhere"), 0.0)
    assert sync.counts["hog"]["two_sources"] == 1 and sync.counts["sad"]["two_sources"] == 1


def test_one_source_with_jitter_reordering_and_a_bag_replay_restart_is_not_two_sources():
    sync = Synchroniser(SyncConfig(timeout=0.5))
    rng = np.random.default_rng(7)
    now, out = 0.0, []
    for play_no in range(2):  # the bag played twice
        for i in range(60):
            stamp = 100 * S + i * S // 10 + int(rng.integers(-30, 30)) * 1_000_000  # stamps 0.1 s +- 30 ms apart
            for technique in rng.permutation(TECHNIQUES):  # arrivals in any order
                out += sync.add(ballot(stamp, str(technique)), now + rng.uniform(0, 0.05))
            if i % 20 == 10:  # the skip of a slow technique: an abstention out of order
                out += sync.add(ballot(stamp - S // 10, "cohog", ids=()), now)
            now += 0.1
            out += sync.poll(now)
        now += 1.0
    assert sync.frames["resets"] == 1 and len(out) >= 110
    assert all(sync.counts[t]["two_sources"] == 0 for t in TECHNIQUES)
