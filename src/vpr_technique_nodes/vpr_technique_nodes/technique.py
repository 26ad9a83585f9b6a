"""The ROS-free technique interface: build a reference map, then rank the references for a query.

A technique describes images as float32 descriptors; the map is the references' descriptors
(cached on disk, see `cache`). `rank` returns the top-K reference ids, best first, with scores
(higher = more similar). Global-descriptor techniques match a query with one matrix-vector
product over the stored, L2-normalised descriptors (matrix-matrix for a batch of queries).
`vote` (one frame, the node) and `votes` (a batch, the offline tools) are `rank` behind the
featureless gates (`featureless`): a frame without structure, or a ranking whose best scores tie, is
an abstention, so that the live and the offline ballots agree.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from vpr_technique_nodes.featureless import MIN_CONTRAST, contrast, tied

DESCRIBE_CHUNK = 256  # reference images described at once by `fit`, so that a large map never exists twice


class TechniqueError(RuntimeError):
    """A technique cannot start or cannot handle an input; the message says what to do."""


@dataclass(frozen=True)
class Query:
    """One query frame: the image (H x W x 3 BGR or H x W gray, uint8) and its header stamp."""

    image: np.ndarray | None
    stamp_ns: int = 0


@dataclass(frozen=True, eq=False)
class Ranking:
    """Top-K reference ids, best first, and their similarity scores; an abstention on purpose (no ids)
    says why in `abstention` (a featureless frame), empty for a vote."""

    ids: np.ndarray
    scores: np.ndarray
    abstention: str = ""

    @classmethod
    def abstain(cls, why: str) -> Ranking:
        return cls(np.zeros(0, np.uint32), np.zeros(0, np.float32), why)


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
    min_contrast: float = field(default=MIN_CONTRAST, kw_only=True)  # the contrast gate (0: off)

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
        if descriptors is None:  # described in chunks into one array
            first = np.asarray(self.describe(images[:DESCRIBE_CHUNK]), np.float32)
            descriptors = np.empty((len(images), first.shape[1]), np.float32)
            descriptors[: len(first)] = first
            for start in range(len(first), len(images), DESCRIBE_CHUNK):
                descriptors[start : start + DESCRIBE_CHUNK] = self.describe(images[start : start + DESCRIBE_CHUNK])
        self.references = np.ascontiguousarray(descriptors, dtype=np.float32)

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

    @property
    def batched(self) -> bool:
        """Whether the technique ranks by the default similarity, so a batch of queries shares one product."""
        return type(self).rank is Technique.rank and type(self).nearest is Technique.nearest

    def vote(self, query: Query, k: int) -> Ranking:
        """The ballot for one query image: `votes` of one."""
        return self.votes([query], k)[0]

    def votes(self, queries: Sequence[Query], k: int) -> list[Ranking]:
        """The ballots for a batch of queries: the top-k references of each, or an abstention when the
        frame is featureless (`featureless`: its contrast is below `min_contrast`, or its ranking ties at
        the top). A batched technique describes the batch's frames at once and compares them in one product."""
        if self.references is None:
            raise TechniqueError(f"{self.name}: fit a reference map before ranking")
        out: list[Ranking | None] = [None] * len(queries)
        for i, query in enumerate(queries):
            if query.image is not None and self.min_contrast > 0:
                level = contrast(query.image)
                if level < self.min_contrast:
                    out[i] = Ranking.abstain(f"contrast {level:.2f} grey levels, below min_contrast "
                                             f"{self.min_contrast:g}")
        todo = [i for i, ranking in enumerate(out) if ranking is None]
        depth = max(k, 2)  # a tie needs the second best, even for a ballot of one
        if self.batched and todo:
            rankings = [top_k(row, depth) for row in self.similarity(self.describe([queries[i].image for i in todo]))]
        else:
            rankings = [self.rank(queries[i], depth) for i in todo]
        for i, ranking in zip(todo, rankings):
            out[i] = (Ranking.abstain(f"its two best scores tie ({ranking.scores[0]:g})") if tied(ranking.scores)
                      else Ranking(ranking.ids[:k], ranking.scores[:k]))
        return out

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
