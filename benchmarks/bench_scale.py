"""City-scale maps (issue 26): per technique, on synthetic maps of 1,000 / 10,000 (/ 100,000) references.

A synthetic map of N references is a folder of images: the real references of a data set first (ids
0..n-1: Corridor's 111 from bags/corridor, or the 1,000 Nordland summer frames), then jittered copies of
them (a random shift of up to 6 %, rotation of up to 3 degrees, scale 0.95-1.05, gain 0.85-1.15,
offset +-10 grey levels, Gaussian noise of 2 levels; seeded) up to N. A copy is the place of its original, so a
real query (Corridor's 111 queries, the 1,000 Nordland winter frames) is right when its top-1's place is
among its correct ones. Every figure comes from a fresh process running the technique node's path
(`reference.open_reference`, `cache.fit_cached` with the map's identity):
- build: a fresh map (empty cache folder): seconds, peak RSS (ru_maxrss) and bytes a reference;
- start: the same map from the cache: seconds, RSS after the start (anonymous, file-backed), then
  describe + match ms a query (`vote`, top 20, median over --timed queries) and top-1 over the real queries.
HOG runs with its full descriptor (dims 0) and the compact one (dims 256), SAD as it is, CoHOG with
candidate pre-selection (--cohog-candidates; 0 too with --cohog-exhaustive). --baseline adds the bundled
Corridor map (111 references) run by HEAD's code (`git show HEAD:...` into a temporary folder) beside
this tree's, in the same run: the ratio of their query times ("nothing slower than today").

    python benchmarks/bench_scale.py [--sizes 1000,10000] [--with-100k] [--datasets corridor,nordland]
        [--techniques hog,sad,cohog] [--timed 50] [--baseline] [--keep]
    python benchmarks/bench_scale.py --sequence   # HOG + SAD with the hmm on Nordland, full vs compact HOG
    python benchmarks/bench_scale.py --sweep      # the compact descriptor's dims, whitening and storage
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
NORDLAND = REPO.parent / "shared" / "data" / "nordland"
WORK = REPO / "out" / "bench-scale"  # ignored by git: the synthetic maps and their caches


def real_frames(dataset: str) -> tuple[list, list, list[set[int]]]:
    """(references, queries, correct reference ids per query) of a data set."""
    import cv2

    if dataset == "corridor":
        from vpr_msgs_py.dataset_bags import read_query_frames
        from vpr_technique_nodes.reference import load_reference
        from vpr_voter.evaluation.inputs import read_bag

        bag = REPO / "bags" / "corridor"
        frames, truth = read_query_frames(bag), read_bag(bag).truth
        return load_reference(bag).images, [f.image for f in frames], [set(truth[f.stamp_ns]) for f in frames]
    from vpr_msgs_py.numeric_pickle import load_npy

    rows = load_npy(NORDLAND / "ground_truth_new.npy")
    read = lambda kind: [cv2.imread(str(NORDLAND / kind / f"{i}.jpg")) for i in range(len(rows))]  # noqa: E731
    return read("ref"), read("query"), [set(int(x) for x in np.atleast_1d(rows[i][1])) for i in range(len(rows))]


def jitter(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    import cv2

    h, w = image.shape[:2]
    matrix = cv2.getRotationMatrix2D((w / 2, h / 2), rng.uniform(-3, 3), rng.uniform(0.95, 1.05))
    matrix[:, 2] += rng.uniform(-0.06, 0.06, 2) * (w, h)
    out = cv2.warpAffine(image, matrix, (w, h), borderMode=cv2.BORDER_REFLECT)
    out = out.astype(np.float32) * rng.uniform(0.85, 1.15) + rng.uniform(-10, 10) + rng.normal(0, 2, out.shape)
    return np.clip(out, 0, 255).astype(np.uint8)


def synthetic_map(dataset: str, size: int, refs: list) -> tuple[Path, np.ndarray]:
    """The folder of a map of `size` references (made once, kept under out/bench-scale) and each one's place."""
    import cv2

    folder, places = WORK / f"{dataset}-{size}", WORK / f"{dataset}-{size}.places.npy"
    if places.is_file() and folder.is_dir() and len(list(folder.iterdir())) == size:
        return folder, np.load(places)
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    rng = np.random.default_rng(size)
    origin = np.concatenate([np.arange(min(size, len(refs))), rng.integers(0, len(refs), max(size - len(refs), 0))])
    for i, place in enumerate(origin):
        image = refs[place] if i < len(refs) else jitter(refs[place], rng)
        cv2.imwrite(str(folder / f"{i}.png"), image)
    np.save(places, origin)
    return folder, origin


def rss() -> dict[str, float]:
    """This process's resident memory (MB): anonymous and file-backed (the mapped cache), from /proc."""
    fields = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("RssAnon", "RssFile"):
            fields[key] = int(value.split()[0]) / 1024
    return fields


def worker(args: argparse.Namespace) -> None:
    """One process: build (or start from the cache) a technique's map, then time and score the queries."""
    import inspect

    from vpr_technique_nodes import cache, registry, reference
    from vpr_technique_nodes.technique import Query

    params = json.loads(args.params)
    started = time.perf_counter()
    technique = registry.create(args.technique, **params)
    if hasattr(reference, "open_reference"):
        refs = reference.open_reference(args.map)
        options = {"identity": refs.identity}
    else:  # HEAD's code: every image decoded and hashed
        refs, options = reference.load_reference(args.map), {}
    assert "identity" not in options or "identity" in inspect.signature(cache.fit_cached).parameters
    cached = cache.fit_cached(technique, refs.images, args.cache, **options)
    seconds = time.perf_counter() - started
    scales = getattr(technique, "scales", None)
    stored = technique.references.nbytes + (scales.nbytes if scales is not None else 0)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out = {"cached": cached, "seconds": seconds, "peak_rss_mb": peak,
           "bytes_per_reference": stored / technique.reference_count, **rss()}
    if args.mode == "start":
        _, queries, truth = real_frames(args.dataset)
        places = np.load(args.places)
        step = max(1, args.score_step)
        chosen = list(range(0, len(queries), step))
        times = []
        for i in chosen[: args.timed]:
            begin = time.perf_counter()
            technique.vote(Query(queries[i]), 20)
            times.append(time.perf_counter() - begin)
        ballots = technique.votes([Query(queries[i]) for i in chosen], 1)
        top1 = [len(b.ids) > 0 and int(places[b.ids[0]]) in truth[i] for b, i in zip(ballots, chosen)]
        out.update(query_ms=float(np.median(times) * 1e3), top1=float(np.mean(top1)), scored=len(chosen),
                   rss_after_queries=rss())
    print("RESULT " + json.dumps(out))


def run(mode: str, technique: str, params: dict, folder: Path, places: Path, cache_dir: Path, dataset: str,
        args: argparse.Namespace, pythonpath: str | None = None) -> dict:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    command = [sys.executable, __file__, "--worker", mode, "--technique", technique, "--params", json.dumps(params),
               "--map", str(folder), "--places", str(places), "--cache", str(cache_dir), "--dataset", dataset,
               "--timed", str(args.timed), "--score-step", str(args.score_step if technique == "cohog" else 1)]
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=REPO)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    if done.returncode or not lines:
        raise SystemExit(f"{mode} {technique} {params} failed:\n{done.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def configurations(args: argparse.Namespace) -> list[tuple[str, str, dict]]:
    out = []
    if "hog" in args.techniques:
        out += [("hog full", "hog", {"dims": 0}), ("hog dims 256", "hog", {"dims": 256})]
    if "sad" in args.techniques:
        out += [("sad", "sad", {})]
    if "cohog" in args.techniques:
        out += [(f"cohog candidates {m}", "cohog", {"candidates": m}) for m in args.cohog_candidates]
        out += [("cohog exhaustive", "cohog", {"candidates": 0})] if args.cohog_exhaustive else []
    only = [label.strip() for label in args.only.split(",") if label.strip()]
    return [c for c in out if c[0] in only] if only else out


def row(label: str, size: int, build: dict, start: dict) -> str:
    return (f"{label:>22} {size:>7} | {start['query_ms']:8.1f} {start['top1']:6.3f} "
            f"{build['bytes_per_reference']:9.0f} | "
            f"{build['seconds']:8.1f} {build['peak_rss_mb']:8.0f} | {start['seconds']:7.2f} {start['RssAnon']:7.0f} "
            f"{start['rss_after_queries']['RssFile']:7.0f}")


HEADER = (f"{'technique':>22} {'refs':>7} | {'ms/query':>8} {'top-1':>6} {'B/ref':>9} | "
          f"{'build s':>8} {'peak MB':>8} | "
          f"{'start s':>7} {'anon MB':>7} {'file MB':>7}")


def baseline(args: argparse.Namespace) -> None:
    """The bundled Corridor map (111 references) by HEAD's code and by this tree's, in the same run."""
    head = Path(tempfile.mkdtemp(prefix="bench-scale-head-"))
    package = "src/vpr_technique_nodes/vpr_technique_nodes"
    names = subprocess.run(["git", "ls-tree", "--name-only", "HEAD", f"{package}/"], capture_output=True, text=True,
                           cwd=REPO, check=True).stdout.split()
    (head / "vpr_technique_nodes").mkdir()
    for name in names:
        text = subprocess.run(["git", "show", f"HEAD:{name}"], capture_output=True, cwd=REPO, check=True).stdout
        (head / "vpr_technique_nodes" / Path(name).name).write_bytes(text)
    folder, places = WORK / "corridor-111", WORK / "corridor-111.places.npy"
    synthetic_map("corridor", 111, real_frames("corridor")[0])
    print(f"\nBundled Corridor (111 references): HEAD's code vs this tree's, same run, {args.timed} timed queries")
    print(HEADER)
    for label, technique, params in [("hog", "hog", {}), ("sad", "sad", {}), ("cohog", "cohog", {})]:
        figures = {}
        for tree, path in (("HEAD", str(head)), ("this tree", None)):
            cache_dir = WORK / f"cache-baseline-{technique}-{tree.replace(' ', '')}"
            shutil.rmtree(cache_dir, ignore_errors=True)
            build = run("build", technique, params, folder, places, cache_dir, "corridor", args, path)
            start = run("start", technique, params, folder, places, cache_dir, "corridor", args, path)
            figures[tree] = start["query_ms"]
            print(row(f"{label} ({tree})", 111, build, start))
        print(f"{'':>22} ratio this tree / HEAD, ms a query: {figures['this tree'] / figures['HEAD']:.2f}")
    shutil.rmtree(head)


def sequence_check() -> None:
    """HOG + SAD with the hmm on the 1,000 Nordland frames: HOG's full descriptor vs its compact one (dims 256,
    the basis learnt from the 1,000 references), as the evaluator's cores decide them (vote_batch, then
    sequence_batch), beside each technique alone."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_sequence import top_ballots

    from vpr_technique_nodes import registry
    from vpr_voter.evaluation.metrics import correct_matches
    from vpr_voter.stages.sequence import SequenceSettings, sequence_batch
    from vpr_voter.voting.vote import vote_batch

    refs, queries, truth = real_frames("nordland")
    sad = registry.create("sad")
    sad.fit(refs)
    matrices = {"sad": sad.similarity_matrix(queries)}
    for label, dims in (("hog full", 0), ("hog dims 256", 256)):
        hog = registry.create("hog", dims=dims)
        hog.fit(refs)
        matrices[label] = hog.similarity_matrix(queries)
    print("\nNordland, 1,000 frames: top-1 (HOG + SAD: plurality and borda, then the hmm)")
    for label in ("hog full", "hog dims 256"):
        alone = correct_matches(matrices[label].argmax(axis=1), truth).mean()
        ids, scores = top_ballots([matrices[label], matrices["sad"]])
        cells = [f"{label:>13}: alone {alone:.3f}"]
        for rule in ("plurality", "borda"):
            fused = vote_batch(rule, ids, scores)
            stage = sequence_batch(SequenceSettings("hmm"), fused.ranking, fused.scores, places=len(refs))
            cells.append(f"{rule} {correct_matches(fused.winners, truth).mean():.3f} + hmm "
                         f"{correct_matches(stage.winners, truth).mean():.3f}")
        print(", ".join(cells))


def sweep() -> None:
    """The choice of the compact descriptor: HOG top-1 on the real maps (Corridor's 111 references, the 1,000
    Nordland ones; the basis learnt from the map itself) at dims 64-512, without whitening (floor 1) and with
    it (WHITEN_FLOOR), the projected references as float32, float16 and int8 rows, beside the full descriptor."""
    from vpr_technique_nodes import compact, registry

    def top1(similarity: np.ndarray, truth: list[set[int]]) -> float:
        return float(np.mean([int(np.argmax(r)) in t for r, t in zip(similarity, truth)]))

    floor = compact.WHITEN_FLOOR
    for dataset in ("corridor", "nordland"):
        refs, queries, truth = real_frames(dataset)
        hog = registry.create("hog", dims=0)
        r, q = hog.describe(refs), hog.describe(queries)
        print(f"\n{dataset}: HOG full descriptor top-1 {top1(q @ r.T, truth):.3f}")
        for dims in (64, 128, 256, 512):
            for whiten in (1.0, floor):
                compact.WHITEN_FLOOR = whiten
                p = compact.fit_projection(r, dims)
                y, qy = p.project(r), p.project(q)
                rows, scales = compact.encode(y)
                print(f"  dims {dims:>3} ({p.dims:>3} kept), floor {whiten:g}: float32 {top1(qy @ y.T, truth):.3f}, "
                      f"float16 {top1(qy @ y.astype(np.float16).astype(np.float32).T, truth):.3f}, "
                      f"int8 {top1(compact.similarity(qy, rows, scales), truth):.3f}")
        compact.WHITEN_FLOOR = floor
    rng = np.random.default_rng(0)
    y = rng.normal(size=(100_000, 256)).astype(np.float32)
    query = y[:1]
    half, (rows, scales) = y.astype(np.float16), compact.encode(y)
    for label, match in (("float16 (numpy cast)", lambda: query @ half.T.astype(np.float32)),
                         ("int8 (compact.similarity)", lambda: compact.similarity(query, rows, scales))):
        match()
        begin = time.perf_counter()
        for _ in range(20):
            match()
        print(f"match of one query against 100,000 x 256 {label}: {(time.perf_counter() - begin) / 20 * 1e3:.1f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000")
    parser.add_argument("--with-100k", action="store_true", help="also 100,000 references (long: hours of describing)")
    parser.add_argument("--datasets", default="corridor,nordland")
    parser.add_argument("--techniques", default="hog,sad,cohog")
    parser.add_argument("--cohog-candidates", default="50", help="comma-separated M (default 50)")
    parser.add_argument("--cohog-exhaustive", action="store_true", help="also CoHOG over every reference (slow)")
    parser.add_argument("--only", default="", help="run only these configurations, e.g. 'hog dims 256' (the full "
                        "HOG descriptor of 100,000 references needs 14 GB)")
    parser.add_argument("--timed", type=int, default=50, help="queries timed (default 50)")
    parser.add_argument("--score-step", type=int, default=5, help="CoHOG scores every N-th query (default 5)")
    parser.add_argument("--baseline", action="store_true", help="also HEAD's code vs this tree's on the bundled map")
    parser.add_argument("--sequence", action="store_true",
                        help="only HOG + SAD with the hmm on Nordland, full vs compact HOG")
    parser.add_argument("--sweep", action="store_true",
                        help="only the compact descriptor's dims, whitening and storage sweep")
    parser.add_argument("--keep", action="store_true", help="keep the caches (the synthetic maps are always kept)")
    parser.add_argument("--worker", choices=("build", "start"), help=argparse.SUPPRESS)
    for hidden in ("--technique", "--params", "--map", "--places", "--cache", "--dataset"):
        parser.add_argument(hidden, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        args.mode = args.worker
        return worker(args)
    if args.sequence:
        return sequence_check()
    if args.sweep:
        return sweep()
    args.techniques = args.techniques.split(",")
    args.cohog_candidates = [int(m) for m in args.cohog_candidates.split(",") if m]
    sizes = [int(s) for s in args.sizes.split(",")] + ([100_000] if args.with_100k else [])
    print(f"ms/query: describe + match (vote, top 20), median of {args.timed}; top-1 over the real queries "
          f"(CoHOG every {args.score_step}th); B/ref: the map's bytes a reference; build: fresh, peak RSS; start: from "
          "the cache, RSS after it (anonymous) and after the queries (file-backed: the mapped cache)")
    for dataset in args.datasets.split(","):
        refs = real_frames(dataset)[0]
        print(f"\n{dataset}: {len(refs)} real references, jittered copies up to each size\n{HEADER}")
        for size in sizes:
            folder, _ = synthetic_map(dataset, size, refs)
            places = WORK / f"{dataset}-{size}.places.npy"
            for label, technique, params in configurations(args):
                cache_dir = WORK / f"cache-{dataset}-{size}-{label.replace(' ', '-')}"
                shutil.rmtree(cache_dir, ignore_errors=True)
                build = run("build", technique, params, folder, places, cache_dir, dataset, args)
                start = run("start", technique, params, folder, places, cache_dir, dataset, args)
                print(row(label, size, build, start), flush=True)
                if not args.keep:
                    shutil.rmtree(cache_dir, ignore_errors=True)
    if args.baseline:
        baseline(args)


if __name__ == "__main__":
    main()
