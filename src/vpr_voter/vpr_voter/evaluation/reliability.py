"""The measures of a confidence against whether each decision was correct: the reliability diagram's
bins, the expected calibration error (ECE), AUC-PR and the recall at a precision (`--calibrate`'s
and `--calibration FILE`'s before and after).

Bins: `bins` (default ECE_BINS) equal-width bins over [0, 1], a confidence c in bin
``min(floor(c * bins), bins - 1)`` (confidences clipped to [0, 1]). ECE = ``sum_b n_b / n *
|accuracy_b - confidence_b|`` over the non-empty bins. The recall at a precision: the largest recall
(correct accepted / all frames) of a confidence threshold whose accepted decisions have at least that
precision, 0 if none has (`metrics.pr_curve`'s thresholds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vpr_voter.evaluation.metrics import pr_curve

ECE_BINS = 10


@dataclass(frozen=True)
class Reliability:
    """The reliability diagram's bins (equal width over [0, 1]) and the measures of a confidence."""

    counts: np.ndarray  # (B,) frames per bin
    confidence: np.ndarray  # (B,) mean confidence per bin (NaN when empty)
    accuracy: np.ndarray  # (B,) share correct per bin (NaN when empty)
    ece: float  # expected calibration error: sum_b n_b / n * |accuracy_b - confidence_b|
    auc_pr: float
    recall_at_100_precision: float
    recall_at_99_precision: float

    def to_json(self, digits: int = 6) -> dict[str, Any]:
        rounded = lambda a: [None if math.isnan(v) else round(float(v), digits) for v in a]  # noqa: E731
        return {"ece": round(self.ece, digits), "auc_pr": round(self.auc_pr, digits),
                "recall_at_100_precision": round(self.recall_at_100_precision, digits),
                "recall_at_99_precision": round(self.recall_at_99_precision, digits),
                "bins": {"count": [int(c) for c in self.counts], "confidence": rounded(self.confidence),
                         "accuracy": rounded(self.accuracy)}}


def recall_at_precision(confidence: np.ndarray, correct: np.ndarray, precision: float) -> float:
    """The largest recall (correct accepted / all frames) of a confidence threshold whose accepted
    decisions have at least `precision`; 0 if none has."""
    curve = pr_curve(confidence, correct)
    ok = curve.recall[curve.precision >= precision - 1e-12]
    return float(ok.max()) if len(ok) else 0.0


def reliability(confidence: np.ndarray, correct: np.ndarray, bins: int = ECE_BINS) -> Reliability:
    """The calibration measures of a confidence in [0, 1] against whether each decision was correct."""
    confidence = np.clip(np.asarray(confidence, dtype=np.float64), 0.0, 1.0)
    correct = np.asarray(correct, dtype=bool)
    index = np.minimum((confidence * bins).astype(np.int64), bins - 1)
    counts = np.bincount(index, minlength=bins)
    with np.errstate(invalid="ignore"):
        mean_confidence = np.bincount(index, confidence, bins) / counts
        accuracy = np.bincount(index, correct.astype(float), bins) / counts
    filled = counts > 0
    ece = float(np.sum(counts[filled] / max(len(correct), 1) * np.abs(accuracy[filled] - mean_confidence[filled])))
    return Reliability(counts, mean_confidence, accuracy, ece, pr_curve(confidence, correct).auc,
                       recall_at_precision(confidence, correct, 1.0), recall_at_precision(confidence, correct, 0.99))
