"""HOG: a Dalal-Triggs histogram of oriented gradients of the whole image as a global descriptor.

VPR-Bench's configuration: the image resized to 512 x 512, 16 x 16 blocks at stride 8 of
16 x 16 cells, 9 orientation bins (OpenCV's HOGDescriptor), compared by cosine similarity.
VPR-Bench ran it on the colour images as cv2.imread gives them, so `color` (default) keeps the
three channels: OpenCV then takes, at each pixel, the gradient of the channel where it is strongest.
On Corridor this reproduces VPR-Bench's HOG matrix (r = 0.996), where gray input gives r = 0.949.
(Dalal & Triggs, CVPR 2005; as used in VPR-Bench, Zaffar et al., IJCV 2021.)
A large map stores compact descriptors (`dims`, see `technique` and `compact`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import cv2
import numpy as np

from vpr_technique_nodes.technique import Technique, l2_normalise, to_gray


@dataclass
class Hog(Technique):
    size: int = 512
    block: int = 16
    stride: int = 8
    cell: int = 16
    bins: int = 9
    color: bool = True  # describe colour images in colour (as VPR-Bench); False: convert to gray first

    def __post_init__(self) -> None:

        self.name = "hog"
        self.describe_threads = 2  # OpenCV's HOG releases the GIL: `fit` describes two chunks at once
        self._hog = cv2.HOGDescriptor((self.size, self.size), (self.block, self.block),
                                      (self.stride, self.stride), (self.cell, self.cell), self.bins)

    def parameters(self) -> dict[str, Any]:
        return {"size": self.size, "block": self.block, "stride": self.stride, "cell": self.cell, "bins": self.bins,
                "color": self.color}

    def _input(self, image: np.ndarray) -> np.ndarray:
        if self.color and image.ndim == 3 and image.shape[2] == 3:
            return image
        return to_gray(image)

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:

        rows = [self._hog.compute(cv2.resize(self._input(img), (self.size, self.size))).ravel() for img in images]
        return l2_normalise(np.asarray(rows, dtype=np.float32).reshape(len(rows), -1))
