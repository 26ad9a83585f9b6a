"""The names of the vpr nodes' /diagnostics statuses (`vpr_msgs_py.diagnostics`): made by the nodes and
read by vpr-launch, vpr-play and the tests through one pair of functions."""
import pytest

from vpr_msgs_py.diagnostics import (BALLOT_READERS, BALLOTS_OF, DECISIONS, TECHNIQUE, StatusName, ballot_readers,
                                     parse_status_name, status_name)


@pytest.mark.parametrize("node, kind, subject, name", [
    ("/hog", TECHNIQUE, "hog", "/hog: technique hog"),
    ("/robot1/hybridnet", TECHNIQUE, "HybridNet", "/robot1/hybridnet: technique HybridNet"),
    ("/voter", BALLOTS_OF, "sad", "/voter: ballots of sad"),
    ("/robot1/voter", DECISIONS, "", "/robot1/voter: decisions"),
])
def test_a_status_name_reads_back_as_its_node_kind_and_subject(node, kind, subject, name):
    assert status_name(node, kind, subject) == name
    assert parse_status_name(name) == StatusName(node, kind, subject)


@pytest.mark.parametrize("name", ["/hog", "/hog: technique", "/hog: something else", ": decisions",
                                  "/voter: decisions of", "/voter: ballots ofsad", "cpu: load"])
def test_other_status_names_are_not_read_as_the_nodes(name):
    assert parse_status_name(name) is None


def test_a_name_the_others_could_not_read_is_refused_where_it_is_made():
    with pytest.raises(ValueError, match="unknown status kind"):
        status_name("/voter", "latency")
    with pytest.raises(ValueError, match="needs a subject"):
        status_name("/hog", TECHNIQUE)
    with pytest.raises(ValueError, match="has no subject"):
        status_name("/voter", DECISIONS, "rule")


def test_the_ballot_readers_come_only_from_a_technique_status_with_a_count():
    assert ballot_readers(status_name("/hog", TECHNIQUE, "hog"), {BALLOT_READERS: "2"}) == ("/hog", 2)
    assert ballot_readers(status_name("/voter", BALLOTS_OF, "hog"), {BALLOT_READERS: "2"}) is None
    assert ballot_readers(status_name("/hog", TECHNIQUE, "hog"), {BALLOT_READERS: "n/a"}) is None
    assert ballot_readers(status_name("/hog", TECHNIQUE, "hog"), {}) is None
