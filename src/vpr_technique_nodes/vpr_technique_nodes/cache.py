"""Reference descriptors cached on disk, keyed by the reference images and the technique's parameters.

The key is a SHA-256 of the technique's name and parameters and of every reference image (shape,
dtype, bytes), so a restart with the same map skips describing it, and any change recomputes it.
A cache file is used only when it reads as a plain .npy array (no pickled objects) of float32 with one
row per reference; any other file (truncated, of another shape or dtype, not an array) is rebuilt,
with one warning naming it. A file is written whole or not at all: into a temporary file in the
folder, renamed over the cache file at the end. When it cannot be written (no space left, a folder
that cannot be made or written), the map stays in memory, with one warning naming the folder.
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import tempfile
import warnings
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from vpr_technique_nodes.technique import Technique


class CacheWarning(UserWarning):
    """A descriptor cache file that was not used or not written; the map was described anyway."""


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vpr-ensemble" / "descriptors"


def cache_key(technique: Technique, images: Sequence[np.ndarray]) -> str:
    digest = hashlib.sha256()
    digest.update(technique.name.encode())
    digest.update(json.dumps(technique.parameters(), sort_keys=True, default=str).encode())
    for image in images:
        digest.update(f"{image.shape}{image.dtype}".encode())
        digest.update(np.ascontiguousarray(image).data)
    return digest.hexdigest()


def cache_file(technique: Technique, images: Sequence[np.ndarray], cache_dir: str | Path | None = None) -> Path | None:
    """The cache file of the technique's map of `images` in `cache_dir` (None: the default folder; "": no
    cache, None returned)."""
    if cache_dir == "":
        return None
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    return folder / f"{technique.name}-{cache_key(technique, images)}.npy"


def read_cache(path: Path, references: int) -> tuple[np.ndarray | None, str]:
    """The descriptors in `path` when they fit a map of `references` images, else None and why not
    ("" when there is no file)."""
    if not path.is_file():
        return None, ""
    try:
        descriptors = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        return None, f"it does not read as a .npy array ({first})"
    if not isinstance(descriptors, np.ndarray) or descriptors.dtype != np.float32 or descriptors.ndim != 2 \
            or len(descriptors) != references:
        held = f"{getattr(descriptors, 'shape', '?')} {getattr(descriptors, 'dtype', type(descriptors).__name__)}"
        return None, f"it holds {held}, not {references} rows of float32"
    return descriptors, ""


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


def fit_cached(technique: Technique, images: Sequence[np.ndarray], cache_dir: str | Path | None = None,
               warn: Callable[[str], None] | None = None) -> bool:
    """Fit the technique's map, reading or writing the descriptor cache; True when read from the cache.
    A cache file that does not fit, or cannot be written, is one call of `warn` (default: a CacheWarning)."""
    def say(text: str) -> None:
        if warn is None:
            warnings.warn(text, CacheWarning, stacklevel=3)
        else:
            warn(text)

    path = cache_file(technique, images, cache_dir)
    if path is None:
        technique.fit(images)
        return False
    descriptors, why = read_cache(path, len(images))
    if descriptors is not None:
        technique.fit(images, descriptors=descriptors)
        return True
    technique.fit(images)
    failed = write_cache(path, technique.references)
    if why:
        say(f"descriptor cache {path} does not fit the map of {len(images)} references ({why}): "
            f"{'rebuilt' if not failed else f'described again, but not rewritten: {failed}'}")
    elif failed:
        say(f"cannot write the descriptor cache in {path.parent}: {failed}; the map is described in memory "
            f"at each start (free space there, or choose another cache folder, or none)")
    return False
