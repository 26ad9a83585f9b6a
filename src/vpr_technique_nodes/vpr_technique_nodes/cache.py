"""Reference descriptors cached on disk, keyed by the map and the technique's parameters.

The key is a SHA-256 of the technique's name and parameters and of the map: of its location when the caller
gives the map's `identity` (`reference.open_reference`: the bag's or folder's path, its files' names, sizes and
mtimes, its reference count; nothing is decoded), else of every reference image (shape, dtype, bytes). A map
keyed by location records its identity beside it (FILE.json); a file whose record is missing or differs (the
map changed), or whose first reference, described again, does not give its first row (a foreign file), is
rebuilt with one warning naming it (a changed map's files all go first). A map read from the cache is
memory-mapped (several nodes on one machine share the page cache); a file is replaced by a rename, never
rewritten in place, so that a running node's mapping stays valid.
A compact map (`technique.compact_dims` > 0) is three files keyed also by its dims and the projection's
settings: its int8 rows, their scales and the projection; with rerank, the full descriptors too.
A cache file is used only when it reads as a plain .npy array (no pickled objects) of its dtype (float32,
int8 for compact rows) with one row per reference; any other file (truncated, of another shape or dtype,
not an array) is rebuilt, with one warning naming it. A file is written whole or not at all: into a temporary
file in the folder, renamed over the cache file at the end. When it cannot be written (no space left, a folder
that cannot be made or written), the map stays in memory, with one warning naming the folder.
"""
from __future__ import annotations

import errno
import hashlib
import inspect
import json
import os
import shutil
import tempfile
import warnings
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from vpr_technique_nodes import compact
from vpr_technique_nodes.compact import encode
from vpr_technique_nodes.technique import Progress, Technique, pick


class CacheWarning(UserWarning):
    """A descriptor cache file that was not used or not written; the map was described anyway."""


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vpr-ensemble" / "descriptors"


def cache_key(technique: Technique, images: Sequence[np.ndarray], identity: dict | None = None) -> str:
    digest = hashlib.sha256()
    digest.update(technique.name.encode())
    digest.update(json.dumps(technique.parameters(), sort_keys=True, default=str).encode())
    if identity is not None:
        digest.update(json.dumps({k: identity[k] for k in ("bag", "folder") if k in identity}, sort_keys=True).encode())
        return digest.hexdigest()
    for image in images:
        digest.update(f"{image.shape}{image.dtype}".encode())
        digest.update(np.ascontiguousarray(image).data)
    return digest.hexdigest()


def cache_file(technique: Technique, images: Sequence[np.ndarray], cache_dir: str | Path | None = None,
               identity: dict | None = None) -> Path | None:
    """The cache file of the technique's map of `images` (or of the map of `identity`) in `cache_dir` (None:
    the default folder; "": no cache, None returned)."""
    if cache_dir == "":
        return None
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    return folder / f"{technique.name}-{cache_key(technique, images, identity)}.npy"


def compact_files(path: Path, dims: int) -> tuple[Path, Path, Path]:
    """The files of a compact map of `dims` beside the full map's `path`: int8 rows, scales, projection."""
    settings = json.dumps({"dims": dims, "sample": compact.SAMPLE, "floor": compact.WHITEN_FLOOR, "rows": "int8"},
                          sort_keys=True)
    stem = f"{path.stem}-pca{dims}-{hashlib.sha256(settings.encode()).hexdigest()[:12]}"
    return tuple(path.with_name(f"{stem}{suffix}.npy") for suffix in ("", "-scales", "-projection"))


def read_cache(path: Path, references: int, dtype: type = np.float32, ndim: int = 2,
               columns: int | None = None) -> tuple[np.ndarray | None, str]:
    """The array in `path`, memory-mapped, when it fits a map of `references` rows of `dtype` (and `columns`),
    else None and why not ("" when there is no file)."""
    if not path.is_file():
        return None, ""
    try:
        descriptors = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        return None, f"it does not read as a .npy array ({first})"
    if not isinstance(descriptors, np.ndarray) or descriptors.dtype != dtype or descriptors.ndim != ndim \
            or len(descriptors) != references or (columns is not None and descriptors.shape[1] != columns):
        held = f"{getattr(descriptors, 'shape', '?')} {getattr(descriptors, 'dtype', type(descriptors).__name__)}"
        return None, f"it holds {held}, not {references} rows of {np.dtype(dtype).name}"
    return descriptors, ""


class _Stream:
    """A .npy file of (rows, d) float32 written chunk by chunk (`full_sink` of `Technique.fit`), whole or not
    at all: a temporary file renamed by `close`."""

    def __init__(self, path: Path, rows: int) -> None:
        self.path, self.rows, self.file, self.partial, self.failed = path, rows, None, None, ""

    def __call__(self, start: int, chunk: np.ndarray) -> None:
        if self.failed:
            return
        try:
            if self.file is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                handle, self.partial = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.",
                                                        suffix=".tmp")
                self.file = os.fdopen(handle, "wb")
                header = {"descr": np.lib.format.dtype_to_descr(np.dtype(np.float32)), "fortran_order": False,
                          "shape": (self.rows, chunk.shape[1])}
                np.lib.format.write_array_header_1_0(self.file, header)
            self.file.write(np.ascontiguousarray(chunk, np.float32).data)
        except OSError as error:
            self.failed = error.strerror or str(error)
            self.abandon()

    def abandon(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None
        if self.partial is not None:
            Path(self.partial).unlink(missing_ok=True)
            self.partial = None

    def close(self) -> str:
        """"" when the file is whole at its path, else why not."""
        if not self.failed and self.file is not None:
            try:
                self.file.close()
                self.file = None
                os.replace(self.partial, self.path)
                self.partial = None
            except OSError as error:
                self.failed = error.strerror or str(error)
        self.abandon()
        return self.failed or ("" if self.path.is_file() else "nothing was written")


def write_cache(path: Path, descriptors: np.ndarray) -> str:
    """Write the descriptors to `path` whole (a temporary file renamed at the end); "" when written, else
    why not (nothing is left behind)."""
    folder, partial = path.parent, None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle, partial = tempfile.mkstemp(dir=folder, prefix=f".{path.stem}.", suffix=".tmp")
        with os.fdopen(handle, "wb") as file:
            np.save(file, descriptors)
        os.replace(partial, path)
        return ""
    except OSError as error:
        if partial is not None:
            Path(partial).unlink(missing_ok=True)
        full = error.errno == errno.ENOSPC or (error.errno is None and folder.is_dir()
                                               and shutil.disk_usage(folder).free < descriptors.nbytes + 4096)
        return os.strerror(errno.ENOSPC) if full else error.strerror or str(error)


def _manifest(path: Path) -> Path:
    return path.with_suffix(".json")


def _stale(path: Path, identity: dict | None) -> str:
    """Why the cache files of `path` do not belong to the map of `identity` ("" when they do, or are absent)."""
    if identity is None or not path.is_file() and not any(path.parent.glob(f"{path.stem}-pca*.npy")):
        return ""
    try:
        recorded = json.loads(_manifest(path).read_text())
    except (OSError, ValueError):
        return f"no record of its map beside it ({_manifest(path).name})"
    if recorded != json.loads(json.dumps(identity)):
        changed = sorted(k for k in set(recorded) | set(identity) if recorded.get(k) != identity.get(k))
        return f"the map changed since it was written ({', '.join(changed)} differ)"
    return ""


def _foreign(technique: Technique, images: Sequence[np.ndarray], first_row: np.ndarray, compact: bool) -> str:
    """Why the cached first row is not the first reference's own ("" when it is, or cannot be told)."""
    if len(first_row) == 0:  # a map of no descriptors (precomputed)
        return ""
    described = np.asarray(technique.describe(pick(images, [0])), np.float32)
    if compact:
        rows, _ = encode(technique.projection.project(described))
        same = rows.shape == (1, len(first_row)) and np.abs(rows[0].astype(int) - first_row.astype(int)).max() <= 1
    else:
        same = described.shape == (1, len(first_row)) and np.allclose(described[0], first_row, rtol=1e-4, atol=1e-6)
    return "" if same else "its first row is not the first reference's descriptor (a cache of another map?)"


def fit_cached(technique: Technique, images: Sequence[np.ndarray], cache_dir: str | Path | None = None,
               warn: Callable[[str], None] | None = None, identity: dict | None = None,
               progress: Progress | None = None) -> bool:
    """Fit the technique's map, reading or writing the descriptor cache; True when read from the cache.
    `identity` (see `reference.open_reference`) keys the cache without reading `images`, which are then
    decoded only to describe the map (and its first image, to check a cached map). A cache file that does
    not fit, or cannot be written, is one call of `warn` (default: a CacheWarning)."""
    def say(text: str) -> None:
        if warn is None:
            warnings.warn(text, CacheWarning, stacklevel=3)
        else:
            warn(text)

    told = progress is not None and "progress" in inspect.signature(technique.fit).parameters
    options = {"progress": progress} if told else {}  # (precomputed's fit describes nothing)
    path = cache_file(technique, images, cache_dir, identity)
    if path is None:
        technique.fit(images, **options)
        return False
    count = len(images)
    dims = technique.compact_dims(count) if hasattr(technique, "compact_dims") else 0
    why = _stale(path, identity)
    if why:  # every file of the old map goes (a node that maps one keeps its copy until it stops)
        for old in [path, _manifest(path), *path.parent.glob(f"{path.stem}-pca*.npy")]:
            old.unlink(missing_ok=True)
    if dims:
        return _fit_compact(technique, images, path, dims, why, identity, say, options)
    descriptors, why = (None, why) if why else read_cache(path, count)
    if descriptors is not None and identity is not None:
        why = _foreign(technique, images, descriptors[0], compact=False)
    if descriptors is not None and not why:
        technique.fit(images, descriptors=descriptors)
        return True
    technique.fit(images, **options)
    failed = write_cache(path, technique.references)
    failed = failed or _record(path, identity)
    _report(say, path, count, why, failed)
    return False


def _record(path: Path, identity: dict | None) -> str:
    if identity is None:
        return ""
    try:
        _manifest(path).write_text(json.dumps(identity))
        return ""
    except OSError as error:
        return error.strerror or str(error)


def _report(say: Callable[[str], None], path: Path, count: int, why: str, failed: str) -> None:
    if why:
        say(f"descriptor cache {path} does not fit the map of {count} references ({why}): "
            f"{'rebuilt' if not failed else f'described again, but not rewritten: {failed}'}")
    elif failed:
        say(f"cannot write the descriptor cache in {path.parent}: {failed}; the map is described in memory "
            f"at each start (free space there, or choose another cache folder, or none)")


def _fit_compact(technique: Technique, images: Sequence[np.ndarray], path: Path, dims: int, why: str,
                 identity: dict | None, say: Callable[[str], None], options: dict) -> bool:
    """`fit_cached` of a compact map: its rows, scales and projection files (and the full map for rerank)."""
    count = len(images)
    rows_path, scales_path, projection_path = compact_files(path, dims)
    if not why:
        wanted = [(rows_path, np.int8, 2), (scales_path, np.float32, 1), (projection_path, np.float32, 2)]
        wanted += [(path, np.float32, 2)] if technique.rerank > 0 else []
        loaded: list[np.ndarray] = []
        for file, dtype, ndim in wanted:
            rows = loaded[0].shape[1] + 1 if file == projection_path else count
            array, reason = read_cache(file, rows, dtype, ndim, loaded[2].shape[1] if file == path else None)
            if array is None:
                why = f"{file.name}: {reason}" if reason else ""
                break
            loaded.append(array)
        if len(loaded) == len(wanted):
            technique.load_compact(loaded[0], loaded[1], np.asarray(loaded[2]), loaded[3] if len(loaded) > 3 else None)
            why = _foreign(technique, images, loaded[0][0], compact=True) if identity is not None else ""
            if not why:
                return True
    stream = _Stream(path, count) if technique.rerank > 0 else None
    technique.fit(images, full_sink=stream, **options)
    failed = ""
    if stream is not None:
        failed = stream.close()
        if failed:
            technique.fit(images, **options)  # the full descriptors stay in memory
        else:
            technique.full, _ = read_cache(path, count)
    for file, array in ((projection_path, technique.projection.to_array()), (scales_path, technique.scales),
                        (rows_path, technique.references)):
        failed = failed or write_cache(file, array)
    failed = failed or _record(path, identity)
    _report(say, rows_path, count, why, failed)
    return False
