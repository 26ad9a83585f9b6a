"""Compact descriptors: a PCA-whitening projection learnt from the map itself, and quantised storage.

A `Projection` maps a d-dimensional global descriptor x to y = (x - mean) @ basis, where basis (d x k)
holds the k leading principal directions of a sample of the map's own descriptors, each divided by the
square root of its eigenvalue (whitening); y is then L2-normalised, so that the dot product of two
projected descriptors is their cosine similarity in the whitened space. This follows Jegou & Chum,
"Negative evidences and co-occurrences in image retrieval: the benefit of PCA and whitening" (ECCV 2012:
whitening, then L2 normalisation, learnt without labels), as NetVLAD reduces its 32k-D descriptor to 4096
or 256 dimensions (Arandjelovic et al., "NetVLAD: CNN architecture for weakly supervised place
recognition", CVPR 2016). The eigenvalues are regularised by `WHITEN_FLOOR` times the first one, so that a
direction of near-zero variance is not amplified into noise.

The map stores the projected references as int8 with one scale per row (`encode`: row = round(y / s * 127),
s = max |y|), so that matching is a cast of cache-sized blocks to float32 and one matrix-vector product per
block (`similarity`); the query side stays float32. The projection is part of the map: `to_array` and
`from_array` give it as one plain float32 (k + 1, d) array (mean, then basis.T) for the descriptor cache.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

SAMPLE = 2048  # references the basis is learnt from (evenly spaced over the map; all of a smaller map)
WHITEN_FLOOR = 1e-2  # eigenvalues are floored at this fraction of the largest before whitening
BLOCK = 1024  # reference rows cast to float32 at once by `similarity` (stays in the CPU cache)
PARALLEL_FROM = 16 * BLOCK  # maps of more rows than this are matched by MATCH_THREADS threads
MATCH_THREADS = min(2, os.cpu_count() or 1)


@dataclass(frozen=True, eq=False)
class Projection:
    """y = l2(( x - mean) @ basis): `mean` (d,), `basis` (d, k) float32."""

    mean: np.ndarray
    basis: np.ndarray

    @property
    def dims(self) -> int:
        return self.basis.shape[1]

    @property
    def source_dims(self) -> int:
        return self.basis.shape[0]

    def project(self, x: np.ndarray) -> np.ndarray:
        """(n, k) float32, L2-normalised rows (a zero row stays zero), of (n, d) descriptors."""
        y = (np.asarray(x, np.float32) - self.mean) @ self.basis
        norms = np.linalg.norm(y, axis=1, keepdims=True)
        return (y / np.where(norms > 0, norms, 1.0)).astype(np.float32)

    def to_array(self) -> np.ndarray:
        """The projection as one (k + 1, d) float32 array: the mean, then the basis's columns."""
        return np.ascontiguousarray(np.vstack([self.mean[None], self.basis.T]), np.float32)

    @classmethod
    def from_array(cls, array: np.ndarray) -> Projection:
        array = np.asarray(array, np.float32)
        return cls(np.ascontiguousarray(array[0]), np.ascontiguousarray(array[1:].T))


def sample_ids(references: int, sample: int = SAMPLE) -> np.ndarray:
    """The ids the basis is learnt from: `sample` evenly spaced over the map (every id of a smaller one)."""
    if references <= sample:
        return np.arange(references)
    return np.unique(np.linspace(0, references - 1, sample).round().astype(np.intp))


def fit_projection(sample: np.ndarray, dims: int) -> Projection:
    """The PCA-whitening projection onto the `dims` leading directions of `sample` ((n, d) descriptors);
    at most n - 1 directions (the sample's rank once centred). The directions come from the eigenvectors
    of the sample's (n, n) Gram matrix (the SVD of the centred sample without its (n, d) factors)."""
    from scipy.linalg import eigh

    sample = np.asarray(sample, np.float32)
    mean = sample.mean(axis=0, dtype=np.float64).astype(np.float32)
    centred = sample - mean
    k = max(1, min(dims, len(sample) - 1))
    gram = (centred @ centred.T).astype(np.float64)
    eigenvalues, vectors = eigh(gram, subset_by_index=[len(gram) - k, len(gram) - 1])
    eigenvalues, vectors = eigenvalues[::-1], vectors[:, ::-1]  # largest first
    singular = np.sqrt(np.maximum(eigenvalues, 0.0))
    directions = (centred.T @ vectors.astype(np.float32)) / np.where(singular > 0, singular, 1.0).astype(np.float32)
    variance = np.maximum(eigenvalues / max(len(sample) - 1, 1), 0.0)
    variance = np.maximum(variance, WHITEN_FLOOR * max(variance[0], np.finfo(np.float64).tiny))
    basis = directions / np.sqrt(variance).astype(np.float32)
    return Projection(mean, np.ascontiguousarray(basis, np.float32))


def encode(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """int8 rows and their float32 scales of (n, k) projected descriptors: y ~ rows * scales[:, None] / 127."""
    scale = np.abs(y).max(axis=1).astype(np.float32) if len(y) else np.zeros(0, np.float32)
    safe = np.where(scale > 0, scale, 1.0)[:, None]
    return np.rint(y / safe * 127).astype(np.int8), scale


def _match_rows(queries_t: np.ndarray, rows: np.ndarray, out: np.ndarray, low: int, high: int) -> None:
    """out[:, low:high] = rows[low:high] . queries, cast to float32 a block at a time."""
    block = np.empty((min(BLOCK, high - low), rows.shape[1]), np.float32)
    for start in range(low, high, BLOCK):
        part = rows[start : min(start + BLOCK, high)]
        np.copyto(block[: len(part)], part, casting="unsafe")
        out[:, start : start + len(part)] = (block[: len(part)] @ queries_t).T


@lru_cache(maxsize=1)
def _pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=MATCH_THREADS, thread_name_prefix="compact-match")


def similarity(queries: np.ndarray, rows: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(q, n) dot products of (q, k) float32 projected queries with the int8-encoded map; a map of more
    than PARALLEL_FROM rows is split between MATCH_THREADS threads (numpy's cast and product release the GIL)."""
    out = np.empty((len(queries), len(rows)), np.float32)
    queries_t = np.ascontiguousarray(np.asarray(queries, np.float32).T)
    n = len(rows)
    if n <= PARALLEL_FROM or MATCH_THREADS < 2:
        _match_rows(queries_t, rows, out, 0, n)
    else:
        bounds = np.linspace(0, n, MATCH_THREADS + 1).astype(int)
        for done in [_pool().submit(_match_rows, queries_t, rows, out, int(a), int(b)) for a, b in zip(bounds, bounds[1:])]:
            done.result()
    out *= scales / np.float32(127)
    return out
