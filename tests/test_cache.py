"""The descriptor cache (issue 23): a file that does not fit the map is rebuilt with one warning naming it;
a cache that cannot be written (disk full) leaves the map in memory, one warning, and no partial file."""
from __future__ import annotations

import errno
import os
import subprocess
import warnings

import numpy as np
import pytest

from conftest import REPO
from vpr_technique_nodes import cache, registry
from vpr_technique_nodes.cache import cache_file, fit_cached
from vpr_technique_nodes.reference import load_reference


@pytest.fixture(scope="module")
def refs():
    return load_reference(REPO / "bags" / "corridor").images  # 111 references


def fit(refs, folder, name="sad"):
    """fit_cached with its warnings collected: (technique, from the cache, warnings)."""
    technique, said = registry.create(name), []
    return technique, fit_cached(technique, refs, folder, warn=said.append), said


def damage(path, how: str) -> None:
    good = path.read_bytes()
    if how == "wrong shape":
        np.save(path, np.ones((5, 768), np.float32))
    elif how == "wrong dtype":
        np.save(path, np.load(path).astype(np.float64))
    elif how == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "not npy":
        path.write_bytes(b"\x00garbage" * 100)
    elif how == "pickled":
        np.save(path, np.array([{"a": 1}] * 111, dtype=object), allow_pickle=True)


@pytest.mark.parametrize("how", ["wrong shape", "wrong dtype", "truncated", "empty", "not npy", "pickled"])
def test_a_cache_file_that_does_not_fit_the_map_is_rebuilt_with_one_warning_naming_it(tmp_path, refs, how):
    """Before: a (5, 768) file was taken as the map of 111 references; a truncated one stopped the node
    with numpy's "cannot reshape array" that named no file."""
    fresh, cached, said = fit(refs, tmp_path)
    assert cached is False and said == []
    path = cache_file(fresh, refs, tmp_path)
    assert path.is_file()
    damage(path, how)
    technique, cached, said = fit(refs, tmp_path)
    assert cached is False and technique.references.shape == fresh.references.shape
    assert np.array_equal(technique.references, fresh.references)
    assert len(said) == 1 and str(path) in said[0] and "rebuilt" in said[0], said
    again, cached, said = fit(refs, tmp_path)  # the rebuilt file fits
    assert cached is True and said == [] and np.array_equal(again.references, fresh.references)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_the_offline_path_checks_the_cache_the_same_way(tmp_path, refs):
    from vpr_voter.evaluation import compute

    technique = registry.create("sad")
    assert compute.fit_map(technique, refs, tmp_path) is False
    path = cache_file(technique, refs, tmp_path)
    np.save(path, np.ones((5, 768), np.float32))
    again = registry.create("sad")
    assert compute.fit_map(again, refs, tmp_path) is False and np.array_equal(again.references, technique.references)


def test_without_a_warn_callback_the_warning_is_a_python_warning(tmp_path, refs):
    fit(refs, tmp_path)
    path = next(tmp_path.iterdir())
    damage(path, "truncated")
    with pytest.warns(cache.CacheWarning, match="does not fit"):
        fit_cached(registry.create("sad"), refs, tmp_path)


def test_a_full_disk_leaves_the_map_in_memory_one_warning_and_no_partial_file(tmp_path, refs, monkeypatch):
    """Before: FATAL "3965031 requested and 2016 written" stopped the node (and left the partial file)."""
    save = np.save

    def disk_full(file, array, *args, **kwargs):
        handle = file if hasattr(file, "write") else open(file, "wb")
        handle.write(b"\x93NUMPY" + b"\x00" * 2000)  # part of it got written
        handle.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(np, "save", disk_full)
    folder = tmp_path / "cache"
    technique, cached, said = fit(refs, folder)
    assert cached is False and technique.reference_count == len(refs)
    assert len(said) == 1 and str(folder) in said[0] and "no space left" in said[0].lower(), said
    assert list(folder.iterdir()) == []
    monkeypatch.setattr(np, "save", save)
    expected = registry.create("sad")
    expected.fit(refs)
    assert np.array_equal(technique.references, expected.references)


def test_an_unwritable_cache_folder_is_one_warning_too(tmp_path, refs):
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    technique, cached, said = fit(refs, blocked / "cache")
    assert cached is False and technique.reference_count == len(refs)
    assert len(said) == 1 and str(blocked / "cache") in said[0]


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """A 64 KiB tmpfs (root only: mount), unmounted at the end."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    folder = tmp_path / "tiny"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)], capture_output=True,
                             text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def test_a_real_full_tmpfs(tiny_tmpfs, refs):
    """hog's map of 111 references is 15 MB: it cannot fit in 64 KiB."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        technique, cached, said = fit(refs, tiny_tmpfs, "hog")
    assert cached is False and technique.reference_count == len(refs)
    assert len(said) == 1 and str(tiny_tmpfs) in said[0] and "no space left" in said[0].lower(), said
    assert list(tiny_tmpfs.iterdir()) == []
