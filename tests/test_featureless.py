"""Featureless frames (issue 23): a frame without structure, or a ranking whose best scores tie, is an
abstention, never a confident vote, on the live path (`Technique.vote`) and the offline one (compute)."""
from __future__ import annotations


import cv2
import numpy as np
import pytest

from conftest import CORRIDOR, REPO, SHARED, require_shared
from vpr_technique_nodes import registry
from vpr_technique_nodes.featureless import MIN_CONTRAST, contrast, is_featureless, synthetic_blanks, tied
from vpr_technique_nodes.reference import load_reference
from vpr_technique_nodes.technique import Query

NORDLAND = SHARED / "data" / "nordland"
CAMPUS = SHARED / "data" / "route-campus"


@pytest.fixture(scope="module")
def corridor_map():
    return load_reference(REPO / "bags" / "corridor")


def bundled_frames() -> list[np.ndarray]:
    """Every image of the bundled bags: Corridor's references and queries, the campus map and queries."""
    from vpr_msgs_py.dataset_bags import read_query_frames

    bags = REPO / "bags"
    images = load_reference(bags / "corridor").images + load_reference(bags / "campus" / "map").images
    return images + [f.image for b in ("corridor", "campus/queries") for f in read_query_frames(bags / b)]


@pytest.mark.parametrize("name, image", list(synthetic_blanks().items()))
def test_blank_near_blank_and_saturated_frames_are_featureless(name, image):
    """Black, grey, white; noise of sigma 1 and 2 grey levels on several levels; saturated (clipped)
    noise at 0 and 255: below the default contrast, at every camera size the data sets have."""
    assert contrast(image) < MIN_CONTRAST and is_featureless(image), name


def test_contrast_is_the_deviation_of_the_averaged_grey_image():
    """The definition: a sharp black/white step has the largest contrast, 127.5 grey levels, whatever the
    image size or channels; a structure survives the averaging, pixel noise does not."""
    step = np.zeros((480, 640), np.uint8)
    step[:, 320:] = 255
    assert contrast(step) == pytest.approx(127.5)
    assert contrast(cv2.cvtColor(step, cv2.COLOR_GRAY2BGR)) == pytest.approx(127.5)
    assert contrast(cv2.resize(step, (64, 32), interpolation=cv2.INTER_NEAREST)) == pytest.approx(127.5)
    noisy = np.clip(128 + np.random.default_rng(0).normal(0, 2, (480, 640, 3)), 0, 255).astype(np.uint8)
    assert np.std(cv2.cvtColor(noisy, cv2.COLOR_BGR2GRAY)) > 1 and contrast(noisy) < 0.2
    faint = noisy.copy()
    faint[:, :320] -= 10  # a faint edge: 10 grey levels
    assert contrast(faint) == pytest.approx(5, abs=0.5) and not is_featureless(faint)
    assert not is_featureless(noisy, min_contrast=0.0)  # 0 turns the gate off


def test_every_bundled_frame_has_structure():
    frames = bundled_frames()
    assert len(frames) == 111 + 111 + 72 + 36
    assert min(contrast(f) for f in frames) > 2 * MIN_CONTRAST


def test_a_sample_of_the_real_data_sets_has_structure():
    """Every 5th frame of Corridor, Nordland (winter and summer, with its darkest tunnel exits) and the
    campus route (benchmarks/bench_featureless.py measures all of them)."""
    files = sorted(require_shared(CORRIDOR).glob("*/*.jpg"))[::5] + sorted(require_shared(CAMPUS).glob("*.png"))[::5]
    files += [require_shared(NORDLAND) / kind / f"{n}.jpg" for kind in ("query", "ref") for n in range(0, 1000, 5)]
    files += [NORDLAND / "ref" / "199.jpg", NORDLAND / "ref" / "202.jpg"]  # the lowest contrast of the real frames
    low = [(contrast(cv2.imread(str(f))), f.name) for f in files]
    assert len(low) > 450 and not [x for x in low if x[0] < MIN_CONTRAST]


@pytest.mark.parametrize("name", ["hog", "sad", "cohog"])
def test_every_technique_abstains_on_a_blank_frame_and_votes_on_a_real_one(name, corridor_map):
    """Before: a black frame was place 0 with all-zero scores (hog, cohog: 0, 1, 2, ... in id order)."""
    technique = registry.create(name)
    technique.fit(corridor_map.images)
    for level in (0, 128, 255):
        ranking = technique.vote(Query(np.full((120, 160, 3), level, np.uint8)), 5)
        assert len(ranking.ids) == 0 and len(ranking.scores) == 0 and "contrast" in ranking.abstention
    ranking = technique.vote(Query(corridor_map.images[40]), 5)
    assert len(ranking.ids) == 5 and not ranking.abstention and ranking.ids[0] == 40


@pytest.mark.parametrize("name", ["hog", "cohog"])
def test_with_the_contrast_gate_off_a_blank_frame_ties_and_a_tie_is_an_abstention(name, corridor_map):
    """hog and cohog score a black frame 0 against every reference: the ranking gate abstains, at any K."""
    technique = registry.create(name)
    technique.fit(corridor_map.images[:20])
    technique.min_contrast = 0.0
    black = Query(np.zeros((120, 160, 3), np.uint8))
    assert np.all(technique.rank(black, 5).scores == 0)  # what a tie looks like
    for k in (1, 5):
        ranking = technique.vote(black, k)
        assert len(ranking.ids) == 0 and "tie" in ranking.abstention


def test_the_ranking_gate_is_a_tie_of_the_two_best_scores():
    """Tied: the best score is not above the second (by any margin); lower ranks may tie freely."""
    assert tied(np.array([0.5, 0.5, 0.1], np.float32)) and tied(np.zeros(20, np.float32))
    assert not tied(np.array([0.9, 0.5, 0.5], np.float32)) and not tied(np.array([0.5, 0.4999], np.float32))
    assert not tied(np.array([0.5], np.float32)) and not tied(np.zeros(0, np.float32))  # nothing to tie with
    from vpr_technique_nodes.precomputed import Precomputed

    matrix = np.array([[0.5, 0.5, 0.1], [0.1, 0.9, 0.5]], np.float32)
    technique = Precomputed(matrix_path="inline", label="X", matrix=matrix)
    from vpr_msgs_py.dataset import query_stamp_ns

    assert technique.vote(Query(None, query_stamp_ns(0)), 1).ids.tolist() == []  # K = 1 still sees the tie
    assert technique.vote(Query(None, query_stamp_ns(1)), 1).ids.tolist() == [1]


@pytest.mark.parametrize("name", ["hog", "sad"])
def test_the_offline_path_abstains_as_the_node_does(name, corridor_map):
    """vpr-ballots / vpr-evaluate rank through `Technique.votes`: a blank frame's row is all -1 there too."""
    from vpr_voter.evaluation import compute

    technique = registry.create(name)
    technique.fit(corridor_map.images)
    images = [corridor_map.images[3], np.zeros((120, 160, 3), np.uint8), corridor_map.images[7]]
    ids, scores = compute.rank_queries(technique, images, [0, 1, 2], 5, progress=False)
    assert ids[1].tolist() == [-1] * 5 and ids[0, 0] == 3 and ids[2, 0] == 7
    assert ids[2].tolist() == technique.vote(Query(images[2]), 5).ids.tolist()
