"""The figures of a set of decisions of labelled frames (`decision_figures`), as the report gives them
for every rule, technique and sequence stage, numbers rounded to `DIGITS` decimals (`r`)."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from vpr_voter.evaluation.metrics import (RECALL_NS, answered, extended_precision, pr_curve, recall_at_n,
                                          threshold_at_precision)

DIGITS = 6


def r(x: float) -> float:
    return round(float(x), DIGITS)


def decision_figures(winners: np.ndarray, confidence: np.ndarray, ranking: np.ndarray, hits: np.ndarray,
                     truth: Sequence[set[int]], off_map: np.ndarray, ns: Sequence[int] = RECALL_NS) -> dict[str, Any]:
    """The figures of decisions of labelled frames (`off_map`: those whose ground truth is empty):
    correct, accuracy (correct over the on-map queries), AUC-PR, Extended Precision and recall at 100% and
    99% precision (an answer to an off-map query is a false positive; recall over the on-map queries), R@N
    of `ranking` for N in `ns` (on-map queries), the PR curve, and `off_map`: the share of off-map queries
    answered (a decision with confidence > 0) and answered at the threshold of 99% precision
    (`metrics.threshold_at_precision`)."""
    on = ~np.asarray(off_map, bool)
    positives, off = int(on.sum()), int((~on).sum())
    curve = pr_curve(confidence, hits, positives)
    threshold, recall_99 = threshold_at_precision(confidence, hits, 0.99, positives)
    share = (lambda published: r(published[~on].mean())) if off else (lambda published: 0.0)
    return dict(correct=int(hits.sum()), accuracy=r(hits.sum() / positives) if positives else 0.0, auc_pr=r(curve.auc),
                extended_precision=r(extended_precision(curve)), recall_at_100_precision=r(curve.recall_at_full_precision), recall_at_99_precision=r(recall_99),
                recall_at_n={str(n): r(v) for n, v in recall_at_n(ranking[on], [t for t, o in zip(truth, on) if o], ns).items()},
                pr_curve={"precision": [r(x) for x in curve.precision], "recall": [r(x) for x in curve.recall]},
                off_map={"queries": off, "answered": share(answered(winners, confidence)),
                         "threshold_99_precision": None if threshold is None else r(threshold),
                         "answered_at_99_precision": share(answered(winners, confidence, threshold))})
