"""The evaluator's speed: eight techniques x 607 queries x the five paper rules x K in {1, 5, 10, 20},
from a ballots bag, end to end (bag reading, voting, metrics, McNemar, JSON/CSV/Markdown and figures).

The ballots bag is synthetic (607 queries, 2,000 references, K = 20, ids near the true place with
noise), written once into a temporary folder.

    python benchmarks/bench_evaluator.py
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagWriter
from vpr_msgs_py.ballot import BallotData
from vpr_msgs_py.convert import ballot_to_bag
from vpr_msgs_py.dataset import BALLOT_TOPIC, query_stamp_ns
from vpr_voter.dataset_import import write_truth
from vpr_voter.evaluation.cli import main as evaluate

QUERIES, REFERENCES, TECHNIQUES, K = 607, 2000, 8, 20


def write_bag(path: Path) -> None:
    rng = np.random.default_rng(0)
    with BagWriter(path) as bag:
        for q in range(QUERIES):
            place = int(rng.integers(0, REFERENCES))
            for t in range(TECHNIQUES):
                near = place + rng.integers(-30, 31, size=3 * K)
                far = rng.integers(0, REFERENCES, size=K)
                ids = [int(i) for i in dict.fromkeys(np.clip(np.r_[near[: K // 2], far, near[K // 2:]], 0, REFERENCES - 1))][:K]
                b = BallotData(query_stamp_ns(q), f"technique_{t}", "synthetic/ref", np.array(ids),
                               np.sort(rng.random(len(ids)))[::-1], reference_count=REFERENCES)
                bag.write(BALLOT_TOPIC, "vpr_msgs/msg/Ballot", ballot_to_bag(b, bag.store), query_stamp_ns(q))
            write_truth(bag, query_stamp_ns(q), q, "synthetic/ref", list(range(max(place - 2, 0), place + 3)))


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "ballots"
        write_bag(bag)
        start = time.perf_counter()
        evaluate([str(bag), "--top-k", "1,5,10,20", "--out", str(Path(tmp) / "report"), "--quiet"])
        elapsed = time.perf_counter() - start
    print(f"{TECHNIQUES} techniques x {QUERIES} queries x 5 paper rules x K in 1,5,10,20: {elapsed:.2f} s end to end "
          f"(target < 10 s)")


if __name__ == "__main__":
    main()
