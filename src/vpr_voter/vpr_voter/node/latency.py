"""Decision-latency statistics over a rolling window held in a preallocated buffer, so a voter that
runs for hours neither grows in memory nor spends longer on its diagnostics."""
from __future__ import annotations

import numpy as np


class LatencyWindow:
    """The last `size` latencies (seconds) in a ring buffer; `maximum` and `count` cover the whole run."""

    def __init__(self, size: int = 10_000):
        if size < 1:
            raise ValueError(f"a latency window holds at least one sample, got size {size}")
        self._values = np.zeros(size)  # written in place: the buffer's memory is fixed from the start
        self._values[:] = np.nan
        self.count = 0
        self.maximum = 0.0

    def add(self, seconds: float) -> None:
        self._values[self.count % len(self._values)] = seconds
        self.count += 1
        self.maximum = max(self.maximum, seconds)

    def percentile(self, q: float) -> float:
        """The q-th percentile (0..100) of the window's samples; 0 before the first one."""
        if self.count == 0:
            return 0.0
        return float(np.percentile(self._values[: min(self.count, len(self._values))], q))

    def __len__(self) -> int:
        return min(self.count, len(self._values))
