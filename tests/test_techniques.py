"""Techniques: agreement with VPR-Bench's matrices on Corridor, and their code paths on small inputs."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import PRECOMPUTED, corridor_matrix, corridor_truth, require_shared
from conftest import corridor_images as bundled_corridor_images
from vpr_msgs_py.dataset import query_stamp_ns
from vpr_technique_nodes import registry
from vpr_technique_nodes.cache import fit_cached
from vpr_technique_nodes.cnn import TORCH_MISSING
from vpr_technique_nodes.precomputed import load_vpr_bench_matrix
from vpr_technique_nodes.reference import load_reference
from vpr_technique_nodes.technique import Query, TechniqueError, top_k


def corridor_images(kind: str) -> list[np.ndarray]:
    return bundled_corridor_images(kind)  # decoded from bags/corridor, which holds the original JPEGs


def top1_accuracy(similarity: np.ndarray) -> float:
    truth = corridor_truth()
    return float(np.mean([np.argmax(row) in truth[q] for q, row in enumerate(similarity)]))


def agreement(name: str) -> tuple[float, float, float]:
    technique = registry.create(name)
    technique.fit(corridor_images("ref"))
    ours = technique.similarity_matrix(corridor_images("query"))
    theirs = corridor_matrix({"hog": "HOG", "cohog": "CoHOG"}[name])
    return float(np.corrcoef(ours.ravel(), theirs.ravel())[0, 1]), top1_accuracy(ours), top1_accuracy(theirs)


@pytest.mark.slow
@pytest.mark.extended  # CoHOG over all of Corridor: about 30 s
def test_cohog_agrees_with_vpr_bench():
    r, ours, theirs = agreement("cohog")
    assert theirs == pytest.approx(0.622, abs=1e-3)
    assert r >= 0.9
    assert abs(ours - theirs) <= 0.05


def test_hog_agrees_with_vpr_bench():
    """Issue 4's bound: Pearson r >= 0.99 and top-1 within 2 points of VPR-Bench's 0.477."""
    r, ours, theirs = agreement("hog")
    assert theirs == pytest.approx(0.477, abs=1e-3)
    assert r >= 0.99
    assert abs(ours - theirs) <= 0.02


def test_hog_on_gray_images_is_what_vpr_bench_did_not_run():
    """VPR-Bench's HOG saw colour images: converting to gray first moves r well below the bound."""
    technique = registry.create("hog", color=False)
    technique.fit(corridor_images("ref"))
    ours = technique.similarity_matrix(corridor_images("query"))
    theirs = corridor_matrix("HOG")
    assert float(np.corrcoef(ours.ravel(), theirs.ravel())[0, 1]) < 0.97


def test_top_k_orders_by_score_then_id_and_skips_unranked():
    ranking = top_k(np.array([0.5, 0.9, 0.5, -np.inf, 0.7]), 4)
    assert ranking.ids.tolist() == [1, 4, 0, 2] and ranking.scores.dtype == np.float32
    assert top_k(np.array([1.0, -np.inf]), 5).ids.tolist() == [0]


def test_sad_ranks_an_image_first_against_itself():
    rng = np.random.default_rng(0)
    refs = [rng.integers(0, 255, (120, 160, 3), dtype=np.uint8) for _ in range(10)]
    sad = registry.create("sad")
    sad.fit(refs)
    for i in (0, 7):
        ranking = sad.rank(Query(refs[i]), 3)
        assert ranking.ids[0] == i and ranking.scores[0] == pytest.approx(0.0, abs=1e-6)


def test_sad_nearest_equals_the_top_k_of_its_similarities():
    rng = np.random.default_rng(4)
    refs = [rng.integers(0, 255, (120, 160, 3), dtype=np.uint8) for _ in range(40)]
    refs[25] = refs[3].copy()  # equal distances: the lower id comes first
    sad = registry.create("sad")
    sad.fit(refs)
    for image in [refs[3], rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)]:
        descriptor = sad.describe([image])[0]
        fast, full = sad.nearest(descriptor, 6), top_k(sad.similarity(descriptor[None])[0], 6)
        assert fast.ids.tolist() == full.ids.tolist()
        assert np.allclose(fast.scores, full.scores, rtol=1e-5, atol=1e-6)
    assert sad.nearest(sad.describe([refs[3]])[0], 2).ids.tolist() == [3, 25]
    assert len(sad.nearest(descriptor, 100).ids) == 40


def test_sad_nearest_over_slices_of_a_large_map_equals_one_pass():
    from vpr_technique_nodes.sad import PARALLEL_FROM

    rng = np.random.default_rng(5)
    sad = registry.create("sad")
    sad.references = rng.normal(size=(2 * PARALLEL_FROM + 7, 768)).astype(np.float32)
    sad.references[PARALLEL_FROM + 3] = sad.references[11]  # a tie across slices: the lower id first
    query = sad.references[11] + rng.normal(0, 0.01, 768).astype(np.float32)
    sad.threads = 2
    sliced = sad.nearest(query, 10)
    sad.threads = 1
    single = sad.nearest(query, 10)
    assert sliced.ids.tolist() == single.ids.tolist() and sliced.ids[:2].tolist() == [11, PARALLEL_FROM + 3]
    assert np.array_equal(sliced.scores, single.scores)


def test_global_descriptor_matching_is_one_matrix_product():
    rng = np.random.default_rng(1)
    refs = [rng.integers(0, 255, (64, 64), dtype=np.uint8) for _ in range(5)]
    hog = registry.create("hog", size=64)
    hog.fit(refs)
    queries = hog.describe(refs)
    assert np.allclose(hog.similarity(queries), queries @ hog.references.T)
    assert np.allclose(np.diag(hog.similarity(queries)), 1.0, atol=1e-5)


def test_descriptor_cache_is_reused_and_keyed_by_parameters(tmp_path):
    rng = np.random.default_rng(2)
    refs = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(4)]
    first = registry.create("sad")
    assert fit_cached(first, refs, tmp_path) is False
    again = registry.create("sad")
    assert fit_cached(again, refs, tmp_path) is True
    assert np.array_equal(first.references, again.references)
    other = registry.create("sad", width=16, height=16)
    assert fit_cached(other, refs, tmp_path) is False  # new parameters: recomputed
    refs[0][0, 0, 0] ^= 1
    assert fit_cached(registry.create("sad"), refs, tmp_path) is False  # changed images: recomputed
    assert len(list(tmp_path.glob("*.npy"))) == 3


def test_precomputed_maps_frames_by_stamp_not_arrival_order(tmp_path):
    matrix = np.array([[0.1, 0.9, 0.2], [0.8, 0.1, 0.3]], np.float32)
    from vpr_technique_nodes.precomputed import Precomputed

    technique = Precomputed(matrix_path="inline", label="NetVLAD", matrix=matrix)
    assert technique.name == "NetVLAD"
    assert technique.rank(Query(None, query_stamp_ns(1)), 2).ids.tolist() == [0, 2]
    assert technique.rank(Query(None, query_stamp_ns(0)), 2).ids.tolist() == [1, 2]
    with pytest.raises(TechniqueError, match="maps to no query row"):
        technique.rank(Query(None, query_stamp_ns(5)), 2)
    with pytest.raises(TechniqueError, match="maps to no query row"):
        technique.rank(Query(None, query_stamp_ns(0) + 1), 2)


def test_precomputed_replays_a_ballots_bag():
    bag = Path(__file__).parent.parent / "bags" / "corridor_ballots"
    from vpr_technique_nodes.precomputed import Precomputed

    technique = Precomputed(matrix_path=str(bag), label="HybridNet")
    matrix = load_vpr_bench_matrix(require_shared(PRECOMPUTED / "HybridNet" / "precomputed_data_corrected.npy"))
    for q in (0, 50, 110):
        expected = top_k(matrix[q], 20)
        assert technique.rank(Query(None, query_stamp_ns(q)), 20).ids.tolist() == expected.ids.tolist()
    with pytest.raises(TechniqueError, match="no ballots of technique 'SIFT'"):
        Precomputed(matrix_path=str(bag), label="SIFT")


# torch is the optional CNN extra: these tests run where it is installed (CI) and say why they skip elsewhere.
requires_torch = pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason=f"torch is absent: {TORCH_MISSING}")


@pytest.mark.parametrize("name", ["alexnet", "netvlad"])
def test_cnn_without_torch_refuses_to_start_with_the_bootstrap_advice(name, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` now fails as if it were not installed
    with pytest.raises(TechniqueError) as error:
        registry.create(name, weights="weights.pt")
    assert str(error.value) == f"{name}: {TORCH_MISSING}"


@requires_torch
@pytest.mark.parametrize("name", ["alexnet", "netvlad"])
def test_cnn_refuses_to_start_without_weights_and_says_what_it_needs(name):
    with pytest.raises(TechniqueError, match="needs weights.*state_dict"):
        registry.create(name)


@requires_torch
def test_cnn_needs_cuda_when_asked_for_it(tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    path = tmp_path / "a.pt"
    torch.save({}, path)
    with pytest.raises(TechniqueError, match="no CUDA device"):
        registry.create("alexnet", weights=str(path), device="cuda")


@requires_torch
@pytest.mark.parametrize("name", ["alexnet", "netvlad"])
def test_cnn_loads_small_random_weights_and_ranks(name, tmp_path):
    """Random weights only drive the code paths: nothing here measures accuracy."""
    import torch

    from vpr_technique_nodes import cnn

    torch.manual_seed(0)
    if name == "alexnet":
        model = cnn.alexnet_conv3(width=16)
        state = {f"features.{k}": v for k, v in model.state_dict().items()}  # torchvision's key layout
        state["classifier.1.weight"] = torch.zeros(1)  # extra keys of a full AlexNet are ignored
    else:
        encoder, dim = cnn.vgg16_conv5(width=16)
        pool = cnn.netvlad_layer(dim, 8)
        state = {**{f"encoder.{k}": v for k, v in encoder.state_dict().items()},
                 **{f"pool.{k}": v for k, v in pool.state_dict().items()}}
    path = tmp_path / f"{name}.pt"
    torch.save(state, path)
    extra = {"clusters": 8} if name == "netvlad" else {}
    technique = registry.create(name, weights=str(path), width=16, **extra)
    rng = np.random.default_rng(3)
    refs = [rng.integers(0, 255, (120, 160, 3), dtype=np.uint8) for _ in range(6)]
    technique.fit(refs)
    assert technique.references.shape[0] == 6 and technique.references.dtype == np.float32
    assert np.allclose(np.linalg.norm(technique.references, axis=1), 1.0, atol=1e-4)
    ranking = technique.rank(Query(refs[4]), 3)
    assert len(ranking.ids) == 3 and ranking.scores[0] == pytest.approx(1.0, abs=1e-4)  # an image matches itself
    assert technique.similarity(technique.describe([refs[4]]))[0, 4] == pytest.approx(1.0, abs=1e-4)
    with pytest.raises(TechniqueError, match="does not fit the network"):
        registry.create(name, weights=str(path), width=8, **extra)


def test_reference_loading_errors_say_what_is_wrong(tmp_path):
    with pytest.raises(TechniqueError, match="set the `reference` parameter"):
        load_reference("")
    with pytest.raises(TechniqueError, match="neither a dataset bag nor a folder"):
        load_reference(tmp_path / "missing")
    with pytest.raises(TechniqueError, match="holds no images"):
        load_reference(tmp_path)
    with pytest.raises(TechniqueError, match="unknown technique 'orb'"):
        registry.create("orb")
    with pytest.raises(TechniqueError, match="has no parameter"):
        registry.create("hog", weights="x")


def test_reference_set_from_the_bundled_bag():
    refs = load_reference(Path(__file__).parent.parent / "bags" / "corridor")
    assert refs.name == "corridor/ref" and len(refs.images) == 111 and refs.images[0].shape == (120, 160, 3)


def test_cohog_local_entropy_equals_the_histogram_definition():
    from vpr_technique_nodes.cohog import local_entropy

    rng = np.random.default_rng(3)
    gray = (rng.integers(0, 6, size=(13, 17)) * 40).astype(np.uint8)  # few levels: long runs of equal values
    radius = 5
    expected = np.zeros(gray.shape)
    for y in range(gray.shape[0]):
        for x in range(gray.shape[1]):
            values = [gray[y + dy, x + dx] for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1)
                      if dy * dy + dx * dx <= radius * radius and 0 <= y + dy < gray.shape[0] and 0 <= x + dx < gray.shape[1]]
            _, counts = np.unique(values, return_counts=True)
            p = counts / counts.sum()
            expected[y, x] = -(p * np.log2(p)).sum()
    assert np.allclose(local_entropy(gray, radius), expected, atol=1e-12)
