"""The ROS-free technique interface: build a reference map, then rank the references for a query.

A technique describes images as float32 descriptors; the map is the references' descriptors
(cached on disk, see `cache`). `rank` returns the top-K reference ids, best first, with scores
(higher = more similar). Global-descriptor techniques match a query with one matrix-vector
product over the stored, L2-normalised descriptors (matrix-matrix for a batch of queries).
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np


class TechniqueError(RuntimeError):
    """A technique cannot start or cannot handle an input; the message says what to do."""


@dataclass(frozen=True)
class Query:
    """One query frame: the image (H x W x 3 BGR or H x W gray, uint8) and its header stamp."""

    image: np.ndarray | None
    stamp_ns: int = 0


@dataclass(frozen=True, eq=False)
class Ranking:
    """Top-K reference ids, best first, and their similarity scores."""

    ids: np.ndarray
    scores: np.ndarray


def top_k(similarities: np.ndarray, k: int) -> Ranking:
    """The k most similar references (ties: the lower id first) of a 1-D similarity vector."""
    k = min(k, len(similarities))
    if k <= 0:
        return Ranking(np.zeros(0, np.uint32), np.zeros(0, np.float32))
    candidates = np.argpartition(-similarities, k - 1)[:k] if k < len(similarities) else np.arange(len(similarities))
    order = np.lexsort((candidates, -similarities[candidates]))
    chosen = candidates[order]
    chosen = chosen[np.isfinite(similarities[chosen])]  # -inf: not ranked (a replayed top-K ends there)
    return Ranking(chosen.astype(np.uint32), similarities[chosen].astype(np.float32))


@dataclass
class Technique(abc.ABC):
    """A VPR technique. Subclasses set `name` and implement `describe` (and may override `similarity`)."""

    name: str = field(init=False, default="")
    references: np.ndarray | None = field(init=False, default=None, repr=False)

    def parameters(self) -> dict[str, Any]:
        """The parameters that change descriptors (they key the descriptor cache)."""
        return {}

    @abc.abstractmethod
    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """(n, d) float32 descriptors of n images."""

    def fit(self, images: Sequence[np.ndarray], descriptors: np.ndarray | None = None) -> None:
        """Build the reference map from images (or from descriptors computed earlier)."""
        if len(images) == 0 and descriptors is None:
            raise TechniqueError(f"{self.name}: the reference set is empty; give a folder or bag with reference images")
        self.references = np.ascontiguousarray(self.describe(images) if descriptors is None else descriptors,
                                               dtype=np.float32)

    @property
    def reference_count(self) -> int:
        return 0 if self.references is None else len(self.references)

    def similarity(self, queries: np.ndarray) -> np.ndarray:
        """(q, n_ref) similarity of query descriptors to the map; default: dot product (cosine for
        L2-normalised descriptors), one matrix product."""
        return queries @ self.references.T

    def nearest(self, descriptor: np.ndarray, k: int) -> Ranking:
        """The top-k references for one query descriptor: `similarity`, then `top_k`."""
        return top_k(self.similarity(descriptor[None])[0], k)

    def rank(self, query: Query, k: int) -> Ranking:
        """The top-k references for one query image."""
        if self.references is None:
            raise TechniqueError(f"{self.name}: fit a reference map before ranking")
        return self.nearest(self.describe([query.image])[0], k)

    def similarity_matrix(self, images: Sequence[np.ndarray], batch: int = 64) -> np.ndarray:
        """(n_query, n_ref) similarities of many query images (the offline evaluator's path)."""
        rows = [self.similarity(self.describe(images[i : i + batch])) for i in range(0, len(images), batch)]
        return np.concatenate(rows) if rows else np.zeros((0, self.reference_count), np.float32)


def l2_normalise(x: np.ndarray) -> np.ndarray:
    """Rows scaled to unit L2 norm (zero rows stay zero)."""
    norms = np.linalg.norm(x, axis=1, keepdims=True)
    return (x / np.where(norms > 0, norms, 1.0)).astype(np.float32)


def to_gray(image: np.ndarray) -> np.ndarray:
    """uint8 gray image from gray or BGR input (as cv2.imread(path, 0) gives)."""
    import cv2

    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
