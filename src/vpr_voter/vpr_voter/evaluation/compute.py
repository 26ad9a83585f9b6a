"""Techniques run in-process on a bag's query images: the top-K ballots their nodes would publish,
without a ROS graph. `vpr-ballots` (into a ballots bag) and `vpr-evaluate BAG --techniques` share it.

- A technique is built by the registry with the published defaults, overridden by `--param
  technique.name=value` (typed like the default: true/false, integers, numbers, text).
- Its reference map comes from the descriptor cache (`vpr_technique_nodes.cache`: the same files
  the technique node reads), described in chunks when it is not there, so that a large map never
  exists twice in memory.
- Queries: a technique that ranks by the default dot product (hog, the CNNs) describes a batch of
  queries at once and keeps each query's top K of the batch's similarities, so no similarity matrix
  of all queries is ever held; one with its own search (sad's L1 search, cohog's region matching)
  ranks each query as its node does. Either way only the top K of each query is kept.
- Progress: one bar per technique, in queries per second.
`compute_ballots` gives the ballots of a read bag's queries (`inputs.BagInput`) as a `ballots.BallotTable`.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from tqdm import tqdm

from vpr_msgs_py.bags import BagError
from vpr_msgs_py.dataset import QUERY_COMPRESSED_TOPIC, QUERY_TOPIC
from vpr_msgs_py.images import ImageError
from vpr_msgs_py.parameters import Floats, Ints
from vpr_technique_nodes import registry
from vpr_technique_nodes.cache import fit_cached
from vpr_technique_nodes.reference import load_reference
from vpr_technique_nodes.technique import Query, TechniqueError
from vpr_voter.evaluation.ballots import BallotTable, DamagedImage, labelled_truth
from vpr_voter.evaluation.errors import EvaluationError
from vpr_voter.evaluation.inputs import BagInput

QUERY_BATCH = 64  # queries described and compared at once by the dot-product techniques


@dataclass(frozen=True, eq=False)
class TechniqueBallots:
    """One technique's top-K ballots of Q queries: ids (Q, K) int64, -1 padded, scores (Q, K), and
    the mean compute time per query (s, description and search)."""

    ids: np.ndarray
    scores: np.ndarray
    seconds_per_query: float
    from_cache: bool


def _typed(technique: str, name: str, text: str, default: Any) -> Any:
    """`text` as the type of the parameter's default (a list: comma-separated items, e.g. 224,224);
    EvaluationError naming the expected form."""
    try:
        if isinstance(default, (tuple, list)):
            item = int if isinstance(default, Ints) else float if isinstance(default, Floats) else str
            return [item(x.strip()) for x in text.strip().strip("[]").split(",") if x.strip()]
        if isinstance(default, bool):
            lowered = text.strip().lower()
            if lowered not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return lowered in ("true", "1", "yes")
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
    except ValueError:
        kind = ("a list of integers, e.g. 224,224" if isinstance(default, Ints) else
                "a list of numbers, e.g. 0.5,0.5,0.5" if isinstance(default, Floats) else
                "true or false" if isinstance(default, bool) else f"a{'n integer' if isinstance(default, int) else ' number'}")
        raise EvaluationError(f"--param {technique}.{name}={text}: {name} takes {kind} (default {default!r})") from None
    return text


def parse_params(items: Sequence[str], techniques: Sequence[str]) -> dict[str, dict[str, Any]]:
    """`technique.name=value` items -> {technique: {name: value}}, each checked against the registry:
    the technique must be one of `techniques`, the name one of its parameters."""
    params: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        technique, dot, name = key.strip().partition(".")
        if not sep or not dot or not technique or not name:
            raise EvaluationError(f"--param {item!r}: write it as technique.name=value, e.g. alexnet.weights=alexnet.pt")
        if technique not in techniques:
            raise EvaluationError(f"--param {item!r}: {technique} is not among the techniques run "
                                  f"({', '.join(techniques) or 'none'}); add it to --techniques")
        defaults = registry.TECHNIQUES[technique][1] if technique in registry.TECHNIQUES else {}
        if name not in defaults:
            raise EvaluationError(f"--param {item!r}: {technique} has no parameter {name!r}; its parameters: "
                                  f"{', '.join(defaults) or 'none'}")
        params.setdefault(technique, {})[name] = _typed(technique, name, value, defaults[name])
    return params


def check_techniques(techniques: Sequence[str]) -> None:
    """Every name must be a registered image technique (precomputed replays recorded results)."""
    if not techniques:
        raise EvaluationError(f"name the techniques to run with --techniques, e.g. hog,sad (valid: "
                              f"{', '.join(t for t in registry.TECHNIQUES if t != 'precomputed')})")
    unknown = [t for t in techniques if t not in registry.TECHNIQUES]
    if unknown:
        raise EvaluationError(f"unknown technique(s) {unknown}; valid techniques: "
                              f"{', '.join(t for t in registry.TECHNIQUES if t != 'precomputed')}")
    if "precomputed" in techniques:
        raise EvaluationError("precomputed replays recorded results, it does not run on images: import its matrices "
                              "with vpr-import ballots and evaluate that ballots bag")
    repeated = sorted({t for t in techniques if list(techniques).count(t) > 1})
    if repeated:
        raise EvaluationError(f"--techniques names {', '.join(repeated)} more than once")


def create(name: str, params: dict[str, Any]):
    """The technique `name` with `params`; EvaluationError when it cannot start (e.g. missing weights)."""
    try:
        return registry.create(name, **params)
    except (TechniqueError, ValueError, OSError) as error:
        raise EvaluationError(f"cannot run {name} in-process: {error}") from error


def fit_map(technique, images: Sequence[np.ndarray], cache_dir: str | Path | None = None) -> bool:
    """Fit `technique`'s reference map from the descriptor cache, or describe it in chunks and cache
    it (`vpr_technique_nodes.cache.fit_cached`: the file the technique node reads); True when it came from the cache."""
    if len(images) == 0:
        raise EvaluationError(f"{technique.name}: the reference set is empty")
    try:
        return fit_cached(technique, images, cache_dir, warn=lambda text: print(f"warning: {text}", file=sys.stderr))
    except (TechniqueError, ValueError) as error:
        raise EvaluationError(f"{technique.name}: cannot describe the reference images: {error}") from error


def rank_queries(technique, images: Sequence[np.ndarray], stamps: Sequence[int], k: int,
                 progress: bool = True, leave: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(Q, k) top ids (-1 padded) and scores of every query image against the fitted map."""
    ids = np.full((len(images), k), -1, np.int64)
    scores = np.zeros((len(images), k))
    step = QUERY_BATCH if technique.batched else 1
    with tqdm(total=len(images), desc=technique.name, unit="query", disable=not progress, leave=leave) as bar:
        for start in range(0, len(images), step):  # `votes`: the node's ballots, featureless frames abstaining
            chunk = [Query(image, int(stamps[start + i])) for i, image in enumerate(images[start : start + step])]
            for f, ranking in enumerate(technique.votes(chunk, k), start):
                ids[f, : len(ranking.ids)] = ranking.ids
                scores[f, : len(ranking.ids)] = ranking.scores
            bar.update(len(chunk))
    return ids, scores


def run_technique(name: str, params: dict[str, Any], references: Sequence[np.ndarray], images: Sequence[np.ndarray],
                  stamps: Sequence[int], k: int, progress: bool = True, cache_dir: str | Path | None = None,
                  leave: bool = False) -> TechniqueBallots:
    """One technique's top-k ballots of every query: built, its map fitted (cache), the queries ranked."""
    technique = create(name, params)
    from_cache = fit_map(technique, references, cache_dir)
    started = time.perf_counter()
    ids, scores = rank_queries(technique, images, stamps, k, progress, leave)
    return TechniqueBallots(ids, scores, (time.perf_counter() - started) / max(len(images), 1), from_cache)


def run_techniques(names: Sequence[str], params: dict[str, dict[str, Any]], references: Sequence[np.ndarray],
                   images: Sequence[np.ndarray], stamps: Sequence[int], k: int, progress: bool = True,
                   cache_dir: str | Path | None = None, leave: bool = False) -> list[TechniqueBallots]:
    """`run_technique` for each name, in order (each technique is released before the next starts)."""
    check_techniques(list(names))
    return [run_technique(n, params.get(n, {}), references, images, stamps, k, progress, cache_dir, leave) for n in names]


def reference_images(source: BagInput | Path) -> tuple[str, list[np.ndarray], list[DamagedImage]]:
    """The reference set's name, its images by reference id, and those of them whose JPEG is broken, of a
    read map or dataset bag, or of an image folder (`vpr_technique_nodes.reference.load_reference`)."""
    path = source.path if isinstance(source, BagInput) else source
    try:
        if isinstance(source, BagInput):  # read here rather than by load_reference, which does not name damaged images
            found = source.reference_map()
            return (found.reference_set, found.images,
                    [DamagedImage(path, "reference", i, None, p) for i, p in found.damaged.items()])
        refs = load_reference(source)
        return refs.name, refs.images, []
    except BagError as error:
        raise EvaluationError(f"cannot load the reference set from {path}: {error}") from error
    except TechniqueError as error:
        raise EvaluationError(str(error)) from error


def compute_ballots(bag: BagInput, techniques: list[str], k_max: int, progress: bool = True, strict: bool = True,
                    reference: BagInput | Path | None = None, params: dict[str, dict] | None = None,
                    cache_dir: str | Path | None = None, timings: dict[str, float] | None = None,
                    depth: int = 0) -> BallotTable:
    """Run image techniques in-process on a dataset or query bag (its queries against its own map, or
    against `reference`, a map bag or an image folder), top max(`k_max`, `depth`) kept; `k_max` beyond the
    reference count is refused when `strict`, else lowered to it (`depth`, ids kept for recall@N, is
    lowered to it). `params`: {technique: {parameter: value}}; `cache_dir`: the descriptor cache (None:
    the default, "": none); `timings`, when given, receives each technique's mean compute time per query
    (s). Damaged JPEGs (see `ballots.DamagedImage`) are used as they decode and listed in the table's
    `damaged_images`."""
    if not bag.has_images:
        raise EvaluationError(f"{bag.path} has neither ballots nor query images")
    if reference is None and not bag.has_map:
        raise EvaluationError(f"{bag.path} holds queries but no map: name the map bag with --map MAP_BAG")
    refs_name, refs_images, damaged = reference_images(reference or bag)
    try:
        queries = bag.query_frames()
    except (BagError, ImageError) as error:
        raise EvaluationError(str(error)) from error
    damaged += [DamagedImage(bag.path, "query", i, f.stamp_ns, f.damage) for i, f in enumerate(queries) if f.damage]
    if k_max > len(refs_images) and strict:
        raise EvaluationError(f"--top-k {k_max} is beyond the reference set of {bag.path}: it has {len(refs_images)} "
                              f"references; choose K from 1 to {len(refs_images)}")
    if not queries:
        raise EvaluationError(f"{bag.path} has no query images on {QUERY_TOPIC} or {QUERY_COMPRESSED_TOPIC}")
    stamps = np.array([f.stamp_ns for f in queries], np.int64)
    k = min(max(k_max, depth), len(refs_images))
    computed = run_techniques(techniques, params or {}, refs_images, [f.image for f in queries], stamps, k, progress,
                              cache_dir)
    if timings is not None:
        timings.update({name: c.seconds_per_query for name, c in zip(techniques, computed)})
    ids = np.stack([c.ids for c in computed], axis=1)
    scores = np.stack([c.scores for c in computed], axis=1)
    truth, labelled, warnings = labelled_truth(bag.truth, stamps)
    return BallotTable(techniques, stamps, ids, scores, refs_name, len(refs_images), truth, warnings, damaged, labelled)
