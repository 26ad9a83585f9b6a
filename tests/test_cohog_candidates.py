"""CoHOG's candidate pre-selection: M references chosen by in-place region matching, then matched
convolutionally; M = 0, M >= the map, or -1 (the default) on a map up to CANDIDATES_FROM references is the
published technique, unchanged."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import REPO
from vpr_msgs_py.dataset_bags import read_query_frames
from vpr_technique_nodes import registry
from vpr_technique_nodes.cohog import CoHog
from vpr_technique_nodes.reference import load_reference
from vpr_technique_nodes.technique import Query, TechniqueError

CORRIDOR = REPO / "bags" / "corridor"


@pytest.fixture(scope="module")
def corridor():
    """20 of Corridor's references and 3 of its queries (queries 2, 9 and 15 match references near them)."""
    refs = load_reference(CORRIDOR).images[:20]
    queries = [f.image for f in read_query_frames(CORRIDOR)[:16]][2::6]
    reference = CoHog()
    reference.fit(refs)
    return refs, queries, reference.references


def fitted(descriptors, refs, **params) -> CoHog:
    technique = registry.create("cohog", **params)
    technique.fit(refs, descriptors=descriptors)
    return technique


def test_candidates_default_to_auto_in_the_registry_and_below_its_size_every_reference_is_matched(corridor):
    """Issue 26: -1 (auto) pre-selects AUTO_CANDIDATES above CANDIDATES_FROM references; the bundled maps
    stay below it, so their ballots are the full search's."""
    from vpr_technique_nodes import cohog

    assert registry.TECHNIQUES["cohog"][1]["candidates"] == -1
    assert registry.create("cohog").candidates == -1
    with pytest.raises(TechniqueError, match="candidates -2"):
        registry.create("cohog", candidates=-2)
    refs, queries, descriptors = corridor
    auto, full = fitted(descriptors, refs), fitted(descriptors, refs, candidates=0)
    assert auto.preselected == 0 and full.preselected == 0
    for image in queries:
        a, b = auto.rank(Query(image), 10), full.rank(Query(image), 10)
        assert a.ids.tolist() == b.ids.tolist() and np.array_equal(a.scores, b.scores)
    large = CoHog()
    large.references = np.zeros((cohog.CANDIDATES_FROM + 1, 1), np.float32)
    assert large.preselected == cohog.AUTO_CANDIDATES
    large.candidates = 0
    assert large.preselected == 0


def test_as_many_candidates_as_references_is_the_full_search(corridor):
    refs, queries, descriptors = corridor
    full, every = fitted(descriptors, refs), fitted(descriptors, refs, candidates=len(refs))
    for image in queries:
        a, b = full.rank(Query(image), 10), every.rank(Query(image), 10)
        assert a.ids.tolist() == b.ids.tolist() and np.allclose(a.scores, b.scores)


def test_preselected_references_keep_their_full_scores_and_nothing_else_is_ranked(corridor):
    refs, queries, descriptors = corridor
    full, few = fitted(descriptors, refs), fitted(descriptors, refs, candidates=5)
    for image in queries:
        regions, good = few.describe([image])[0], few.goodness(image)
        among = few.preselect(regions, good)
        assert len(among) == 5 and len(set(among.tolist())) == 5
        ranking = few.rank(Query(image), 10)
        assert len(ranking.ids) == 5 and set(ranking.ids.tolist()) == set(among.tolist())
        every = full.match(regions, good)  # the full search's score of every reference
        assert np.allclose(ranking.scores, every[ranking.ids.astype(int)], atol=1e-6)
        assert list(ranking.scores) == sorted(ranking.scores, reverse=True)


def test_preselection_ranks_by_the_in_place_match_of_the_selected_regions(corridor):
    refs, queries, descriptors = corridor
    technique = fitted(descriptors, refs, candidates=3)
    regions, good = technique.describe([queries[0]])[0], technique.goodness(queries[0])
    depth = 4 * technique.bins
    q = regions.reshape(-1, depth)[good]
    aligned = [float(np.sum(descriptors[r].reshape(-1, depth)[good] * q)) for r in range(len(refs))]
    expected = sorted(range(len(refs)), key=lambda r: (-aligned[r], r))[:3]
    assert technique.preselect(regions, good).tolist() == expected
