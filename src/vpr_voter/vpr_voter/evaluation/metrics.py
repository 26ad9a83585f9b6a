"""Metrics of place matches against ground truth: accuracy, PR curves, Extended Precision, Recall@N,
McNemar's test.

A query's decision is correct when the matched reference id is one of the query's correct ids. An
off-map query (an empty ground truth: no reference is correct) is a negative: an answer to it is a
false positive in precision; recall and accuracy count correct answers over the on-map queries.
McNemar's test reports the paper's Z; whether a difference is significant is decided by the exact
binomial test when the discordant count Nsf + Nfs is below `EXACT_BELOW` (there the normal
approximation behind Z fails: 5 vs 0 gives Z = 2.24, yet p = 0.0625), by Z from there on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

ALPHAS = {"90%": 0.10, "95%": 0.05, "99%": 0.01}  # two-sided error rate of each level
Z_LEVELS = {level: NormalDist().inv_cdf(1 - alpha / 2) for level, alpha in ALPHAS.items()}  # |z| beyond it: significant
EXACT_BELOW = 25  # discordant pairs below which the exact binomial test decides (the usual rule)
EXACT, Z_TEST = "exact", "z"  # McNemar.test: which test decided the marks
RECALL_NS = tuple(range(1, 26))  # the N of recall@N the report gives (where the rankings are that deep)


def correct_matches(winners: np.ndarray, truth: list[set[int]]) -> np.ndarray:
    """(Q,) bool: winners[q] is among truth[q] (a winner of -1, no decision, is never correct)."""
    return np.array([int(w) in t for w, t in zip(winners, truth)], dtype=bool)


@dataclass(frozen=True)
class PrCurve:
    """Precision and recall when accepting the decisions with confidence >= each threshold."""

    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    auc: float  # area under the step curve: sum of (recall_i - recall_{i-1}) * precision_i
    recall_at_full_precision: float


def pr_curve(confidence: np.ndarray, correct: np.ndarray, positives: int | None = None) -> PrCurve:
    """The PR curve of decisions ranked by confidence; frames with equal confidence are accepted together.

    Recall counts correct accepted decisions over `positives` (default: all queries)."""
    confidence = np.asarray(confidence, dtype=np.float64)
    correct = np.asarray(correct, dtype=bool)
    positives = len(correct) if positives is None else positives
    if len(correct) == 0 or positives == 0:
        return PrCurve(np.zeros(0), np.zeros(0), np.zeros(0), 0.0, 0.0)
    order = np.argsort(-confidence, kind="stable")
    conf, hits = confidence[order], correct[order]
    last_of_group = np.r_[conf[1:] != conf[:-1], True]
    tp = np.cumsum(hits)[last_of_group]
    accepted = (np.arange(len(conf)) + 1)[last_of_group]
    precision = tp / accepted
    recall = tp / positives
    auc = float(np.sum(np.diff(np.r_[0.0, recall]) * precision))
    full = recall[precision >= 1.0]
    return PrCurve(conf[last_of_group], precision, recall, auc, float(full.max()) if len(full) else 0.0)


def extended_precision(curve: PrCurve) -> float:
    """Extended Precision (Ferrarini et al., "Exploring Performance Bounds of Visual Place Recognition Using
    Extended Precision", RA-L 2020): EP = (P_R0 + R_P100) / 2, with P_R0 the precision at the curve's lowest
    recall (of the most confident decisions, accepted alone) and R_P100 the highest recall at 100% precision
    (0 when no threshold reaches it). In [0, 1]; 0 for an empty curve."""
    if not len(curve.precision):
        return 0.0
    return float((curve.precision[0] + curve.recall_at_full_precision) / 2)


def threshold_at_precision(confidence: np.ndarray, correct: np.ndarray, precision: float,
                           positives: int | None = None) -> tuple[float | None, float]:
    """(threshold, recall) of the confidence threshold (decisions with confidence >= it are accepted) of
    the largest recall (correct accepted / `positives`, default all queries) among those whose accepted
    decisions have at least `precision`, the highest such threshold; (None, 0.0) when none has."""
    curve = pr_curve(confidence, correct, positives)
    ok = np.flatnonzero(curve.precision >= precision - 1e-12)
    if not len(ok):
        return None, 0.0
    best = ok[np.argmax(curve.recall[ok])]  # thresholds descend: the first of the largest recall is the highest
    return float(curve.thresholds[best]), float(curve.recall[best])


def answered(winners: np.ndarray, confidence: np.ndarray, threshold: float | None = 0.0) -> np.ndarray:
    """(Q,) bool: the decision is published: a winner with confidence > 0 and >= `threshold` (None, as
    from `threshold_at_precision` when no threshold reaches the precision: nothing is published)."""
    winners, confidence = np.asarray(winners), np.asarray(confidence, dtype=np.float64)
    published = (winners >= 0) & (confidence > 0)
    return published & (confidence >= threshold) if threshold is not None else np.zeros(len(winners), bool)


def recall_at_n(rankings: np.ndarray, truth: list[set[int]], ns: tuple[int, ...] = RECALL_NS) -> dict[int, float]:
    """Recall@N: the share of queries with a correct id among the first N of their ranking ((Q, C) ids, -1
    padded: a rule's fused ranking, or a technique's ballot)."""
    first = np.array([first_correct(row, t) for row, t in zip(rankings, truth)], dtype=np.float64)
    return {n: float(np.mean(first < n)) if len(first) else 0.0 for n in ns}


def first_correct(ranking: np.ndarray, correct: set[int]) -> float:
    """The 0-based place of the first correct id in `ranking` (-1 padded), inf when it lists none."""
    hits = np.flatnonzero(np.isin(ranking, list(correct))) if correct else ()
    return float(hits[0]) if len(hits) else np.inf


@dataclass(frozen=True)
class McNemar:
    """McNemar's test of rule A against rule B on the same queries (the paper's form of Z)."""

    a_only: int  # Nsf: A correct, B wrong
    b_only: int  # Nfs: A wrong, B correct
    z: float  # (Nsf - Nfs) / sqrt(Nsf + Nfs), positive when A wins; 0 when they never differ
    p_value: float  # exact two-sided binomial p-value
    significant: dict[str, bool]  # per level (90/95/99%), as decided by `test`
    test: str  # EXACT: p_value < alpha, when Nsf + Nfs < EXACT_BELOW; Z_TEST: |z| beyond the normal quantile


def exact_p_value(nsf: int, nfs: int) -> float:
    """Two-sided exact binomial p-value of Nsf vs Nfs discordant pairs under H0: each side has p = 1/2
    (scipy.stats.binomtest)."""
    from scipy.stats import binomtest  # here, not at the top: scipy.stats takes 0.6-0.9 s to import

    n = nsf + nfs
    return float(binomtest(nsf, n).pvalue) if n else 1.0


def mcnemar(correct_a: np.ndarray, correct_b: np.ndarray) -> McNemar:
    """McNemar's test of A against B: the paper's Z, the exact p, and the marks of the deciding test."""
    a = np.asarray(correct_a, bool)
    b = np.asarray(correct_b, bool)
    nsf, nfs = int(np.sum(a & ~b)), int(np.sum(~a & b))
    n = nsf + nfs
    z = (nsf - nfs) / math.sqrt(n) if n else 0.0
    p = exact_p_value(nsf, nfs)
    if n < EXACT_BELOW:
        return McNemar(nsf, nfs, z, p, {level: p < alpha for level, alpha in ALPHAS.items()}, EXACT)
    return McNemar(nsf, nfs, z, p, {level: abs(z) > q for level, q in Z_LEVELS.items()}, Z_TEST)


def oracle_bound(technique_winners: np.ndarray, truth: list[set[int]]) -> float:
    """Share of queries where at least one technique's top-1 is correct ((Q, N) top-1 ids, -1 absent)."""
    return float(np.mean([bool(set(int(w) for w in row) & t) for row, t in zip(technique_winners, truth)])) if truth else 0.0
