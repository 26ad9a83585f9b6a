"""Pickled files run no code: every loader of VPR-Bench's .npy files and RegionVLAD's vocabulary reads
them through `vpr_msgs_py.numeric_pickle`, which builds arrays of numbers only; the real files still load."""
from __future__ import annotations

import glob
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED, require_shared
from vpr_msgs_py.numeric_pickle import RefusedPickle, check_numeric, load_npy, load_pickle
from vpr_technique_nodes.technique import TechniqueError
from vpr_voter.importers.cli import main as import_main

VPR_BENCH = SHARED / "data" / "vpr-bench"


class Exploit:
    """Unpickled, it runs `touch MARKER` (as a crafted VPR-Bench file would run anything)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, ("touch " + str(self.marker),))


def crafted_ground_truth(path: Path, marker: Path, rows: int = 3) -> Path:
    truth = np.empty((rows, 2), dtype=object)
    for q in range(rows):
        truth[q, 0], truth[q, 1] = q, np.array([q])
    truth[1, 1] = Exploit(marker)
    np.save(path, truth, allow_pickle=True)
    return path


def vpr_bench_matrix(path: Path, matrix: np.ndarray, extra: object = 0.1) -> Path:
    """A precomputed_data_corrected.npy as VPR-Bench writes it: [queries, best ids, best scores, matrix, t, t]."""
    data = np.empty(6, dtype=object)
    data[:] = [np.arange(len(matrix)), matrix.argmax(1), matrix.max(1), matrix, extra, 0.2]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, data, allow_pickle=True)
    return path


def toy_dataset(root: Path, count: int = 3) -> Path:
    import cv2

    for kind in ("query", "ref"):
        (root / kind).mkdir(parents=True)
        for i in range(count):
            image = np.full((16, 16, 3), 40 * i + (kind == "ref") * 5, np.uint8)
            assert cv2.imwrite(str(root / kind / f"{i}.png"), image)
    return root


@pytest.fixture
def marker(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path / "MARKER"


# ---- each loader refuses a file whose pickle would run code --------------------------------------------

def test_vpr_import_dataset_runs_no_code_of_its_ground_truth(tmp_path, marker, capsys):
    dataset = toy_dataset(tmp_path / "toy")
    truth = crafted_ground_truth(dataset / "ground_truth_new.npy", marker)
    out = tmp_path / "out"
    assert import_main(["dataset", str(dataset), str(out)]) == 2
    err = capsys.readouterr().err
    assert not marker.exists()
    assert f"{truth} holds a pickled object of type" in err and "only arrays of numbers are read" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_vpr_import_ballots_runs_no_code_of_its_ground_truth(tmp_path, marker, capsys):
    precomputed = tmp_path / "precomputed"
    vpr_bench_matrix(precomputed / "HOG" / "precomputed_data_corrected.npy", np.eye(3, dtype=np.float32))
    truth = crafted_ground_truth(tmp_path / "gt.npy", marker)
    out = tmp_path / "ballots"
    assert import_main(["ballots", str(precomputed), str(out), "--ground-truth", str(truth)]) == 2
    err = capsys.readouterr().err
    assert not marker.exists()
    assert f"{truth} holds a pickled object of type" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_precomputed_technique_runs_no_code_of_its_matrix(tmp_path, marker, capsys):
    from vpr_technique_nodes import registry

    path = vpr_bench_matrix(tmp_path / "NetVLAD" / "precomputed_data_corrected.npy", np.eye(3, dtype=np.float32),
                            extra=Exploit(marker))
    with pytest.raises(TechniqueError, match="holds a pickled object of type") as error:
        registry.create("precomputed", matrix_path=str(path), label="NetVLAD")  # what the technique node does
    assert str(path) in str(error.value) and not marker.exists()
    assert import_main(["ballots", str(tmp_path), str(tmp_path / "ballots")]) == 2  # the same loader
    assert f"{path} holds a pickled object of type" in capsys.readouterr().err and not marker.exists()


def test_the_regionvlad_vocabulary_runs_no_code(tmp_path, marker):
    from vpr_technique_nodes.regionvlad import load_vocabulary

    path = tmp_path / "Vocabulary_400_Protocol2.pkl"
    path.write_bytes(pickle.dumps({400: {256: {"conv3": Exploit(marker)}}}, protocol=2))
    with pytest.raises(TechniqueError, match=r"holds a pickled object of type (posix|os|nt)\.system") as error:
        load_vocabulary(path, 400, 256)
    assert str(path) in str(error.value) and not marker.exists()


def test_the_vocabulary_unpickler_extends_the_shared_one():
    from vpr_msgs_py.numeric_pickle import NumericUnpickler
    from vpr_technique_nodes.regionvlad import VocabularyUnpickler

    assert issubclass(VocabularyUnpickler, NumericUnpickler)


# ---- the shared loader ----------------------------------------------------------------------------------

@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_arrays_lists_and_tuples_of_numbers_load_at_every_protocol(tmp_path, protocol):
    value = [np.arange(4, dtype=np.uint16), (1, 2.5, True), np.float32(3.5), np.zeros((2, 3)), np.array([[1, 0]], bool)]
    path = tmp_path / "numbers.pkl"
    path.write_bytes(pickle.dumps(value, protocol=protocol))
    loaded = load_pickle(path)
    assert len(loaded) == 5 and loaded[1] == (1, 2.5, True) and loaded[2] == np.float32(3.5)
    arrays = [(loaded[i], value[i]) for i in (0, 3, 4)]
    assert all(np.array_equal(a, b) and a.dtype == b.dtype for a, b in arrays)


@pytest.mark.parametrize("payload, what", [
    (np.array(["a string"]), "array of dtype <U8 at [1]"),
    ("text", "str at [1]"),
    ({"a": 1}, "dict at [1]"),
    (None, "NoneType at [1]"),
    (np.array([1 + 2j]), "array of dtype complex128 at [1]"),
])
def test_what_is_not_numbers_is_refused_and_named(tmp_path, payload, what):
    data = np.empty(2, dtype=object)
    data[:] = [np.arange(3), None]
    data[1] = payload
    np.save(tmp_path / "mixed.npy", data, allow_pickle=True)
    with pytest.raises(RefusedPickle) as error:
        load_npy(tmp_path / "mixed.npy")
    assert str(error.value) == f"{tmp_path / 'mixed.npy'} holds a {what}; only arrays of numbers are read"


@pytest.mark.parametrize("module, name", [("numpy", "load"), ("builtins", "eval"), ("subprocess", "Popen"),
                                          ("numpy.core.multiarray", "_vec_string")])
def test_any_other_global_is_refused_before_it_is_looked_up(tmp_path, marker, module, name):
    payload = b"\x80\x02c" + f"{module}\n{name}\n".encode() + b"X\x04\x00\x00\x00argsq\x00\x85q\x01Rq\x02."
    (tmp_path / "other.pkl").write_bytes(payload)
    with pytest.raises(RefusedPickle, match=f"other.pkl holds a pickled object of type {module}.{name}; only arrays"):
        load_pickle(tmp_path / "other.pkl")


def codecs_encode(text: bytes, codec: bytes) -> bytes:
    """A protocol-2 pickle of `_codecs.encode(text, codec)`."""
    return (b"\x80\x02c_codecs\nencode\nX" + len(text).to_bytes(4, "little") + text
            + b"X" + len(codec).to_bytes(4, "little") + codec + b"\x86R.")


def test_codecs_encode_is_allowed_for_latin1_text_only(tmp_path):
    import io

    from vpr_msgs_py.numeric_pickle import NumericUnpickler

    def load(payload: bytes):
        return NumericUnpickler(io.BytesIO(payload), "x.pkl", encoding="latin1").load()

    assert b"_codecs\nencode" in pickle.dumps(b"\x00\xff", protocol=2)
    assert load(pickle.dumps(b"\x00\xff", protocol=2)) == b"\x00\xff"
    assert load(codecs_encode(b"abc", b"latin-1")) == b"abc"
    with pytest.raises(pickle.UnpicklingError, match="only latin-1 text"):
        load(codecs_encode(b"abc", b"zlib"))


def test_a_list_that_holds_itself_is_checked_once():
    looped: list = [1, 2.0]
    looped.append(looped)
    check_numeric(looped, "looped.pkl")
    with pytest.raises(RefusedPickle, match=r"looped.pkl holds a str at \[2\]\[3\]"):
        check_numeric([1, 2, [0, 1, 2, "x"]], "looped.pkl")


def test_a_plain_npy_array_is_read_as_numpy_reads_it(tmp_path):
    np.save(tmp_path / "m.npy", np.arange(6, dtype=np.float32).reshape(2, 3))
    assert np.array_equal(load_npy(tmp_path / "m.npy"), np.arange(6).reshape(2, 3))


# ---- the real VPR-Bench files -------------------------------------------------------------------------------

def same(a, b) -> bool:
    if isinstance(a, np.ndarray) and a.dtype == object:
        return isinstance(b, np.ndarray) and a.shape == b.shape and all(same(x, y) for x, y in zip(a.flat, b.flat))
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and np.array_equal(a, b) and getattr(a, "dtype", None) == getattr(b, "dtype", None)


def test_the_real_vpr_bench_files_load_as_numpy_loads_them():
    files = sorted(glob.glob(str(require_shared(VPR_BENCH) / "**" / "*.npy"), recursive=True))
    files += [str(p) for p in [SHARED / "data" / "nordland" / "ground_truth_new.npy"] if p.exists()]
    assert len(files) >= 11
    for path in files:
        assert same(load_npy(path), np.load(path, allow_pickle=True, encoding="latin1")), path


def test_the_loaders_give_the_arrays_numpy_gives():
    from vpr_technique_nodes.precomputed import load_vpr_bench_matrix
    from vpr_voter.importers.vprbench import load_ground_truth

    truth_file = require_shared(VPR_BENCH / "corridor" / "ground_truth_new.npy")
    rows = np.load(truth_file, allow_pickle=True, encoding="latin1")
    assert load_ground_truth(truth_file) == [[int(i) for i in np.atleast_1d(r[1])] for r in rows]
    matrix_file = VPR_BENCH / "precomputed" / "corridor" / "NetVLAD" / "precomputed_data_corrected.npy"
    expected = np.asarray(np.load(matrix_file, allow_pickle=True, encoding="latin1")[3], np.float32)
    assert np.array_equal(load_vpr_bench_matrix(matrix_file), expected)
