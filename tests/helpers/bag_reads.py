"""Counts of how often each bag is opened and read, to check that a tool reads each bag once."""
from __future__ import annotations

from collections import Counter
from pathlib import Path

from vpr_msgs_py import bags


def count_bag_reads(monkeypatch) -> dict[str, Counter]:
    """Per bag folder name: how often rosbags' Reader (the class `vpr_msgs_py.bags` opens bags with) opens
    it ("opened") and is asked for its messages ("read"), from now to the end of the test."""
    counts: dict[str, Counter] = {"opened": Counter(), "read": Counter()}

    class Counting(bags.Reader):
        def __init__(self, path, *args, **kwargs):
            super().__init__(path, *args, **kwargs)
            self.counted = Path(path).resolve().name
            counts["opened"][self.counted] += 1

        def messages(self, *args, **kwargs):
            counts["read"][self.counted] += 1
            return super().messages(*args, **kwargs)

    monkeypatch.setattr(bags, "Reader", Counting)
    return counts


def once(*names: str) -> dict[str, Counter]:
    """The counts of a run that opened and read each of the bags `names` once, and no other bag."""
    return {"opened": Counter(names), "read": Counter(names)}
