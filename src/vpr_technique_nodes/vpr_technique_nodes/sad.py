"""SAD: patch-normalised sum of absolute differences between tiny downsampled images.

Each image is converted to gray, resized to `width` x `height` pixels (area interpolation), and
every `patch` x `patch` patch is normalised to zero mean and unit standard deviation; two images
are compared by the mean absolute difference of their pixels, and the similarity is its negative
(higher = more similar). (Milford, "Vision-based place recognition: how low can you go?", IJRR 2013.)
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Sequence

import cv2
import numpy as np

from vpr_technique_nodes.technique import Ranking, Technique, TechniqueError, to_gray

PARALLEL_FROM = 2048  # references per slice below which one batchDistance call is cheaper


@dataclass
class Sad(Technique):
    width: int = 32
    height: int = 24
    patch: int = 8
    chunk: int = 256  # references compared per step of `similarity` (keeps the temporary array in cache)
    threads: int = min(os.cpu_count() or 1, 4)  # slices of a large map searched at once by `nearest`
    _pool: ThreadPoolExecutor | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.name = "sad"
        if self.width % self.patch or self.height % self.patch:
            raise TechniqueError(f"sad: width {self.width} and height {self.height} must be multiples of patch {self.patch}")

    def parameters(self) -> dict[str, Any]:
        return {"width": self.width, "height": self.height, "patch": self.patch}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:

        tiny = np.stack([cv2.resize(to_gray(img), (self.width, self.height), interpolation=cv2.INTER_AREA)
                         for img in images]).astype(np.float32) if len(images) else np.zeros((0, self.height, self.width), np.float32)
        p = self.patch
        blocks = tiny.reshape(len(tiny), self.height // p, p, self.width // p, p)
        mean = blocks.mean(axis=(2, 4), keepdims=True)
        std = blocks.std(axis=(2, 4), keepdims=True)
        normalised = (blocks - mean) / np.where(std > 0, std, 1.0)
        return normalised.reshape(len(tiny), -1).astype(np.float32)

    def nearest(self, descriptor: np.ndarray, k: int) -> Ranking:
        """The k nearest references in L1 distance: OpenCV's batchDistance keeps the k best in one
        SIMD pass, over `threads` slices of a large map at once; equal distances: the lower id first."""

        k = min(k, self.reference_count)
        if k <= 0:
            return Ranking(np.zeros(0, np.uint32), np.zeros(0, np.float32))
        query = np.ascontiguousarray(descriptor.reshape(1, -1), dtype=np.float32)
        parts = max(1, min(self.threads, self.reference_count // PARALLEL_FROM))
        bounds = np.linspace(0, self.reference_count, parts + 1).astype(int)

        def best(i: int) -> tuple[np.ndarray, np.ndarray]:
            refs = self.references[bounds[i] : bounds[i + 1]]
            distance, index = cv2.batchDistance(query, refs, cv2.CV_32F, normType=cv2.NORM_L1, K=min(k, len(refs)))
            return distance[0], index[0].astype(np.int64) + bounds[i]

        if parts == 1:
            distance, index = best(0)
        else:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="sad")
            found = list(self._pool.map(best, range(parts)))  # OpenCV releases the GIL
            distance = np.concatenate([d for d, _ in found])
            index = np.concatenate([i for _, i in found])
            order = np.lexsort((index, distance))[:k]
            distance, index = distance[order], index[order]
        return Ranking(index.astype(np.uint32), (-distance / query.shape[1]).astype(np.float32))

    def similarity(self, queries: np.ndarray) -> np.ndarray:
        out = np.empty((len(queries), self.reference_count), np.float32)
        for start in range(0, self.reference_count, self.chunk):
            refs = self.references[start : start + self.chunk]
            out[:, start : start + len(refs)] = -np.abs(queries[:, None, :] - refs[None, :, :]).mean(axis=2)
        return out
