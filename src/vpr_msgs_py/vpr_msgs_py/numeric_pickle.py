"""Pickled arrays of numbers, read without running any code a file names.

A .npy file of dtype object (VPR-Bench's ground_truth_new.npy, precomputed_data_corrected.npy) holds a
pickle, and a pickle may call any function (`numpy.load(allow_pickle=True)` calls it). `NumericUnpickler`
resolves only the globals that rebuild numpy arrays (`NUMPY_GLOBALS`: numpy's `ndarray`, `dtype`,
`_reconstruct`, `scalar` and `_frombuffer`, under numpy.core and numpy._core, and `_codecs.encode` for
latin-1 text, the way protocol 2 writes bytes) and refuses every other global with one line naming the file.
`load_npy` and `load_pickle` then check that what was built is numbers (`check_numeric`).
Subclasses widen the allow-list (`allowed`) for files that hold more, e.g. RegionVLAD's vocabulary.
"""
from __future__ import annotations

import codecs
import importlib
import pickle
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.lib import format as npy_format

NUMPY_GLOBALS = frozenset({("numpy", "ndarray"), ("numpy", "dtype")} | {
    (f"{core}.{module}", name) for core in ("numpy.core", "numpy._core")
    for module, name in (("multiarray", "_reconstruct"), ("multiarray", "scalar"), ("numeric", "_frombuffer"))})
NUMERIC_KINDS = "biuf"  # numpy dtype kinds of numbers: boolean, signed and unsigned integer, floating point
READS = "only arrays of numbers are read"


class RefusedPickle(pickle.UnpicklingError):
    """A pickle names a global outside the allow-list, or builds something other than numbers; the message
    is one line naming the file."""


def numpy_global(module: str, name: str) -> Any:
    """numpy's `module.name`, looked up under numpy._core first (numpy 2 warns about numpy.core)."""
    for candidate in dict.fromkeys((module.replace("numpy.core", "numpy._core", 1), module)):
        try:
            return getattr(importlib.import_module(candidate), name)
        except (ImportError, AttributeError):
            continue
    raise pickle.UnpicklingError(f"numpy has no {module}.{name}")


def _latin1_bytes(text: str, encoding: str = "latin1") -> bytes:
    """`_codecs.encode` as protocol 2 uses it (bytes written as latin-1 text); no other codec."""
    if codecs.lookup(encoding).name != "iso8859-1" or not isinstance(text, str):
        raise pickle.UnpicklingError(f"_codecs.encode of a {type(text).__name__} with {encoding!r}; only latin-1 text")
    return codecs.encode(text, "latin1")


class NumericUnpickler(pickle.Unpickler):
    """An unpickler that builds numpy arrays, numpy scalars and the containers and numbers pickle builds
    without globals (list, tuple, dict, int, float, bool, str, bytes, None); any other global is refused
    before it is looked up: "SOURCE holds a pickled object of type MODULE.NAME; <READS>"."""

    READS = READS

    def __init__(self, file: BinaryIO, source: str | Path, **kwargs: Any) -> None:
        super().__init__(file, **kwargs)
        self.source = source

    def allowed(self, module: str, name: str) -> Any | None:
        """The object `module.name` stands for, or None when it is not allowed (subclasses extend this)."""
        if (module, name) in NUMPY_GLOBALS:
            return numpy_global(module, name)
        if (module, name) == ("_codecs", "encode"):
            return _latin1_bytes
        return None

    def find_class(self, module: str, name: str) -> Any:
        found = self.allowed(module, name)
        if found is None:
            raise RefusedPickle(f"{self.source} holds a pickled object of type {module}.{name}; {self.READS}")
        return found


def check_numeric(value: Any, source: str | Path) -> None:
    """Refuse `value` unless it is numeric: a number (a Python bool, int or float, or a numpy scalar or
    array whose dtype kind is boolean, integer or floating point) or a container (list, tuple or numpy
    array of dtype object) whose items are numeric. The message names the file and where the item is."""
    pending, seen = [(value, "")], set()
    while pending:
        item, where = pending.pop()
        if isinstance(item, (bool, int, float, np.bool_, np.integer, np.floating)):
            continue
        if isinstance(item, np.ndarray) and item.dtype.kind in NUMERIC_KINDS:
            continue
        if isinstance(item, (list, tuple)) or (isinstance(item, np.ndarray) and item.dtype == object):
            if id(item) not in seen:  # a pickle can make a list hold itself
                seen.add(id(item))
                if isinstance(item, np.ndarray):
                    children = [(x, f"{where}[{','.join(map(str, np.unravel_index(i, item.shape)))}]")
                                for i, x in enumerate(item.flat)]
                else:
                    children = [(x, f"{where}[{i}]") for i, x in enumerate(item)]
                pending.extend(reversed(children))
            continue
        what = f"array of dtype {item.dtype}" if isinstance(item, np.ndarray) else type(item).__name__
        raise RefusedPickle(f"{source} holds a {what}" + (f" at {where}" if where else "") + f"; {READS}")


def load_npy(path: str | Path) -> np.ndarray:
    """The array of a .npy file: read as numpy reads it when its dtype holds no objects, else its pickled
    payload through `NumericUnpickler` (latin-1 for Python 2's text, as `numpy.load(encoding="latin1")`),
    then `check_numeric`. Raises RefusedPickle, or numpy's and pickle's errors for a damaged file."""
    path = Path(path)
    with open(path, "rb") as f:
        version = npy_format.read_magic(f)
        header = {(1, 0): npy_format.read_array_header_1_0, (2, 0): npy_format.read_array_header_2_0}.get(version)
        if header is None or not header(f)[2].hasobject:
            f.seek(0)
            return npy_format.read_array(f, allow_pickle=False)
        array = NumericUnpickler(f, path, encoding="latin1").load()
    if not isinstance(array, np.ndarray):
        raise RefusedPickle(f"{path} holds a {type(array).__name__} where a .npy file holds an array; {READS}")
    check_numeric(array, path)
    return array


def load_pickle(path: str | Path) -> Any:
    """The numbers of a plain pickle file (not .npy), read through `NumericUnpickler` and `check_numeric`."""
    path = Path(path)
    with open(path, "rb") as f:
        value = NumericUnpickler(f, path, encoding="latin1").load()
    check_numeric(value, path)
    return value
