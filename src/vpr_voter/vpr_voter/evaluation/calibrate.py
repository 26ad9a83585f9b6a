"""Learning a calibration (`vpr-evaluate --calibrate`): the map of `vpr_voter.stages.calibration`, from a
frame's evidence to P(correct), fitted on the decided frames of a calibration split.

Methods (`calibration.METHODS`):
- ``logistic`` (default): scikit-learn's LogisticRegression on standardised features (mean 0, std 1;
  a constant feature is only centred), L2, its strength chosen among 10 by cross-validation on the
  calibration split (LogisticRegressionCV, min(5, right, wrong) folds, log loss; one fit with the
  default strength when either class has a single frame); the coefficients and intercept are stored
  in the features' own units.
- ``isotonic``: scikit-learn's IsotonicRegression (P clipped to [0, 1] and outside the breakpoints)
  of the one feature with the best AUC-PR on the calibration split (`metrics.pr_curve`), the first
  such feature on a tie.
A split where every decision is right (or every one wrong) gives ``constant``: the Laplace-smoothed
rate (hits + 1) / (frames + 2). scikit-learn is needed to learn, not to load.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from vpr_voter.evaluation.metrics import pr_curve
from vpr_voter.stages.calibration import FEATURES, METHODS, Calibration, CalibrationError


def fit_calibration(evidence: np.ndarray, correct: np.ndarray, method: str = "logistic",
                    configuration: Mapping[str, Any] | None = None) -> Calibration:
    """Learn the map on a calibration split: (F, len(FEATURES)) evidence of its decided frames and whether each
    was correct (see the module's definitions of the methods); `configuration` is recorded with the
    number of frames it was learned on."""
    if method not in METHODS:
        raise CalibrationError(f"unknown calibration method {method!r}; use one of {', '.join(METHODS)}")
    evidence = np.asarray(evidence, dtype=np.float64)
    correct = np.asarray(correct, dtype=bool)
    configuration = dict(configuration or {}, frames=int(len(correct)))
    hits = int(correct.sum())
    if hits in (0, len(correct)):
        return Calibration("constant", FEATURES, intercept=(hits + 1) / (len(correct) + 2), configuration=configuration)
    if method == "isotonic":
        return fit_isotonic(evidence, correct, configuration)
    return fit_logistic(evidence, correct, configuration)


def fit_isotonic(evidence: np.ndarray, correct: np.ndarray, configuration: dict[str, Any]) -> Calibration:
    """The isotonic map of the feature with the best AUC-PR (both classes present)."""
    from sklearn.isotonic import IsotonicRegression

    aucs = [pr_curve(evidence[:, i], correct).auc for i in range(len(FEATURES))]
    best = int(np.argmax(aucs))
    model = IsotonicRegression(y_min=0.0, y_max=1.0, out_of_bounds="clip").fit(evidence[:, best], correct)
    return Calibration("isotonic", (FEATURES[best],), x=tuple(float(v) for v in model.X_thresholds_),
                       y=tuple(float(v) for v in model.y_thresholds_), configuration=configuration)


def fit_logistic(evidence: np.ndarray, correct: np.ndarray, configuration: dict[str, Any]) -> Calibration:
    """The logistic map over every feature (both classes present), in the features' own units."""
    from sklearn.linear_model import LogisticRegression, LogisticRegressionCV

    # standardised features, so that one L2 strength suits them all; stored in the features' own units
    mean, scale = evidence.mean(axis=0), evidence.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    standard = (evidence - mean) / scale
    hits = int(correct.sum())
    folds = min(5, hits, len(correct) - hits)
    if folds >= 2:
        model = LogisticRegressionCV(Cs=10, cv=folds, scoring="neg_log_loss").fit(standard, correct)
    else:
        model = LogisticRegression().fit(standard, correct)
    weights = model.coef_[0] / scale
    intercept = float(model.intercept_[0] - np.sum(weights * mean))
    return Calibration("logistic", FEATURES, tuple(float(w) for w in weights), intercept, configuration=configuration)
