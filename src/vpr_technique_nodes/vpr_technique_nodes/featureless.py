"""Featureless frames: when a technique must abstain rather than vote (a covered lens, a dark tunnel,
a camera blinded by the sun must not relocalise a robot).

A frame is *featureless* when either gate says so; its ballot is then an abstention (no ids):
- the contrast gate, on the image, before any technique describes it: the *contrast* of an image is
  the standard deviation, in grey levels (0..255), of its grey version averaged (area interpolation)
  to `SMALL` = 32 x 24 pixels. Averaging blocks of pixels removes pixel noise but keeps the structure
  of a scene, so a blank frame with sensor noise has a contrast near 0 and a scene a contrast of
  tens of grey levels. The frame is featureless when its contrast is below `min_contrast`
  (`MIN_CONTRAST` grey levels by default; 0 turns the gate off);
- the ranking gate, on a technique's ranking of the map: a ranking is *tied* when its best score is
  not above its second best by any margin (s1 <= s2). Its first place is then a choice among equals
  (the lower id, by `top_k`'s order), not a place the technique recognised, so it carries no vote.
  Ties further down the ranking are kept. A ranking of one reference cannot tie.
`synthetic_blanks` gives the synthetic frames the contrast gate must call featureless
(benchmarks/bench_featureless.py measures them against the real data sets).
"""
from __future__ import annotations

import cv2
import numpy as np

SMALL = (32, 24)  # (width, height) of the averaged grey image the contrast is measured on
MIN_CONTRAST = 3.0  # grey levels; the default of the technique node's `min_contrast`


def contrast(image: np.ndarray) -> float:
    """Standard deviation (grey levels) of the image's grey version averaged to `SMALL` pixels (gray or
    BGR, uint8)."""

    grey = image if image.ndim == 2 else image[:, :, 0] if image.shape[2] == 1 else \
        cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return float(cv2.resize(grey.astype(np.float32), SMALL, interpolation=cv2.INTER_AREA).std())


def is_featureless(image: np.ndarray, min_contrast: float = MIN_CONTRAST) -> bool:
    """Whether the contrast gate abstains on the image: its contrast is below `min_contrast`."""
    return min_contrast > 0 and contrast(image) < min_contrast


def tied(scores: np.ndarray) -> bool:
    """Whether a ranking's scores (best first) tie at the top: the best is not above the second."""
    return len(scores) >= 2 and not scores[0] > scores[1]


def synthetic_blanks(seed: int = 0) -> dict[str, np.ndarray]:
    """Named BGR frames without structure at the data sets' camera sizes (640 x 480, Corridor's 160 x 120,
    the campus's 426 x 240, Nordland's 64 x 32): blank (0, 128, 255); near-blank (Gaussian noise of sigma
    1 and 2 grey levels on levels 16, 64, 128, 200, in each channel or the same in all three); saturated
    (noise of sigma 2 and 4 clipped at 0 and 255, as a sensor saturates)."""
    rng = np.random.default_rng(seed)
    frames: dict[str, np.ndarray] = {}
    for width, height in ((640, 480), (160, 120), (426, 240), (64, 32)):
        size = f"{width}x{height}"
        for level in (0, 128, 255):
            frames[f"blank {level} {size}"] = np.full((height, width, 3), level, np.uint8)
        cases = [("near-blank", level, sigma) for level in (16, 64, 128, 200) for sigma in (1, 2)]
        cases += [("saturated", level, sigma) for level in (0, 255) for sigma in (2, 4)]
        for kind, level, sigma in cases:
            colour = rng.normal(level, sigma, (height, width, 3))
            grey = np.repeat(rng.normal(level, sigma, (height, width, 1)), 3, axis=2)
            for noise, pixels in (("colour", colour), ("grey", grey)):
                name = f"{kind} {level} sigma {sigma} {noise} {size}"
                frames[name] = np.clip(pixels.round(), 0, 255).astype(np.uint8)
    return frames
