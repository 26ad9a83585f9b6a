"""Per technique: encode time per 160x120 image; match time per query (its top-20 ballot: the
similarities and their top K) against 111, 1,000 and 10,000 references; descriptor bytes per
reference; beside them the time numpy takes to read the stored descriptor matrix once (two ways: a
sum of every value, and `refs.max()`, numpy's fastest one-pass read here), and a per-reference
Python loop like VPR-Bench's. One process, this machine; BLAS and OpenCV use their default threads.

Reference maps beyond Corridor's 111 are the real descriptors tiled with noise (matching cost does
not depend on the values). The CNN techniques run with random full-size weights: timings only.

    python benchmarks/bench_techniques.py [--techniques hog,sad,cohog,alexnet,netvlad] [--sizes 111,1000,10000]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from vpr_technique_nodes import registry

CORRIDOR = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "vpr-bench" / "corridor"


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def random_weights(name: str, folder: Path) -> str:
    import torch

    from vpr_technique_nodes import cnn

    if name == "alexnet":
        state = {f"features.{k}": v for k, v in cnn.alexnet_conv3().state_dict().items()}
    else:
        encoder, dim = cnn.vgg16_conv5()
        state = {**{f"encoder.{k}": v for k, v in encoder.state_dict().items()},
                 **{f"pool.{k}": v for k, v in cnn.netvlad_layer(dim, 64).state_dict().items()}}
    path = folder / f"{name}.pt"
    torch.save(state, path)
    return str(path)


def python_loop(query: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """VPR-Bench style: one cosine similarity per reference in a Python loop."""
    out = np.empty(len(refs), np.float32)
    qn = np.linalg.norm(query)
    for i in range(len(refs)):
        out[i] = np.dot(query, refs[i]) / (qn * np.linalg.norm(refs[i]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--techniques", default="hog,sad,cohog,alexnet,netvlad")
    parser.add_argument("--sizes", default="111,1000,10000")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    images = [cv2.imread(str(p)) for p in sorted((CORRIDOR / "ref").glob("*.jpg"))]
    query = cv2.imread(str(sorted((CORRIDOR / "query").glob("*.jpg"))[0]))
    rng = np.random.default_rng(0)
    print(f"{'technique':<9} {'encode ms':>9} {'bytes/ref':>10} {'refs':>6} {'match ms':>10} {'sum ms':>9} {'max ms':>9} "
          f"{'m/sum':>9} {'m/max':>9} {'py loop ms':>10} {'match us/ref':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.techniques.split(","):
            extra = {"weights": random_weights(name, Path(tmp))} if name in ("alexnet", "netvlad") else {}
            technique = registry.create(name, **extra)
            encode = best_of(lambda: technique.describe([query]), 3 if name in ("alexnet", "netvlad") else 5)
            if name == "cohog":
                encode += best_of(lambda: technique.goodness(query), 5)  # a query's region selection is part of it
            technique.fit(images)
            real = technique.references
            bytes_per_ref = real.shape[1] * 4
            for n in sizes:
                if name == "cohog" and n > 1000:
                    print(f"{name:<9} {'':>9} {'':>10} {n:>6} {'(skipped: same cost per reference as at 1,000)':>47}")
                    continue
                tiles = -(-n // len(real))
                refs = np.tile(real, (tiles, 1))[:n]
                refs += rng.normal(0, 1e-3, refs.shape).astype(np.float32)
                technique.references = np.ascontiguousarray(refs)
                q = technique.describe([query])
                if name == "cohog":
                    good = technique.goodness(query)
                    match = best_of(lambda: technique.match(q[0], good), 2)
                else:
                    match = best_of(lambda: technique.nearest(q[0], 20), 5)  # a query's ballot: match + top-20
                read_sum = best_of(lambda: np.add.reduce(refs, axis=None), 5)  # every value once: a sum
                read_max = best_of(lambda: refs.max(), 5)  # numpy's fastest single pass here
                loop = best_of(lambda: python_loop(q[0], refs), 1) if name not in ("cohog", "sad") else float("nan")
                print(f"{name:<9} {encode * 1e3:9.2f} {bytes_per_ref:10d} {n:6d} {match * 1e3:10.2f} {read_sum * 1e3:9.2f} "
                      f"{read_max * 1e3:9.2f} {match / read_sum:9.2f} {match / read_max:9.2f} {loop * 1e3:10.1f} {match / n * 1e6:12.2f}")
                del refs


if __name__ == "__main__":
    main()
