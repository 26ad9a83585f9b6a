"""The live voter says at start that min_confidence without a calibration thresholds a raw confidence (issue 25)."""
from __future__ import annotations

import time

import pytest

from helpers.graph import Graph

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_min_confidence_without_a_calibration_is_warned_about_once_at_start(in_domain, tmp_path):
    graph = Graph(in_domain, tmp_path)
    try:
        graph.voter("voter", voters=["hog"], min_confidence=0.5)
        deadline = time.monotonic() + 180  # a first start may compile the rules
        while "configured:" not in graph.log("voter") and graph.procs["voter"].poll() is None:
            assert time.monotonic() < deadline, f"the voter did not configure:\n{graph.log('voter')}"
            time.sleep(0.1)
        log = graph.log("voter")
        assert graph.procs["voter"].poll() is None, log
        warnings = [line for line in log.splitlines() if "is not a probability" in line]
        assert len(warnings) == 1 and "min_confidence 0.5" in warnings[0] and "-p calibration:=FILE" in warnings[0]
    finally:
        graph.stop_all()
