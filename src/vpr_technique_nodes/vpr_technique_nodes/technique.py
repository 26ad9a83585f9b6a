"""The ROS-free technique interface: build a reference map, then rank the references for a query.

A technique describes images as float32 descriptors; the map is the references' descriptors
(cached on disk, see `cache`). `rank` returns the top-K reference ids, best first, with scores
(higher = more similar). Global-descriptor techniques match a query with one matrix-vector
product over the stored, L2-normalised descriptors (matrix-matrix for a batch of queries).
With `dims` (see `compact`) a dot-product technique stores its map as compact descriptors: a
PCA-whitening basis learnt from the map itself, the projected references int8-encoded; `rerank` > 0 then
re-ranks that many best candidates by the exact dot product of the full descriptors (memory-mapped from
the descriptor cache). `vote` (one frame, the node) and `votes` (a batch, the offline tools) are `rank`
behind the featureless gates (`featureless`): a frame without structure, or a ranking whose best scores tie, is
an abstention, so that the live and the offline ballots agree.
"""
from __future__ import annotations

import abc
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import cv2
import numpy as np

from vpr_technique_nodes import compact
from vpr_technique_nodes.compact import Projection
from vpr_technique_nodes.featureless import MIN_CONTRAST, contrast, tied

DESCRIBE_CHUNK = 256  # reference images described at once by `fit`, so that a large map never exists twice
COMPACT_FROM = 2048  # dims -1 (auto): maps of more references than this store compact descriptors
COMPACT_DIMS = 256  # the compact descriptor's dimensions under dims -1
Progress = Callable[[int, int], None]  # (references described so far, of how many)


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


def pick(images: Sequence[np.ndarray], ids: Sequence[int]) -> list[np.ndarray]:
    """The images of `ids`: the sequence's own `take` when it has one (a lazily read map), else by index."""
    take = getattr(images, "take", None)
    return take(ids) if take is not None else [images[i] for i in ids]


@dataclass(frozen=True)
class Subset:
    """The images of `ids` (ascending) of a sequence, sliced as `describe_all` slices a map."""

    images: Sequence[np.ndarray]
    ids: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, part: slice) -> list[np.ndarray]:
        return pick(self.images, self.ids[part].tolist())

    @property
    def sequential(self) -> bool:
        return getattr(self.images, "sequential", False)


@dataclass
class Technique(abc.ABC):
    """A VPR technique. Subclasses set `name` and implement `describe` (and may override `similarity`).

    `dims`: -1 (auto) compact descriptors of COMPACT_DIMS for maps above COMPACT_FROM references, the full
    descriptor below; 0 the full descriptor; > 0 that many dimensions (dot-product techniques only).
    `rerank`: candidates re-ranked by the full descriptors (0: off)."""

    name: str = field(init=False, default="")
    references: np.ndarray | None = field(init=False, default=None, repr=False)
    min_contrast: float = field(default=MIN_CONTRAST, kw_only=True)  # the contrast gate (0: off)
    dims: int = field(default=0, kw_only=True)
    rerank: int = field(default=0, kw_only=True)
    projection: Any = field(init=False, default=None, repr=False)  # compact.Projection of a compact map
    scales: np.ndarray | None = field(init=False, default=None, repr=False)  # the int8 rows' scales
    full: np.ndarray | None = field(init=False, default=None, repr=False)  # full descriptors, for rerank
    describe_threads: int = field(init=False, default=1, repr=False)  # > 1: describe releases the GIL

    def parameters(self) -> dict[str, Any]:
        """The parameters that change descriptors (they key the descriptor cache)."""
        return {}

    @abc.abstractmethod
    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """(n, d) float32 descriptors of n images."""

    @property
    def dot_product(self) -> bool:
        """Whether the technique ranks by the dot product of its descriptors (so it can be compact)."""
        return self.batched and type(self).similarity is Technique.similarity

    def compact_dims(self, references: int) -> int:
        """The compact descriptor's dimensions for a map of `references` (0: the full descriptor)."""
        if self.dims < -1 or self.rerank < 0:
            raise TechniqueError(f"{self.name}: dims {self.dims} / rerank {self.rerank}: dims is -1 (auto), 0 (full) "
                                 "or a count of dimensions, rerank 0 (off) or a count of candidates")
        if self.dims > 0 and not self.dot_product:
            raise TechniqueError(f"{self.name}: dims {self.dims}: only techniques that match by dot product have "
                                 "compact descriptors; set dims 0")
        if self.dims == -1:
            return COMPACT_DIMS if self.dot_product and references > COMPACT_FROM else 0
        return self.dims

    def describe_all(self, images: Sequence[np.ndarray], progress: Progress | None = None):
        """(start, descriptors) of each DESCRIBE_CHUNK of images in order, described `describe_threads` chunks
        at a time (threads, when describe releases the GIL); `progress` is told after each chunk."""
        starts = range(0, len(images), DESCRIBE_CHUNK)
        threads = min(self.describe_threads, os.cpu_count() or 1, len(starts))

        in_order = getattr(images, "sequential", False)  # read by this thread, in order (a bag read in one pass)

        def one(start: int | list) -> np.ndarray:
            part = start if isinstance(start, list) else images[start : start + DESCRIBE_CHUNK]
            return np.asarray(self.describe(part), np.float32)

        if threads <= 1:
            described = map(one, starts)
        else:
            pool = ThreadPoolExecutor(threads, thread_name_prefix=f"{self.name}-describe")
            pending: list = []

            def ahead():  # at most `threads` chunks in flight, in order
                for start in starts:
                    pending.append(pool.submit(one, images[start : start + DESCRIBE_CHUNK] if in_order else start))
                    if len(pending) >= threads:
                        yield pending.pop(0).result()
                while pending:
                    yield pending.pop(0).result()
            described = ahead()
        try:
            for start, chunk in zip(starts, described):
                yield start, chunk
                if progress is not None:
                    progress(min(start + DESCRIBE_CHUNK, len(images)), len(images))
        finally:
            if threads > 1:
                pool.shutdown(wait=True, cancel_futures=True)

    def fit(self, images: Sequence[np.ndarray], descriptors: np.ndarray | None = None,
            progress: Progress | None = None, full_sink: Callable[[int, np.ndarray], None] | None = None) -> None:
        """Build the reference map from images (or from full descriptors computed earlier), described in
        chunks. A compact map (`compact_dims`) learns its basis from `compact.sample_ids` of the map first,
        then projects each chunk as it comes; its full descriptors go to `full_sink(start, chunk)` when
        given, else (rerank > 0) into memory."""
        count = len(images) if descriptors is None else len(descriptors)
        if count == 0:
            raise TechniqueError(f"{self.name}: the reference set is empty; give a folder or bag with reference images")
        self.projection = self.scales = self.full = None
        dims = self.compact_dims(count)
        if dims == 0:
            if descriptors is None:  # described in chunks into one array
                for start, chunk in self.describe_all(images, progress):
                    if descriptors is None:
                        descriptors = np.empty((count, chunk.shape[1]), np.float32)
                    descriptors[start : start + len(chunk)] = chunk
            mapped = isinstance(descriptors, np.memmap) and descriptors.dtype == np.float32 \
                and descriptors.flags.c_contiguous  # a cached map stays mapped
            self.references = descriptors if mapped else np.ascontiguousarray(descriptors, dtype=np.float32)
            return

        ids = compact.sample_ids(count)
        if descriptors is not None:
            sample = np.asarray(descriptors[ids], np.float32)
        elif len(ids) == count:  # the whole map is the sample: described once
            sample = np.concatenate([chunk for _, chunk in self.describe_all(images, progress)])
        else:
            sample = np.concatenate([chunk for _, chunk in self.describe_all(Subset(images, ids))])
        self.projection = compact.fit_projection(sample, dims)
        rows = np.empty((count, self.projection.dims), np.int8)
        scales = np.empty(count, np.float32)
        keep = self.rerank > 0 and full_sink is None
        if descriptors is not None or len(ids) == count:
            source = descriptors if descriptors is not None else sample
            chunks = ((s, np.asarray(source[s : s + DESCRIBE_CHUNK], np.float32))
                      for s in range(0, count, DESCRIBE_CHUNK))
        else:
            del sample
            chunks = self.describe_all(images, progress)
        for start, chunk in chunks:
            part = slice(start, start + len(chunk))
            rows[part], scales[part] = compact.encode(self.projection.project(chunk))
            if full_sink is not None:
                full_sink(start, chunk)
            elif keep:
                if self.full is None:
                    self.full = np.empty((count, chunk.shape[1]), np.float32)
                self.full[start : start + len(chunk)] = chunk
        self.references, self.scales = rows, scales

    def load_compact(self, rows: np.ndarray, scales: np.ndarray, projection: np.ndarray,
                     full: np.ndarray | None = None) -> None:
        """Take a compact map saved earlier: int8 rows, their scales, the projection (`Projection.to_array`)
        and, for rerank, the full descriptors."""
        self.references, self.scales, self.projection = rows, scales, Projection.from_array(projection)
        self.full = full

    @property
    def reference_count(self) -> int:
        return 0 if self.references is None else len(self.references)

    def similarity(self, queries: np.ndarray) -> np.ndarray:
        """(q, n_ref) similarity of query descriptors to the map; default: dot product (cosine for
        L2-normalised descriptors), one matrix product. A compact map: the dot product of the projected
        query with the int8 map (`compact.similarity`); with rerank, the `rerank` best of those candidates
        scored by the full descriptors' dot product, every other reference -inf (not ranked)."""
        if self.projection is None:
            return queries @ self.references.T

        scores = compact.similarity(self.projection.project(queries), self.references, self.scales)
        if self.rerank <= 0 or self.full is None:
            return scores
        out, depth = np.full_like(scores, -np.inf), min(self.rerank, scores.shape[1])
        for row, query, best in zip(out, np.asarray(queries, np.float32), scores):
            candidates = np.sort(np.argpartition(-best, depth - 1)[:depth])
            row[candidates] = self.full[candidates] @ query
        return out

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

    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
