"""How the voting core is compiled: `kernel` (numba's `njit(cache=True)`), `inline_kernel` (a small
helper compiled into each kernel that calls it), `parallel_kernel` (with `prange` loops) and
`implements` (numba's `overload`: the compiled implementation of a plain Python function).

Division follows numpy's error model (no ZeroDivisionError checks; the kernels never divide by 0).
A kernel is compiled on its first call in a process, or loaded from numba's cache: in `__pycache__`
beside its source (NUMBA_CACHE_DIR when set), or, where the package folder is read only (an installed
package), in the user's cache folder `$XDG_CACHE_HOME/vpr-ensemble/numba` (`~/.cache/...`). The
cache holds code for the CPU model it was built on: NUMBA_CPU_NAME=generic builds code any x86-64
(or other architecture's) CPU runs, for an image built on one machine and run on another. numba invalidates a cache entry when the entry's own source file changes, not
when a function it calls from another file does; the core's kernels call each other across
modules, so every cache entry of the core is stamped with all of the core's source files
(`CORE_SOURCES`): an edit to any of them recompiles the core. With `NUMBA_DISABLE_JIT=1` the
kernels run as the plain Python they are written in.
"""
from __future__ import annotations

import hashlib
import os
import sys
from functools import lru_cache
from pathlib import Path

import numba
import numba.extending
from numba.core import caching

import vpr_msgs_py.ballot

_PACKAGE = Path(__file__).resolve().parent
CORE_SOURCES: tuple[Path, ...] = tuple(sorted(
    [_PACKAGE / "compiled.py", _PACKAGE / "profile.py", _PACKAGE / "decide.py",
     Path(vpr_msgs_py.ballot.__file__).resolve()] + list((_PACKAGE / "rules").glob("*.py"))))


@lru_cache(maxsize=None)
def core_stamp() -> tuple[tuple[str, int, str], ...]:
    """(name, size, SHA-256 of the contents) of every core source file, taken once per process: an edit
    recompiles the core, a checkout or copy that changes modification times only does not."""
    return tuple((path.name, path.stat().st_size, hashlib.sha256(path.read_bytes()).hexdigest()) for path in CORE_SOURCES)


class CoreCacheLocator(caching.InTreeCacheLocator):
    """numba's in-tree cache locator (or NUMBA_CACHE_DIR's when set) for the core's sources, whose
    entries go stale when any core source changes."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        if numba.config.CACHE_DIR:
            self._cache_path = os.path.join(numba.config.CACHE_DIR, self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func, py_file):
        if Path(py_file).resolve() not in CORE_SOURCES:
            return None  # not the voting core: numba's own locators take it
        return super().from_function(py_func, py_file)  # None where the folder is not writable

    def get_source_stamp(self):
        return core_stamp()


def user_cache_folder() -> Path:
    """Where the core is cached when its package folder is read only: $XDG_CACHE_HOME/vpr-ensemble/numba
    (XDG_CACHE_HOME defaults to ~/.cache)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "vpr-ensemble" / "numba"


class CoreUserCacheLocator(CoreCacheLocator):
    """The core's cache in `user_cache_folder()`, for a package folder that is not writable."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        self._cache_path = str(user_cache_folder() / self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func, py_file):
        if numba.config.CACHE_DIR or Path(py_file).resolve() not in CORE_SOURCES:
            return None
        return super(CoreCacheLocator, cls).from_function(py_func, py_file)


for _locator in (CoreUserCacheLocator, CoreCacheLocator):  # tried first, in this order: in tree, then the user's
    if _locator not in caching.CacheImpl._locator_classes:
        caching.CacheImpl._locator_classes.insert(0, _locator)


def is_cached(dispatcher, signature: tuple) -> bool:
    """Whether numba's cache holds `dispatcher` (a `kernel`) compiled for `signature` on this CPU and for
    the current sources, that is whether its first call loads rather than compiles."""
    if numba.config.DISABLE_JIT:
        return True
    if any(tuple(signature) == tuple(s) for s in dispatcher.signatures):
        return True
    cache = dispatcher._cache  # numba's FunctionCache: its index file lists what it holds
    if not isinstance(cache, caching.FunctionCache):
        return False
    try:
        key = cache._index_key(tuple(signature), dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 (a numba without these internals: say "compiling", never fail)
        return False


def compile_notice(what: str, seconds: float) -> str:
    """The one line said before the kernels of `what` compile."""
    return (f"compiling {what} (first start after an install or an edit of the voting core; "
            f"about {seconds:.0f} s on one free core, once: later starts load them from numba's cache)")


def say(line: str) -> None:
    """One line on stderr, where a node's and a tool's log lines go."""
    print(f"vpr_voter: {line}", file=sys.stderr, flush=True)

kernel = numba.njit(cache=True, error_model="numpy")
inline_kernel = numba.njit(error_model="numpy", inline="always")  # compiled into each caller (once per call)
parallel_kernel = numba.njit(cache=True, error_model="numpy", parallel=True)
prange = numba.prange
implements = numba.extending.overload  # a plain Python function's compiled implementation (vpr_msgs_py has no numba)
