"""The evaluator's speed and memory, two ways:

1. `ballots`: eight techniques x 607 queries x the five paper rules x K in {1, 5, 10, 20}, from a
   ballots bag, end to end (bag reading, voting, metrics, McNemar, JSON/CSV/Markdown/HTML and
   figures). The ballots bag is synthetic (607 queries, 2,000 references, K = 20, ids near the true
   place with noise).
2. `in-process`: `vpr-evaluate DATASET --techniques hog,sad` on a 10,000-reference, 3,000-query
   dataset bag, the techniques run in-process (descriptors of the map, every query's top 20), then
   the five rules at K in {1, 5, 10, 20}. The dataset is made from the Nordland slice: reference
   v * 1000 + p is Nordland summer frame p shifted by 6 v pixels (circularly) with gain 1 + v / 40,
   query p + 1000 w the winter frame p with the shift and gain of variant 3 w, plus noise; its
   ground truth: the references of that variant at p - 1, p, p + 1. The evaluation runs in a child
   process whose peak resident memory (ru_maxrss) is printed beside what it must hold: the hog map
   (10,000 x 35,721 float32 descriptors at VPR-Bench's 512 x 512) and, for comparison, what one full
   query x reference similarity matrix would take. The descriptor cache is a temporary folder, so
   the map is described (`--cached` runs it a second time, reading the map from the cache).

3. `figures`: `vpr-evaluate bags/corridor_ballots` (VPR-Bench Corridor, eight techniques, 111 queries, the
   five paper rules at K = 5) end to end in this process, and the part of it spent writing the figures
   (`report.write_figures`, `stages.write_figures`, the localisation figures; importing matplotlib included:
   it is imported when the first figure is drawn). The rule kernels are compiled before timing.

Both datasets live in a temporary folder, removed at the end.

    python benchmarks/bench_evaluator.py                 # ballots and in-process
    python benchmarks/bench_evaluator.py ballots
    python benchmarks/bench_evaluator.py figures [--rules all]
    python benchmarks/bench_evaluator.py in-process [--references 10000 --queries 3000] [--cached]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagWriter
from vpr_msgs_py.ballot import BallotData
from vpr_msgs_py.convert import ballot_to_bag
from vpr_msgs_py.dataset import BALLOT_TOPIC, query_stamp_ns
from vpr_voter.importers.cli import write_truth
from vpr_voter.evaluation.cli import main as evaluate
from vpr_voter.voting.rules import PAPER_RULES
from vpr_voter.voting.vote import warm_up

QUERIES, REFERENCES, TECHNIQUES, K = 607, 2000, 8, 20
NORDLAND = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "nordland"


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


def bench_ballots() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "ballots"
        write_bag(bag)
        warm_up(PAPER_RULES)  # the rule kernels compiled (or loaded from numba's cache) before timing
        start = time.perf_counter()
        evaluate([str(bag), "--top-k", "1,5,10,20", "--out", str(Path(tmp) / "report"), "--quiet"])
        elapsed = time.perf_counter() - start
    print(f"ballots: {TECHNIQUES} techniques x {QUERIES} queries x 5 paper rules x K in 1,5,10,20: {elapsed:.2f} s "
          f"end to end (target < 10 s)")


CORRIDOR_BALLOTS = Path(__file__).resolve().parent.parent / "bags" / "corridor_ballots"


def bench_figures(rules: str) -> None:
    from vpr_voter.evaluation import report, stages
    from vpr_voter.voting.rules import RULES

    spent = [0.0]

    def timed(write):
        def run(*args, **kwargs):
            start = time.perf_counter()
            try:
                return write(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - start
        return run

    warm_up(list(RULES) if rules == "all" else rules.split(","))
    report.write_figures, stages.write_figures = timed(report.write_figures), timed(stages.write_figures)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        evaluate([str(CORRIDOR_BALLOTS), "--rules", rules, "--out", str(Path(tmp) / "report"), "--quiet"])
        elapsed = time.perf_counter() - start
    print(f"figures: vpr-evaluate bags/corridor_ballots --rules {rules}: figures {spent[0]:.2f} s of {elapsed:.2f} s "
          "end to end (target: figures <= 1.5 s)")


def variant(image: np.ndarray, v: int) -> np.ndarray:
    """Nordland frame `image` as place variant v: shifted 6 v pixels (circularly), gain 1 + v / 40."""
    return np.clip(np.roll(image, 6 * v, axis=1).astype(np.float32) * (1 + v / 40), 0, 255).astype(np.uint8)


def write_dataset(folder: Path, references: int, queries: int) -> None:
    """A VPR-Bench folder (ref/, query/, ground_truth_new.npy) of the variants described above."""
    import cv2

    places = len(list((NORDLAND / "ref").glob("*.jpg")))
    if not places:
        raise SystemExit(f"{NORDLAND} is missing: the in-process benchmark builds its dataset from the Nordland slice")
    summer = [cv2.imread(str(NORDLAND / "ref" / f"{p}.jpg")) for p in range(places)]
    winter = [cv2.imread(str(NORDLAND / "query" / f"{p}.jpg")) for p in range(places)]
    (folder / "ref").mkdir(parents=True)
    (folder / "query").mkdir()
    for r in range(references):
        cv2.imwrite(str(folder / "ref" / f"{r}.jpg"), variant(summer[r % places], r // places))
    rng = np.random.default_rng(0)
    truth = np.empty((queries, 2), dtype=object)
    variants = max(references // places, 1)
    for q in range(queries):
        p, v = q % places, (3 * (q // places)) % variants
        noisy = variant(winter[p], v).astype(np.int16) + rng.integers(-8, 9, size=winter[p].shape)
        cv2.imwrite(str(folder / "query" / f"{q}.jpg"), np.clip(noisy, 0, 255).astype(np.uint8))
        correct = [v * places + x for x in (p - 1, p, p + 1) if 0 <= x < places and v * places + x < references]
        truth[q] = [q, np.array(correct)]
    np.save(folder / "ground_truth_new.npy", truth, allow_pickle=True)


def evaluate_child(bag: Path, out: Path, cache: Path) -> tuple[float, float, dict]:
    """vpr-evaluate BAG --techniques hog,sad in a child process: (seconds, peak RSS in GB, report)."""
    import resource

    # The rule kernels are compiled first (numba; cached on disk, recompiled after a change), so the
    # time is the evaluation's, not the compiler's.
    code = ("import sys, time; from vpr_voter.voting.vote import warm_up; from vpr_voter.voting.rules import PAPER_RULES; "
            "warm_up(PAPER_RULES); from vpr_voter.evaluation.cli import main; start = time.perf_counter(); "
            f"status = main([{str(bag)!r}, '--techniques', 'hog,sad', '--top-k', '1,5,10,20', '--out', {str(out)!r}, "
            "'--quiet']); print(f'ELAPSED {time.perf_counter() - start}'); sys.exit(status)")
    env = dict(os.environ, XDG_CACHE_HOME=str(cache))
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    done = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True)
    elapsed = float(done.stdout.split("ELAPSED ")[-1])
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB; the largest child so far
    if peak <= before:
        peak = before
    return elapsed, peak / 1024**2, json.loads((out / "report.json").read_text())


def hog_dimensions() -> int:
    """The length of a hog descriptor with the registry's defaults."""
    from vpr_technique_nodes import registry

    return int(registry.create("hog").describe([np.zeros((32, 64, 3), np.uint8)]).shape[1])


def bench_in_process(references: int, queries: int, cached: bool) -> None:
    from vpr_voter.importers.cli import main as import_main

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        start = time.perf_counter()
        write_dataset(tmp / "vprbench", references, queries)
        assert import_main(["dataset", str(tmp / "vprbench"), str(tmp / "bag"), "--name", "synthetic"]) == 0
        print(f"in-process: dataset of {references} references and {queries} queries written and imported in "
              f"{time.perf_counter() - start:.1f} s")
        runs = [("map described", tmp / "report")] + ([("map read from the cache", tmp / "report2")] if cached else [])
        for how, out in runs:
            elapsed, peak_gb, report = evaluate_child(tmp / "bag", out, tmp / "cache")
            accuracy = report["by_k"]["5"]["techniques"]
            hog_map = references * hog_dimensions() * 4 / 1024**3
            matrix = queries * references * 4 / 1024**2
            print(f"in-process ({how}): vpr-evaluate BAG --techniques hog,sad --top-k 1,5,10,20: {elapsed:.1f} s "
                  f"end to end, peak RSS {peak_gb:.2f} GB (the hog map alone: {hog_map:.2f} GB of float32 "
                  f"descriptors; one full similarity matrix would add {matrix:.0f} MB per technique, the kept top-20 "
                  f"ballots take {queries * 2 * 20 * 16 / 1024**2:.1f} MB); top-1 accuracy hog "
                  f"{accuracy['hog']['accuracy']:.3f}, sad {accuracy['sad']['accuracy']:.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", nargs="?", choices=("ballots", "in-process", "both", "figures"), default="both")
    parser.add_argument("--rules", default=",".join(PAPER_RULES), help="figures: the rules evaluated ('all': every rule)")
    parser.add_argument("--references", type=int, default=10_000)
    parser.add_argument("--queries", type=int, default=3_000)
    parser.add_argument("--cached", action="store_true", help="a second in-process run, the map read from the cache")
    args = parser.parse_args()
    if args.which in ("ballots", "both"):
        bench_ballots()
    if args.which in ("in-process", "both"):
        bench_in_process(args.references, args.queries, args.cached)
    if args.which == "figures":
        bench_figures(args.rules)


if __name__ == "__main__":
    main()
