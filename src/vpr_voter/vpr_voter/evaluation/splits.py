"""The evaluator's calibration/held-out split of a run's frames (`--split`), the one split that
--calibrate and --select learn and report on: nothing is learned or chosen on the held-out frames.

- ``blocks`` (default): the first half of the frames (the first ceil(F / 2)), then the rest. The
  held-out frames are other places, so neighbouring, near-identical frames do not sit on both sides,
  and a sequence window reaches back into the other split only by its inputs, never by their truth.
- ``interleaved``: even frames, then odd frames.
"""
from __future__ import annotations

import numpy as np

class SplitError(ValueError):
    """A split the evaluator does not define; the message names those it does."""


def split_frames(count: int, split: str) -> tuple[np.ndarray, np.ndarray]:
    """(learn, held-out) frame indices of `count` frames under `split` (see the module's definitions)."""
    if split == "blocks":
        half = (count + 1) // 2
        return np.arange(half), np.arange(half, count)
    if split == "interleaved":
        return np.arange(0, count, 2), np.arange(1, count, 2)
    raise SplitError(f"unknown split {split!r}; use blocks or interleaved")
