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
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vpr_voter.evaluation.ballots import EvaluationError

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
    from vpr_msgs_py.parameters import Floats, Ints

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
    from vpr_technique_nodes import registry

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
    from vpr_technique_nodes import registry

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
    from vpr_technique_nodes import registry
    from vpr_technique_nodes.technique import TechniqueError

    try:
        return registry.create(name, **params)
    except (TechniqueError, ValueError, OSError) as error:
        raise EvaluationError(f"cannot run {name} in-process: {error}") from error


def fit_map(technique, images: Sequence[np.ndarray], cache_dir: str | Path | None = None) -> bool:
    """Fit `technique`'s reference map from the descriptor cache, or describe it in chunks and cache
    it (`vpr_technique_nodes.cache.fit_cached`: the file the technique node reads); True when it came from the cache."""
    from vpr_technique_nodes.cache import fit_cached
    from vpr_technique_nodes.technique import TechniqueError

    if len(images) == 0:
        raise EvaluationError(f"{technique.name}: the reference set is empty")
    try:
        return fit_cached(technique, images, cache_dir, warn=lambda text: print(f"warning: {text}", file=sys.stderr))
    except (TechniqueError, ValueError) as error:
        raise EvaluationError(f"{technique.name}: cannot describe the reference images: {error}") from error


def rank_queries(technique, images: Sequence[np.ndarray], stamps: Sequence[int], k: int,
                 progress: bool = True, leave: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(Q, k) top ids (-1 padded) and scores of every query image against the fitted map."""
    from tqdm import tqdm

    from vpr_technique_nodes.technique import Query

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
