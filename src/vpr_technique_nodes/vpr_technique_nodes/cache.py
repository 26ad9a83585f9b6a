"""Reference descriptors cached on disk, keyed by the reference images and the technique's parameters.

The key is a SHA-256 of the technique's name and parameters and of every reference image (shape,
dtype, bytes), so a restart with the same map skips describing it, and any change recomputes it.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from vpr_technique_nodes.technique import Technique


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


def fit_cached(technique: Technique, images: Sequence[np.ndarray], cache_dir: str | Path | None = None) -> bool:
    """Fit the technique's map, reading or writing the descriptor cache; True when read from the cache."""
    if cache_dir == "":
        technique.fit(images)
        return False
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    path = folder / f"{technique.name}-{cache_key(technique, images)}.npy"
    if path.is_file():
        technique.fit(images, descriptors=np.load(path))
        return True
    technique.fit(images)
    folder.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(f".{os.getpid()}.tmp.npy")
    np.save(partial, technique.references.astype(np.float32))
    os.replace(partial, path)
    return False
