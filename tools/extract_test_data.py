#!/usr/bin/env python3
"""Make tests/data/vpr-bench-corridor/ from ../shared/data/vpr-bench (VPR-Bench, MIT licence).

    .venv/bin/python tools/extract_test_data.py [--shared ../shared] [--out tests/data/vpr-bench-corridor]

Writes plain numeric .npy files (no pickle), so the tests read them with numpy's default `allow_pickle=False`:
- HOG.npy, CoHOG.npy: item 3 of precomputed/corridor/<technique>/precomputed_data_corrected.npy, the (111, 111)
  query x reference similarity matrix, as float32 (as `vpr_technique_nodes.precomputed` reads it);
- ground_truth.npy: corridor/ground_truth_new.npy as a (111, longest row) int16 array, row q the reference ids
  that count as correct for query q, padded with -1;
and copies LICENSE-VPR-Bench beside them. Corridor's images are in the bundled bags/corridor.
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

from vpr_technique_nodes.precomputed import load_vpr_bench_matrix
from vpr_voter.importers.vprbench import load_ground_truth

REPO = Path(__file__).resolve().parent.parent
TECHNIQUES = ("HOG", "CoHOG")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=REPO.parent / "shared", help="the shared folder (../shared)")
    parser.add_argument("--out", type=Path, default=REPO / "tests" / "data" / "vpr-bench-corridor")
    args = parser.parse_args(argv)
    bench = args.shared / "data" / "vpr-bench"
    if not (bench / "corridor" / "ground_truth_new.npy").is_file():
        print(f"extract_test_data: {bench} has no corridor/ground_truth_new.npy; pass --shared SHARED_FOLDER",
              file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    for technique in TECHNIQUES:
        matrix = load_vpr_bench_matrix(bench / "precomputed/corridor" / technique / "precomputed_data_corrected.npy")
        np.save(args.out / f"{technique}.npy", matrix.astype(np.float32), allow_pickle=False)
    rows = load_ground_truth(bench / "corridor" / "ground_truth_new.npy")
    truth = np.full((len(rows), max(map(len, rows))), -1, np.int16)
    for q, row in enumerate(rows):
        truth[q, :len(row)] = row
    np.save(args.out / "ground_truth.npy", truth, allow_pickle=False)
    shutil.copyfile(bench / "LICENSE-VPR-Bench", args.out / "LICENSE-VPR-Bench")
    print(f"wrote {', '.join(f'{t}.npy' for t in TECHNIQUES)}, ground_truth.npy and LICENSE-VPR-Bench to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
