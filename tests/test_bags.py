"""The bag reader: a topic the bag does not have yields no message (rosbags reads an empty
selection of connections as "all of them"), so every reader gets its own clear error instead of
another topic's messages."""
from __future__ import annotations

import pytest

from conftest import REPO
from vpr_msgs_py.bags import read_messages, topics_of
from vpr_msgs_py.dataset import BALLOT_TOPIC, GROUND_TRUTH_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC, REFERENCE_TOPIC

DATASET = REPO / "bags" / "corridor"
BALLOTS = REPO / "bags" / "corridor_ballots"


def test_a_topic_the_bag_does_not_have_yields_no_message():
    assert QUERY_TOPIC not in topics_of(BALLOTS)
    assert list(read_messages(BALLOTS, [QUERY_TOPIC, QUERY_COMPRESSED_TOPIC])) == []
    assert list(read_messages(BALLOTS, [])) == []


def test_present_and_absent_topics_together_yield_the_present_ones_only():
    topics = {topic for topic, _, _ in read_messages(BALLOTS, [GROUND_TRUTH_TOPIC, REFERENCE_TOPIC])}
    assert topics == {GROUND_TRUTH_TOPIC}
    assert {topic for topic, _, _ in read_messages(BALLOTS)} == {BALLOT_TOPIC, GROUND_TRUTH_TOPIC}


def test_the_player_finds_no_queries_in_a_ballots_bag():
    from vpr_voter.graph.player import query_frames

    assert query_frames(BALLOTS) == []


def test_a_ballots_bag_as_reference_set_says_it_has_no_reference_images():
    from vpr_technique_nodes.reference import load_reference
    from vpr_technique_nodes.technique import TechniqueError

    with pytest.raises(TechniqueError, match="no reference images"):
        load_reference(BALLOTS)


def test_a_dataset_bag_as_precomputed_matrix_says_it_has_no_ballots():
    from vpr_technique_nodes.precomputed import load_ballots_matrix
    from vpr_technique_nodes.technique import TechniqueError

    with pytest.raises(TechniqueError, match="has no ballots of technique 'HOG'"):
        load_ballots_matrix(DATASET, "HOG")
