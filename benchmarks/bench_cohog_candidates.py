"""CoHOG with candidate pre-selection: top-1 accuracy and time per query at candidates M = 50, 100
and all (0), on Corridor (111 references, every query) and the Nordland slice (1,000 references,
every 10th query by default: the full search takes about a second a query there).

Each query is ranked as the technique node ranks it (`CoHog.rank`: describe, entropy selection,
pre-selection, convolutional matching); the reference map is described once and shared. Accuracy:
the top-1 id among the query's correct ids (Nordland: one frame of tolerance).

    python benchmarks/bench_cohog_candidates.py [--nordland-step 10] [--candidates 50,100,0]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from vpr_msgs_py.numeric_pickle import load_npy
from vpr_technique_nodes.cohog import CoHog
from vpr_technique_nodes.technique import Query

ROOT = Path(__file__).resolve().parent.parent
NORDLAND = ROOT.parent / "shared" / "data" / "nordland"


def corridor() -> tuple[list, list, list[set[int]]]:
    from vpr_msgs_py.dataset_bags import read_query_frames
    from vpr_technique_nodes.reference import load_reference
    from vpr_voter.evaluation.inputs import read_bag

    bag = ROOT / "bags" / "corridor"
    frames = read_query_frames(bag)
    truth = read_bag(bag).truth
    return load_reference(bag).images, [f.image for f in frames], [truth[f.stamp_ns] for f in frames]


def nordland(step: int) -> tuple[list, list, list[set[int]]]:
    import cv2

    rows = load_npy(NORDLAND / "ground_truth_new.npy")
    refs = [cv2.imread(str(NORDLAND / "ref" / f"{i}.jpg")) for i in range(len(rows))]
    picked = range(0, len(rows), step)
    queries = [cv2.imread(str(NORDLAND / "query" / f"{i}.jpg")) for i in picked]
    return refs, queries, [set(int(x) for x in np.atleast_1d(rows[i][1])) for i in picked]


def measure(name: str, refs: list, queries: list, truth: list[set[int]], candidates: list[int]) -> None:
    start = time.perf_counter()
    technique = CoHog()
    technique.fit(refs)
    described = time.perf_counter() - start
    print(f"{name}: {len(refs)} references described in {described:.1f} s; {len(queries)} queries")
    for m in candidates:
        technique.candidates = m
        start = time.perf_counter()
        top1 = [int(technique.rank(Query(image), 1).ids[0]) for image in queries]
        per_query = (time.perf_counter() - start) / len(queries)
        accuracy = np.mean([w in t for w, t in zip(top1, truth)])
        label = "all" if m == 0 or m >= len(refs) else str(m)
        print(f"  candidates {label:>4}: top-1 accuracy {accuracy:.3f}, {per_query * 1000:.0f} ms per query")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nordland-step", type=int, default=10, help="every N-th Nordland query (default 10)")
    parser.add_argument("--candidates", default="50,100,0", help="M values; 0 = all (default 50,100,0)")
    args = parser.parse_args()
    candidates = [int(x) for x in args.candidates.split(",")]
    measure("Corridor", *corridor(), candidates)
    if NORDLAND.is_dir():
        measure(f"Nordland (every {args.nordland_step}th query)", *nordland(args.nordland_step), candidates)
    else:
        print(f"Nordland: {NORDLAND} is missing, skipped")


if __name__ == "__main__":
    main()
