"""The featureless gates (vpr_technique_nodes.featureless) against real and synthetic frames.

    .venv/bin/python benchmarks/bench_featureless.py [--shared ../shared] [--no-rankings]

Prints, per set of frames, how many the contrast gate calls featureless at the default min_contrast
(every real frame must pass, every synthetic blank must not) and the lowest (real) or highest
(synthetic) contrast, then the margin: the lowest contrast of a real frame over the highest of a
synthetic one. With rankings (the default), also how many real queries each technique abstains on
through `Technique.votes` (both gates): hog and sad on every query set, cohog on Corridor and the
campus bag (on Nordland's 1,000 x 1,000 it would take some 20 minutes).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from vpr_msgs_py.dataset_bags import read_query_frames
from vpr_technique_nodes import registry
from vpr_technique_nodes.featureless import MIN_CONTRAST, contrast, synthetic_blanks
from vpr_technique_nodes.reference import load_reference
from vpr_technique_nodes.technique import Query

REPO = Path(__file__).resolve().parent.parent


def folder_images(folder: Path, pattern: str) -> list[np.ndarray]:
    """The images of a folder in the integer order of the numbers in their names (Nordland's are not padded)."""
    files = sorted(folder.glob(pattern), key=lambda p: int("".join(c for c in p.stem if c.isdigit()) or 0))
    if not files:
        raise SystemExit(f"bench_featureless: no {pattern} in {folder}; pass --shared PATH to the shared data")
    return [cv2.imread(str(p)) for p in files]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=REPO.parent / "shared", help="the shared data folder")
    parser.add_argument("--no-rankings", action="store_true", help="the contrast gate only")
    args = parser.parse_args()
    data = args.shared / "data"
    bags = REPO / "bags"
    # (name, references, queries): the sets of real frames
    sets = [("corridor (vpr-bench)", folder_images(data / "vpr-bench/corridor/ref", "*.jpg"),
             folder_images(data / "vpr-bench/corridor/query", "*.jpg")),
            ("nordland summer / winter", folder_images(data / "nordland/ref", "*.jpg"),
             folder_images(data / "nordland/query", "*.jpg")),
            ("route-campus", folder_images(data / "route-campus", "image_*.png"), []),
            ("bags/corridor", load_reference(bags / "corridor").images,
             [f.image for f in read_query_frames(bags / "corridor")]),
            ("bags/campus", load_reference(bags / "campus/map").images,
             [f.image for f in read_query_frames(bags / "campus/queries")])]
    print(f"contrast gate: featureless below min_contrast = {MIN_CONTRAST:g} grey levels")
    print(f"{'frames':<34}{'count':>7}{'featureless':>13}{'lowest':>9}{'highest':>9}")
    lowest_real = np.inf
    for name, refs, queries in sets:
        values = np.array([contrast(image) for image in refs + queries])
        lowest_real = min(lowest_real, values.min())
        featureless = int((values < MIN_CONTRAST).sum())
        print(f"{name:<34}{len(values):>7}{featureless:>13}{values.min():>9.2f}{values.max():>9.2f}")
    blanks = synthetic_blanks()
    kinds: dict[str, list[float]] = {}
    for label, image in blanks.items():
        kinds.setdefault(label.split()[0], []).append(contrast(image))
    highest_blank = max(max(v) for v in kinds.values())
    for kind, values in kinds.items():
        v = np.array(values)
        print(f"{'synthetic ' + kind:<34}{len(v):>7}{int((v < MIN_CONTRAST).sum()):>13}{v.min():>9.2f}{v.max():>9.2f}")
    print(f"margin: lowest real contrast {lowest_real:.2f}, highest synthetic {highest_blank:.2f} "
          f"(ratio {lowest_real / highest_blank:.1f}; the threshold {MIN_CONTRAST:g} is "
          f"{lowest_real / MIN_CONTRAST:.1f}x below the one and {MIN_CONTRAST / highest_blank:.1f}x above the other)")
    if args.no_rankings:
        return
    print("\nboth gates through Technique.votes (queries abstained on / queries), top 20")
    for name, refs, queries in sets:
        if not queries:
            continue
        for technique_name in ("hog", "sad", "cohog"):
            if technique_name == "cohog" and len(refs) * len(queries) > 100_000:
                continue
            technique = registry.create(technique_name)
            technique.fit(refs)
            started = time.perf_counter()
            step = 64 if technique.batched else 1
            votes = [v for s in range(0, len(queries), step) for v in
                     technique.votes([Query(q) for q in queries[s : s + step]], 20)]
            reasons = sorted({v.abstention.split()[0] for v in votes if v.abstention})
            abstained = sum(bool(v.abstention) for v in votes)
            print(f"  {name:<32}{technique_name:<7}{abstained:>5} / {len(queries):<6}"
                  f"{' (' + ', '.join(reasons) + ')' if reasons else ''} {time.perf_counter() - started:.1f} s")
    blank_refs = sets[0][1]
    for technique_name in ("hog", "sad", "cohog"):
        technique = registry.create(technique_name)
        technique.fit(blank_refs)
        frames = [Query(image) for image in blanks.values()]
        on = sum(bool(v.abstention) for v in technique.votes(frames, 20)) if technique.batched else \
            sum(bool(technique.vote(f, 20).abstention) for f in frames)
        technique.min_contrast = 0.0
        off = [technique.vote(Query(blanks[f"blank {level} 160x120"]), 20) for level in (0, 128, 255)]
        print(f"  synthetic blanks vs corridor map {technique_name:<7}{on:>5} / {len(frames):<6} abstained; "
              f"contrast gate off, blank 0/128/255: {', '.join(v.abstention.split(' (')[0] or 'a vote' for v in off)}")


if __name__ == "__main__":
    main()
