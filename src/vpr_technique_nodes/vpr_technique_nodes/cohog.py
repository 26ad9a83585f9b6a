"""CoHOG: entropy-selected regions, regional HOG, convolutional matching of regions.

As published (Zaffar et al., "CoHOG: A Light-weight, Compute-efficient and Training-free Visual
Place Recognition Technique for Changing Environments", RA-L 2020) and run in VPR-Bench:
- the gray image is resized to 512 x 512; a HOG with 16 x 16 cells and 8 orientation bins
  (unsigned magnitude |(gx + gy) / 2| of 5 x 5 Sobel gradients, angles over 360 degrees, each vote
  split linearly between its two nearest bins) describes every 2 x 2-cell region, L2-normalised:
  31 x 31 = 961 overlapping regions of 32 values;
- a query's regions are selected by image entropy: the local entropy (radius 5, of a 100 x 100
  copy, resized back) averaged over a region and divided by 8 bits must reach `entropy_threshold`;
- the similarity to a reference is the mean, over the selected query regions, of the best dot
  product with any of the reference's regions (regions may match anywhere: "convolutional").
Matching is vectorised over batches of references (one batched matrix product per batch).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from vpr_technique_nodes.technique import Query, Ranking, Technique, top_k, to_gray

SIZE = 512


def regional_hog(gray: np.ndarray, cell: int = 16, bins: int = 8) -> np.ndarray:
    """(regions, 4 * bins) L2-normalised HOG of every 2 x 2-cell region of a 512 x 512 gray image."""
    import cv2

    img = gray.astype(np.float64)
    gx = cv2.Sobel(img, cv2.CV_64F, 1, 0, ksize=5)
    gy = cv2.Sobel(img, cv2.CV_64F, 0, 1, ksize=5)
    magnitude = np.abs(0.5 * gx + 0.5 * gy)
    angle = cv2.phase(gx, gy, angleInDegrees=True)
    unit = 360.0 / bins
    low = np.minimum((angle // unit).astype(np.int64), bins - 1)
    frac = (angle - low * unit) / unit
    high = (low + 1) % bins
    n = gray.shape[0] // cell
    cell_index = (np.arange(gray.shape[0]) // cell)[:, None] * n + (np.arange(gray.shape[1]) // cell)[None, :]
    votes = np.concatenate([(cell_index * bins + low).ravel(), (cell_index * bins + high).ravel()])
    weights = np.concatenate([(magnitude * (1 - frac)).ravel(), (magnitude * frac).ravel()])
    hist = np.bincount(votes, weights=weights, minlength=n * n * bins).reshape(n, n, bins)
    regions = np.concatenate([hist[:-1, :-1], hist[:-1, 1:], hist[1:, :-1], hist[1:, 1:]], axis=2)
    regions = regions.reshape(-1, 4 * bins)
    norms = np.linalg.norm(regions, axis=1, keepdims=True)
    return (regions / np.where(norms > 0, norms, 1.0)).astype(np.float32)


def local_entropy(gray: np.ndarray, radius: int = 5) -> np.ndarray:
    """Shannon entropy (bits) of the gray levels in a disk of `radius` around each pixel
    (pixels outside the image are left out, as skimage.filters.rank.entropy does)."""
    h, w = gray.shape
    offsets = [(dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1)
               if dy * dy + dx * dx <= radius * radius]
    padded = np.full((h + 2 * radius, w + 2 * radius), -1, dtype=np.int16)
    padded[radius:-radius, radius:-radius] = gray
    stack = np.stack([padded[radius + dy : radius + dy + h, radius + dx : radius + dx + w] for dy, dx in offsets])
    stack.sort(axis=0)
    valid = stack >= 0
    count = valid.sum(axis=0)
    # entropy = log2(n) - (1/n) sum over runs of equal values of L log2 L, and a run of length L
    # contributes log2 L once per element: find each element's run start and end along the axis.
    index = np.arange(len(stack))[:, None, None]
    new = np.ones(stack.shape, bool)
    new[1:] = stack[1:] != stack[:-1]
    start = np.maximum.accumulate(np.where(new, index, 0), axis=0)
    last = np.ones(stack.shape, bool)
    last[:-1] = new[1:]
    end = np.minimum.accumulate(np.where(last, index, len(stack))[::-1], axis=0)[::-1]
    run_log = np.where(valid, np.log2(end - start + 1.0), 0.0).sum(axis=0)
    n = np.maximum(count, 1)
    return np.log2(n) - run_log / n


@dataclass
class CoHog(Technique):
    cell: int = 16
    bins: int = 8
    entropy_threshold: float = 0.4
    batch: int = 32  # references matched per batched product

    def __post_init__(self) -> None:
        self.name = "cohog"

    def parameters(self) -> dict[str, Any]:
        return {"cell": self.cell, "bins": self.bins}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        import cv2

        rows = [regional_hog(cv2.resize(to_gray(img), (SIZE, SIZE)), self.cell, self.bins).ravel() for img in images]
        return np.asarray(rows, np.float32).reshape(len(rows), -1)

    def goodness(self, image: np.ndarray) -> np.ndarray:
        """(regions,) bool: the query regions whose mean local entropy / 8 reaches the threshold."""
        import cv2

        gray = cv2.resize(to_gray(image), (SIZE, SIZE))
        small = cv2.resize(gray, (100, 100))
        ent = cv2.resize(local_entropy(small), (SIZE, SIZE))
        n = SIZE // self.cell
        cells = ent.reshape(n, self.cell, n, self.cell).sum(axis=(1, 3))
        windows = cells[:-1, :-1] + cells[:-1, 1:] + cells[1:, :-1] + cells[1:, 1:]
        return (windows / (8 * 4 * self.cell * self.cell) >= self.entropy_threshold).ravel()

    def match(self, query_regions: np.ndarray, good: np.ndarray) -> np.ndarray:
        """(n_ref,) CoHOG similarity of one query (its regions and their selection) to every reference."""
        depth = 4 * self.bins
        selected = query_regions.reshape(-1, depth)[good]
        refs = self.references.reshape(self.reference_count, -1, depth)
        if len(selected) == 0:
            return np.zeros(self.reference_count, np.float32)
        out = np.empty(self.reference_count, np.float32)
        selected_t = np.ascontiguousarray(selected.T)
        for start in range(0, self.reference_count, self.batch):
            block = refs[start : start + self.batch]  # (b, regions, depth)
            dots = (block.reshape(-1, depth) @ selected_t).reshape(len(block), -1, len(selected))  # one GEMM
            out[start : start + len(block)] = dots.max(axis=1).mean(axis=1)
        return out

    def rank(self, query: Query, k: int) -> Ranking:
        return top_k(self.match(self.describe([query.image])[0], self.goodness(query.image)), k)

    def similarity_matrix(self, images: Sequence[np.ndarray], batch: int = 64) -> np.ndarray:
        return np.stack([self.match(self.describe([img])[0], self.goodness(img)) for img in images])
