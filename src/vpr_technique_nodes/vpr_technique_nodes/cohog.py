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

Candidate pre-selection (`candidates` = M > 0; 0 matches every reference, as published; -1, the
default, is AUTO_CANDIDATES for maps of more than CANDIDATES_FROM references, else every one):
convolutional matching costs about 1 ms per reference, so a large map first keeps the M
references whose regions best match the query's selected regions *in place* (the mean dot product
of each selected region with the reference's region at the same position: one matrix-vector
product over the stored descriptors), and matches only those convolutionally. The ranking then
holds at most M references.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Sequence

import cv2
import numpy as np

from vpr_technique_nodes.technique import Query, Ranking, Technique, TechniqueError, top_k, to_gray

SIZE = 512
CANDIDATES_FROM = 250  # candidates -1 (auto): maps of more references than this are pre-selected
AUTO_CANDIDATES = 50  # the references pre-selected under candidates -1


@lru_cache(maxsize=8)
def _cell_bins(height: int, width: int, cell: int, bins: int) -> np.ndarray:
    """(height, width) index of each pixel's cell times `bins`: the first histogram slot it votes in."""
    n = width // cell
    return (((np.arange(height) // cell)[:, None] * n + (np.arange(width) // cell)[None, :]) * bins).astype(np.intp)


def regional_hog(gray: np.ndarray, cell: int = 16, bins: int = 8) -> np.ndarray:
    """(regions, 4 * bins) L2-normalised HOG of every 2 x 2-cell region of a 512 x 512 gray image."""

    img = gray.astype(np.float64)
    gx = cv2.Sobel(img, cv2.CV_64F, 1, 0, ksize=5)
    gy = cv2.Sobel(img, cv2.CV_64F, 0, 1, ksize=5)
    magnitude = np.abs(gx + gy)
    magnitude *= 0.5
    scaled = cv2.phase(gx, gy, angleInDegrees=True) / (360.0 / bins)  # angle in bin units
    low = scaled.astype(np.intp)  # angles are >= 0: truncation is the floor
    np.minimum(low, bins - 1, out=low)
    high = low + 1
    high[high == bins] = 0
    upper = magnitude * (scaled - low)  # the vote's share for the upper bin
    base = _cell_bins(gray.shape[0], gray.shape[1], cell, bins)
    n = gray.shape[0] // cell
    size = n * n * bins
    hist = np.bincount((base + low).ravel(), weights=(magnitude - upper).ravel(), minlength=size)
    hist += np.bincount((base + high).ravel(), weights=upper.ravel(), minlength=size)
    hist = hist.reshape(n, n, bins)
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
    m = len(offsets)
    padded = np.zeros((h + 2 * radius, w + 2 * radius), dtype=np.int16)  # 0 = outside, level v = v + 1
    padded[radius:-radius, radius:-radius] = gray.astype(np.int16) + 1
    disk = np.empty((h, w, m), np.int16)  # each pixel's disk, contiguous, then sorted
    for i, (dy, dx) in enumerate(offsets):
        disk[:, :, i] = padded[radius + dy : radius + dy + h, radius + dx : radius + dx + w]
    disk.sort(axis=2)
    # entropy = log2(n) - (1/n) sum over runs of equal levels of L log2 L, and L log2 L is the sum of
    # f(r) = r log2 r - (r - 1) log2 (r - 1) over the places r = 1..L within the run: a table lookup.
    new = np.empty(disk.shape, bool)
    new[..., 0] = True
    np.not_equal(disk[..., 1:], disk[..., :-1], out=new[..., 1:])
    place = np.arange(m, dtype=np.int16)
    run_start = np.maximum.accumulate(np.where(new, place, np.int16(0)), axis=2)
    r = np.arange(1, m + 1)
    table = np.zeros(m + 1)
    table[1:] = r * np.log2(r) - (r - 1) * np.log2(np.maximum(r - 1, 1))
    run_log = table[place - run_start + 1].sum(axis=2)
    outside = (disk == 0).sum(axis=2)  # the run of outside places, sorted first, is taken back out
    run_log -= np.where(outside > 0, outside * np.log2(np.maximum(outside, 1)), 0.0)
    n = np.maximum(m - outside, 1)
    return np.log2(n) - run_log / n


@dataclass
class CoHog(Technique):
    cell: int = 16
    bins: int = 8
    entropy_threshold: float = 0.4
    candidates: int = -1  # references pre-selected for matching (0: all; -1: auto, see the module)
    batch: int = 32  # references matched per batched product

    def __post_init__(self) -> None:
        self.name = "cohog"
        if self.candidates < -1:
            raise TechniqueError(f"cohog: candidates {self.candidates} must be -1 (auto), 0 (every reference) or a "
                                 "count of references")

    def parameters(self) -> dict[str, Any]:
        return {"cell": self.cell, "bins": self.bins}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:

        rows = [regional_hog(cv2.resize(to_gray(img), (SIZE, SIZE)), self.cell, self.bins).ravel() for img in images]
        return np.asarray(rows, np.float32).reshape(len(rows), -1)

    def goodness(self, image: np.ndarray) -> np.ndarray:
        """(regions,) bool: the query regions whose mean local entropy / 8 reaches the threshold."""

        gray = cv2.resize(to_gray(image), (SIZE, SIZE))
        small = cv2.resize(gray, (100, 100))
        ent = cv2.resize(local_entropy(small), (SIZE, SIZE))
        n = SIZE // self.cell
        cells = ent.reshape(n, self.cell, n, self.cell).sum(axis=(1, 3))
        windows = cells[:-1, :-1] + cells[:-1, 1:] + cells[1:, :-1] + cells[1:, 1:]
        return (windows / (8 * 4 * self.cell * self.cell) >= self.entropy_threshold).ravel()

    def match(self, query_regions: np.ndarray, good: np.ndarray, among: np.ndarray | None = None) -> np.ndarray:
        """CoHOG similarity of one query (its regions and their selection) to every reference, or to the
        references `among` (ids) only: (n_ref,) or (len(among),)."""
        depth = 4 * self.bins
        selected = query_regions.reshape(-1, depth)[good]
        refs = self.references.reshape(self.reference_count, -1, depth)
        ids = np.arange(self.reference_count) if among is None else np.asarray(among)
        if len(selected) == 0:
            return np.zeros(len(ids), np.float32)
        out = np.empty(len(ids), np.float32)
        selected_t = np.ascontiguousarray(selected.T)
        for start in range(0, len(ids), self.batch):
            block = refs[start : start + self.batch] if among is None else refs[ids[start : start + self.batch]]
            dots = (block.reshape(-1, depth) @ selected_t).reshape(len(block), -1, len(selected))  # one GEMM
            out[start : start + len(block)] = dots.max(axis=1).mean(axis=1)
        return out

    def preselect(self, query_regions: np.ndarray, good: np.ndarray) -> np.ndarray:
        """Ids of the `candidates` references whose regions best match the query's selected regions in
        place (mean aligned dot product), best first; ties: the lower id first."""
        depth = 4 * self.bins
        masked = (query_regions.reshape(-1, depth) * good[:, None]).ravel()  # unselected regions count 0
        aligned = self.references @ masked.astype(np.float32)
        return top_k(aligned, self.preselected or self.reference_count).ids.astype(np.intp)

    @property
    def preselected(self) -> int:
        """The references pre-selected for the map as fitted (0: every one)."""
        if self.candidates == -1:
            return AUTO_CANDIDATES if self.reference_count > CANDIDATES_FROM else 0
        return self.candidates

    def rank(self, query: Query, k: int) -> Ranking:
        regions, good = self.describe([query.image])[0], self.goodness(query.image)
        if not self.preselected or self.preselected >= self.reference_count:
            return top_k(self.match(regions, good), k)
        among = np.sort(self.preselect(regions, good))  # by id, so equal scores rank the lower id first
        found = top_k(self.match(regions, good, among), k)
        return Ranking(among[found.ids].astype(np.uint32), found.scores)

    def similarity_matrix(self, images: Sequence[np.ndarray], batch: int = 64) -> np.ndarray:
        return np.stack([self.match(self.describe([img])[0], self.goodness(img)) for img in images])
