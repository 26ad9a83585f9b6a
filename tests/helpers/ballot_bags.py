"""Small ballots bags written raw (no validation), so a test can put into a bag what a faulty
recorder might: NaN scores, repeated ids, ids beyond the reference set."""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from vpr_msgs_py.bags import BagWriter
from vpr_msgs_py.dataset import BALLOT_TOPIC, GROUND_TRUTH_TOPIC, query_stamp_ns
from vpr_msgs_py.stamps import ns_to_stamp

REFERENCE_SET = "toy/ref"
REFERENCES = 5


def header(types, stamp_ns: int):
    sec, nanosec = ns_to_stamp(stamp_ns)
    return types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="camera")


def write_ballots(path: Path, frames: int, ids_of: Callable[[int, str], Sequence[int]] = lambda q, t: [q % 5, (q + 1) % 5],
                  scores_of: Callable[[int, str], Sequence[float]] = lambda q, t: [1.0, 0.5], truth: bool = True,
                  techniques: Sequence[str] = ("a", "b"),
                  truth_of: Callable[[int], Sequence[int] | None] = lambda q: [q % 5]) -> Path:
    """`frames` queries on the importer's stamp grid, one ballot per technique each, truth = truth_of(q)
    ([q % 5]; [] an off-map query, None no ground-truth message)."""
    with BagWriter(path) as bag:
        t = bag.types
        for q in range(frames):
            stamp = query_stamp_ns(q)
            for technique in techniques:
                msg = t["vpr_msgs/msg/Ballot"](header=header(t, stamp), technique=technique, reference_set=REFERENCE_SET,
                                               ids=np.asarray(ids_of(q, technique), np.uint32),
                                               scores=np.asarray(scores_of(q, technique), np.float32),
                                               compute_time=0.0, reference_count=REFERENCES)
                bag.write(BALLOT_TOPIC, "vpr_msgs/msg/Ballot", msg, stamp)
            if truth and truth_of(q) is not None:
                gt = t["vpr_msgs/msg/GroundTruth"](header=header(t, stamp), query_index=q, reference_set=REFERENCE_SET,
                                                   correct_ids=np.asarray(truth_of(q), np.uint32))
                bag.write(GROUND_TRUTH_TOPIC, "vpr_msgs/msg/GroundTruth", gt, stamp)
    return path
