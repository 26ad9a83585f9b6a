"""Issue 26: compact descriptors (PCA-whitening learnt from the map, int8 rows), maps described in a stream,
and a memory-mapped descriptor cache keyed by the map's identity (a start from the cache decodes no image)."""
from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from conftest import REPO
from vpr_technique_nodes import compact, reference, registry
from vpr_technique_nodes.cache import cache_file, fit_cached
from vpr_technique_nodes.reference import load_reference, open_reference
from vpr_technique_nodes.sad import Sad
from vpr_technique_nodes.technique import Query, TechniqueError


@pytest.fixture(scope="module")
def corridor():
    return load_reference(REPO / "bags" / "corridor").images  # 111 references


@pytest.fixture
def folder(tmp_path, corridor):
    """A folder map of 40 Corridor references (PNG, lossless)."""
    path = tmp_path / "map"
    path.mkdir()
    for i, image in enumerate(corridor[:40]):
        cv2.imwrite(str(path / f"{i}.png"), image)
    return path


def hog(dims: int = -1, **p):
    """HOG on 128 px; dims -1 (the default: the full descriptor on maps this small) is left to the registry."""
    return registry.create("hog", size=128, **({"dims": dims} if dims != -1 else {}), **p)


def test_the_projection_whitens_the_sample_and_round_trips_as_one_float_array():
    rng = np.random.default_rng(0)
    sample = (rng.normal(size=(400, 6)) * [9, 5, 3, 2, 1, 0.5]) @ rng.normal(size=(6, 30))
    p = compact.fit_projection(sample.astype(np.float32), 4)
    y = (sample.astype(np.float32) - p.mean) @ p.basis
    assert p.dims == 4 and np.allclose(np.cov(y.T), np.eye(4), atol=1e-3)  # whitened: unit variance, decorrelated
    again = compact.Projection.from_array(p.to_array())
    assert p.to_array().dtype == np.float32 and np.array_equal(again.project(sample), p.project(sample))
    assert np.allclose(np.linalg.norm(p.project(sample), axis=1), 1.0, atol=1e-5)
    assert compact.fit_projection(sample[:3].astype(np.float32), 4).dims == 2  # at most the sample's rank


def test_int8_rows_give_the_dot_product_of_the_projected_descriptors():
    rng = np.random.default_rng(1)
    y = rng.normal(size=(3000, 64)).astype(np.float32)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    rows, scales = compact.encode(y)
    queries = y[:5] + rng.normal(0, 0.05, (5, 64)).astype(np.float32)
    assert rows.dtype == np.int8 and np.abs(compact.similarity(queries, rows, scales) - queries @ y.T).max() < 0.02


def test_small_maps_keep_the_full_descriptor_bit_for_bit(corridor):
    """dims -1 (the default) below COMPACT_FROM: the full descriptor, as before issue 26."""
    auto, full = registry.create("hog"), registry.create("hog", dims=0)
    full.describe_threads = 1
    auto.fit(corridor[:20])
    full.fit(corridor[:20])
    assert auto.projection is None and auto.references.dtype == np.float32
    assert np.array_equal(auto.references, full.references)
    assert np.array_equal(full.references, full.describe(corridor[:20]))


def test_two_threads_describe_the_map_as_one_does(corridor, monkeypatch):
    monkeypatch.setattr("vpr_technique_nodes.technique.DESCRIBE_CHUNK", 16)
    one, two, told = hog(dims=0), hog(dims=0), []
    one.describe_threads, two.describe_threads = 1, 2
    one.fit(corridor)
    two.fit(corridor, progress=lambda done, total: told.append((done, total)))
    assert np.array_equal(one.references, two.references)
    assert told == [(min(s + 16, 111), 111) for s in range(0, 111, 16)]


def test_a_compact_map_ranks_like_the_full_one_and_rerank_restores_the_full_scores(corridor, monkeypatch):
    monkeypatch.setattr(compact, "SAMPLE", 64)  # the basis from a sample, the rest projected as it comes
    full, small, exact = hog(dims=0), hog(dims=48), hog(dims=48, rerank=10)
    for t in (full, small, exact):
        t.fit(corridor)
    assert small.references.dtype == np.int8 and small.references.shape == (111, 48) and small.full is None
    queries = [Query(cv2.GaussianBlur(image, (5, 5), 1.5)) for image in corridor[::5]]
    truth = list(range(0, 111, 5))
    assert [b.ids[0] for b in full.votes(queries, 5)] == truth
    assert [b.ids[0] for b in small.votes(queries, 5)] == truth
    reranked, full_votes = exact.votes(queries, 5), full.votes(queries, 5)
    for a, b in zip(reranked, full_votes):
        assert a.ids[0] == b.ids[0] and np.allclose(a.scores[0], b.scores[0], atol=1e-6)


def test_dims_is_refused_for_a_technique_that_does_not_match_by_dot_product(corridor):
    with pytest.raises(TechniqueError, match="dims 8.*set dims 0"):
        Sad(dims=8).fit(corridor[:5])


@pytest.mark.parametrize("dims", [-1, 24])
def test_a_start_from_the_cache_decodes_one_image_and_maps_the_file(folder, tmp_path, monkeypatch, dims):
    """Before: the cache key hashed every reference image, so each start decoded the whole map."""
    cache = tmp_path / "cache"
    first = open_reference(folder)
    built = hog(dims=dims)
    assert fit_cached(built, first.images, cache, identity=first.identity) is False
    decoded = []
    read = cv2.imread
    monkeypatch.setattr(cv2, "imread", lambda path, *flags: decoded.append(path) or read(path, *flags))
    again = open_reference(folder)
    technique = hog(dims=dims)
    assert fit_cached(technique, again.images, cache, identity=again.identity) is True
    assert len(decoded) == 1  # the first reference, to check that the file is this map's
    assert isinstance(technique.references, np.memmap) and np.array_equal(technique.references, built.references)
    queries = [Query(image) for image in load_reference(folder).images[::7]]
    assert [b.ids.tolist() for b in technique.votes(queries, 3)] == [b.ids.tolist() for b in built.votes(queries, 3)]


def test_the_node_path_and_the_offline_path_give_identical_compact_ballots(folder, tmp_path, monkeypatch):
    monkeypatch.setattr(compact, "SAMPLE", 16)
    lazy = open_reference(folder)
    live = hog(dims=16, rerank=4)
    fit_cached(live, lazy.images, tmp_path / "cache", identity=lazy.identity)
    offline = hog(dims=16, rerank=4)
    images = load_reference(folder).images
    offline.fit(images)
    queries = [Query(image) for image in images[::3]]
    for a, b in zip(live.votes(queries, 5), offline.votes(queries, 5)):
        assert a.ids.tolist() == b.ids.tolist() and np.array_equal(a.scores, b.scores)
    assert isinstance(live.full, np.memmap)  # rerank reads the full descriptors from the cache file


def test_a_changed_map_is_rebuilt_with_one_line_naming_the_cache(folder, tmp_path, corridor):
    cache, said = tmp_path / "cache", []
    first = open_reference(folder)
    fit_cached(hog(), first.images, cache, warn=said.append, identity=first.identity)
    cv2.imwrite(str(folder / "3.png"), corridor[90])  # the map changed: another image for place 3
    changed = open_reference(folder)
    technique = hog()
    assert fit_cached(technique, changed.images, cache, warn=said.append, identity=changed.identity) is False
    path = cache_file(technique, [], cache, changed.identity)
    assert len(said) == 1 and str(path) in said[0] and "map changed" in said[0] and "rebuilt" in said[0], said
    assert np.array_equal(technique.references[3], technique.describe([corridor[90]])[0])
    assert fit_cached(hog(), changed.images, cache, warn=said.append, identity=changed.identity) is True
    assert len(said) == 1
    compact_map = hog(dims=8)  # a compact map of the changed map: the full file of the old one must not survive it
    fit_cached(compact_map, changed.images, cache, warn=said.append, identity=changed.identity)
    cv2.imwrite(str(folder / "5.png"), corridor[80])
    again = open_reference(folder)
    fit_cached(hog(dims=8), again.images, cache, warn=said.append, identity=again.identity)
    assert len(said) == 2 and "map changed" in said[1] and not path.exists()  # the old full map went with it


def test_a_foreign_cache_file_is_rebuilt_with_one_line(folder, tmp_path, corridor):
    """A file of another map under this map's name (its record copied too): its first row gives it away."""
    cache, said = tmp_path / "cache", []
    refs = open_reference(folder)
    technique = hog()
    fit_cached(technique, refs.images, cache, identity=refs.identity)
    path = cache_file(technique, [], cache, refs.identity)
    np.save(path, technique.describe(corridor[60:100]))
    again = hog()
    assert fit_cached(again, refs.images, cache, warn=said.append, identity=refs.identity) is False
    assert len(said) == 1 and str(path) in said[0] and "another map" in said[0], said
    assert np.array_equal(again.references, technique.references)


@pytest.mark.parametrize("damaged", ["", "-scales", "-projection"])
def test_a_damaged_compact_file_is_rebuilt_with_one_line(folder, tmp_path, damaged):
    cache, said = tmp_path / "cache", []
    refs = open_reference(folder)
    built = hog(dims=12)
    fit_cached(built, refs.images, cache, identity=refs.identity)
    files = {p.stem.rsplit("-", 1)[-1]: p for p in cache.glob("*-pca12-*.npy")}
    target = files[damaged[1:]] if damaged else next(p for k, p in files.items() if k not in ("scales", "projection"))
    np.save(target, np.array([{"a": 1}] * 40, dtype=object), allow_pickle=True)
    again = hog(dims=12)
    assert fit_cached(again, refs.images, cache, warn=said.append, identity=refs.identity) is False
    assert len(said) == 1 and target.name in said[0] and "rebuilt" in said[0], said
    assert np.array_equal(again.references, built.references) and np.array_equal(again.scales, built.scales)
    assert fit_cached(hog(dims=12), refs.images, cache, warn=said.append, identity=refs.identity) is True


def test_a_bag_map_is_keyed_by_its_metadata_and_read_in_one_pass(tmp_path, monkeypatch):
    bag = REPO / "bags" / "corridor"
    refs = open_reference(bag)
    assert refs.identity["references"] == 111 and refs.identity["bag"] == str(bag.resolve())
    passes = []
    messages = reference.LazyImages._messages
    monkeypatch.setattr(reference.LazyImages, "_messages", lambda self: passes.append(1) or messages(self))
    technique = registry.create("sad")
    assert fit_cached(technique, refs.images, tmp_path, identity=refs.identity) is False
    assert len(passes) == 1 and np.array_equal(technique.references, technique.describe(load_reference(bag).images))
    assert os.path.getsize(cache_file(technique, [], tmp_path, refs.identity)) > 0


def test_two_threads_describe_a_bag_map_read_in_one_pass(tmp_path, monkeypatch):
    """The bag is read by one thread in order while two describe: the map is the eager reader's."""
    monkeypatch.setattr("vpr_technique_nodes.technique.DESCRIBE_CHUNK", 16)
    bag = REPO / "bags" / "corridor"
    refs, technique = open_reference(bag), hog(dims=0)
    assert technique.describe_threads == 2
    technique.fit(refs.images)
    assert np.array_equal(technique.references, technique.describe(load_reference(bag).images))
    monkeypatch.setattr(compact, "SAMPLE", 32)  # the sample read from the bag first, then the whole map
    lazy, eager = hog(dims=16), hog(dims=16)
    lazy.fit(open_reference(bag).images)
    eager.fit(load_reference(bag).images)
    assert np.array_equal(lazy.references, eager.references) and np.array_equal(lazy.scales, eager.scales)


def test_a_large_map_is_matched_by_two_threads_to_the_same_scores(monkeypatch):
    from vpr_technique_nodes import compact

    rng = np.random.default_rng(5)
    rows = rng.integers(-127, 128, (compact.PARALLEL_FROM + 3 * compact.BLOCK + 7, 16), dtype=np.int8)
    scales, queries = rng.random(len(rows)).astype(np.float32), rng.random((3, 16)).astype(np.float32)
    monkeypatch.setattr(compact, "MATCH_THREADS", 1)
    alone = compact.similarity(queries, rows, scales)
    monkeypatch.setattr(compact, "MATCH_THREADS", 2)
    assert np.array_equal(compact.similarity(queries, rows, scales), alone)
    expected = (rows.astype(np.float64) @ queries.T.astype(np.float64)).T * scales / 127
    assert np.allclose(alone, expected, rtol=1e-5, atol=1e-4)
