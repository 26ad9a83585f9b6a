"""Calibrated confidence: a map, learned on a calibration split, from a frame's evidence to the
probability that its decision is correct; the file the voter loads (`calibration:=FILE`).

Evidence of a decided frame (`FEATURES`, each in [0, 1]):
- ``rule_confidence``: the rule's own confidence (`VoteResult.confidence`, see the rule table);
- ``margin``: ``(s1 - s2) / (|s1| + |s2|)`` of the rule's two best scores (1 with one candidate,
  0 when they tie): scale-free, so that rules' units and the number of voters do not matter;
- ``agreement``: the share of the frame's ballots (empty ones, abstentions, included) whose first
  id is the decision (the sequence stage's winner when a stage runs, else the rule's);
- ``sequence_score``: the sequence stage's confidence (`sequence.SequenceResult`), 0 without a stage;
- ``vote_agreement``: the frame's own observation of the decision, ``o_t(winner)`` (the rule's scores
  min-max normalised over its ranking, `sequence.observations`): 1 when the stage's winner is the
  rule's winner (always, without a stage), 0 when the rule's ranking does not list it or lists it last;
- ``belief_entropy``: the hmm's on-map belief's entropy over ln(places) (`SequenceResult.entropy`),
  0 without the hmm;
- ``lost``: the hmm's P(lost) (`SequenceResult.lost`), 0 without the hmm.
A frame without a decision (winner -1) has no evidence: its confidence is 0, never calibrated.
A file learned before the last three features existed names only the first four and still loads
(its map reads the features it names).

Maps (`method`): ``logistic`` (default), P = 1 / (1 + exp(-(b + w . x))) over the features (in the
features' own units); ``isotonic``, a non-decreasing map of one feature, linear between its
breakpoints (x, y), clipped outside; ``constant``, one probability for every decided frame. This
module loads and applies a map; the evaluator learns one (`vpr_voter.evaluation.calibrate`, which
defines how each method is fitted), so the voter needs neither scikit-learn nor the evaluator.

A calibration learned on a run with poses (the map's and the queries') also carries ``position_scale``:
the per-axis RMS position error of that run's right decisions in units of the map's place spacing
(`evaluation.localisation.fit_position_scale`); the voter's pose covariance of a right decision uses it
(`pose_estimate`). Without it, the covariance assumes the default scale.

The file is JSON: {"format": FORMAT, "calibrations": [entry, ...]}, one entry per configuration
learned (rule, K, sequence stage), each with its map's numbers; `load_calibration` picks one.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vpr_voter.voting.result import NO_DECISION, BatchResult, VoteResult
from vpr_voter.stages.sequence import observations

FORMAT = "vpr-ensemble calibration 1"
FEATURES: tuple[str, ...] = ("rule_confidence", "margin", "agreement", "sequence_score", "vote_agreement",
                             "belief_entropy", "lost")
METHODS: tuple[str, ...] = ("logistic", "isotonic")
LOST_SETTINGS = ("hmm_lost", "hmm_return", "hmm_lost_emission")  # the hmm's lost state (compared by `differences`)
MAX_POSITION_SCALE = 100.0  # spacings: a larger scale is not a right decision's error

Ballots = Sequence[tuple[Sequence[int], Sequence[float]]]


class CalibrationError(ValueError):
    """A calibration file or request the voter cannot use; the message says what to do."""


# ---- evidence ----

def _margin(s1: float, s2: float) -> float:
    spread = abs(s1) + abs(s2)
    return (s1 - s2) / spread if spread > 0 else 0.0


def _observation_of(winner: int, ids: np.ndarray, scores: np.ndarray) -> float:
    """The rule's min-max observation of `winner` in its ranking (`ids` -1 padded), 0 when unlisted."""
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    listed = np.flatnonzero(ids == winner)
    if not len(listed):
        return 0.0
    return float(observations(ids, np.ascontiguousarray(np.where(ids >= 0, scores, 0.0), dtype=np.float64))[listed[0]])


def frame_evidence(result: VoteResult, ballots: Ballots, sequence: Any | None = None) -> np.ndarray:
    """(len(FEATURES),) evidence of one decided frame (see `FEATURES`): its vote, its ballots as given to `vote`,
    and the sequence stage's `SequenceResult` when a stage runs. All 0 for a frame without a decision."""
    winner = int(sequence.winner) if sequence is not None else int(result.winner)
    if result.winner == NO_DECISION or winner == NO_DECISION:
        return np.zeros(len(FEATURES))
    scores = np.asarray(result.scores, dtype=np.float64)
    margin = 1.0 if len(scores) < 2 else _margin(float(scores[0]), float(scores[1]))
    agreeing = sum(1 for ids, _ in ballots if len(ids) and int(ids[0]) == winner)
    agreement = agreeing / len(ballots) if len(ballots) else 0.0
    sequence_score = float(sequence.confidence) if sequence is not None else 0.0
    vote_agreement = _observation_of(winner, np.asarray(result.ranking), np.asarray(result.scores, dtype=np.float64))
    entropy, lost = (float(getattr(sequence, "entropy", 0.0)), float(getattr(sequence, "lost", 0.0))) \
        if sequence is not None else (0.0, 0.0)
    return np.array([float(result.confidence), margin, agreement, sequence_score, vote_agreement, entropy, lost])


def batch_evidence(result: BatchResult, ids: np.ndarray, sequence: Any | None = None) -> np.ndarray:
    """(F, len(FEATURES)) evidence of F frames: their `BatchResult`, their (F, N, K) ballot ids (-1 padded) and the
    sequence stage's `SequenceBatch` when a stage runs; equal to `frame_evidence` frame by frame."""
    winners = np.asarray(sequence.winners if sequence is not None else result.winners, dtype=np.int64)
    decided = (result.winners != NO_DECISION) & (winners != NO_DECISION)
    scores = result.scores
    s1 = scores[:, 0] if scores.shape[1] else np.zeros(len(winners))
    s2 = scores[:, 1] if scores.shape[1] > 1 else np.full(len(winners), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        spread = np.abs(s1) + np.abs(s2)
        margin = np.where(np.isnan(s2), 1.0, np.where(spread > 0, (s1 - s2) / spread, 0.0))
    voters = ids.shape[1]
    agreement = (ids[:, :, 0] == winners[:, None]).sum(axis=1) / voters if voters else np.zeros(len(winners))
    sequence_score = np.asarray(sequence.confidence, dtype=np.float64) if sequence is not None else np.zeros(len(winners))
    vote_agreement = np.array([_observation_of(int(w), r, s)
                               for w, r, s in zip(winners, result.ranking, result.scores)])
    zeros = np.zeros(len(winners))
    entropy = np.asarray(getattr(sequence, "entropy", zeros), dtype=np.float64) if sequence is not None else zeros
    lost = np.asarray(getattr(sequence, "lost", zeros), dtype=np.float64) if sequence is not None else zeros
    evidence = np.column_stack([result.confidence, margin, agreement, sequence_score, vote_agreement, entropy, lost])
    evidence[~decided] = 0.0
    return evidence


# ---- the map ----

def _is_number(value: Any, low: float = -math.inf, high: float = math.inf) -> bool:
    """A JSON number (not a boolean), finite, in [low, high]."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            and low <= value <= high)


@dataclass(frozen=True)
class Calibration:
    """A learned map from evidence to P(correct), and the configuration it was learned for."""

    method: str  # logistic | isotonic | constant
    features: tuple[str, ...]
    coefficients: tuple[float, ...] = ()  # logistic: one per feature
    intercept: float = 0.0  # logistic; constant: the probability
    x: tuple[float, ...] = ()  # isotonic: breakpoints of features[0], ascending
    y: tuple[float, ...] = ()  # isotonic: the probability at each breakpoint
    configuration: Mapping[str, Any] = field(default_factory=dict)  # rule, k, sequence, techniques, ...
    position_scale: float | None = None  # a right decision's position error in spacings (the module's definition)

    def probabilities(self, evidence: np.ndarray) -> np.ndarray:
        """(F,) P(correct) of (F, len(FEATURES)) evidence (columns in `FEATURES` order)."""
        evidence = np.atleast_2d(np.asarray(evidence, dtype=np.float64))
        if evidence.shape[1] != len(FEATURES):
            raise CalibrationError(f"evidence must have {len(FEATURES)} columns ({', '.join(FEATURES)}), "
                                   f"got shape {evidence.shape}")
        if self.method == "constant":
            return np.full(len(evidence), float(self.intercept))
        columns = evidence[:, [FEATURES.index(f) for f in self.features]]
        if self.method == "isotonic":
            return np.interp(columns[:, 0], self.x, self.y)
        z = self.intercept + columns @ np.asarray(self.coefficients)
        return 1.0 / (1.0 + np.exp(-z))

    def probability(self, evidence: Sequence[float] | np.ndarray | Mapping[str, float]) -> float:
        """P(correct) of one frame's evidence: `frame_evidence`'s array, or {feature: value}."""
        if isinstance(evidence, Mapping):
            missing = [f for f in FEATURES if f not in evidence]
            if missing:
                raise CalibrationError(f"evidence lacks {missing}; give all of {', '.join(FEATURES)}")
            evidence = [float(evidence[f]) for f in FEATURES]
        return float(self.probabilities(np.asarray(evidence, dtype=np.float64).reshape(1, -1))[0])

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"method": self.method, "features": list(self.features), **dict(self.configuration)}
        if self.method == "logistic":
            out.update(coefficients=list(self.coefficients), intercept=self.intercept)
        elif self.method == "isotonic":
            out.update(x=list(self.x), y=list(self.y))
        else:
            out.update(probability=self.intercept)
        if self.position_scale is not None:
            out["position_scale"] = self.position_scale
        return out

    @classmethod
    def from_json(cls, entry: Mapping[str, Any], where: str = "calibration") -> "Calibration":
        """The calibration of one file entry, checked: known, distinct features; finite numbers; probabilities
        (constant, isotonic y) in [0, 1], isotonic x ascending and y non-decreasing; k a non-negative integer.
        CalibrationError names the entry and the field, never the file's values (a refusal goes back to
        whoever set the parameter)."""
        def fail(problem: str) -> CalibrationError:
            return CalibrationError(f"{where}: {problem}; re-create it with vpr-evaluate --calibrate")

        def numbers(name: str, low: float = -math.inf, high: float = math.inf) -> tuple[float, ...]:
            values = entry.get(name)
            if not isinstance(values, list) or not all(_is_number(v, low, high) for v in values):
                raise fail(f"{name} must be " + (f"numbers in [{low:g}, {high:g}]" if math.isfinite(low) else
                                                 "finite numbers"))
            return tuple(float(v) for v in values)

        if not isinstance(entry, Mapping):
            raise fail("an entry must be a JSON object")
        method, features = entry.get("method"), entry.get("features")
        if not isinstance(features, list) or not all(isinstance(f, str) for f in features):
            raise fail(f"features must be a list of names among {', '.join(FEATURES)}")
        if any(f not in FEATURES for f in features):
            raise fail(f"feature {next(i for i, f in enumerate(features) if f not in FEATURES)} is unknown; "
                       f"known: {', '.join(FEATURES)}")
        if len(set(features)) != len(features):
            raise fail("a feature appears twice")
        k = entry.get("k", 0)
        if not isinstance(k, int) or isinstance(k, bool) or k < 0:
            raise fail("k must be a non-negative integer")
        known = {"method", "features", "coefficients", "intercept", "x", "y", "probability", "position_scale"}
        configuration = {key: v for key, v in entry.items() if key not in known}
        features = tuple(features)
        scale = entry.get("position_scale")
        if scale is not None and not (_is_number(scale, 0.0, MAX_POSITION_SCALE) and scale > 0):
            raise fail(f"position_scale must be a number in (0, {MAX_POSITION_SCALE:g}]")
        scale = None if scale is None else float(scale)
        if method == "logistic":
            coefficients = numbers("coefficients")
            if len(coefficients) != len(features):
                raise fail(f"{len(coefficients)} coefficients for {len(features)} features")
            if not _is_number(entry.get("intercept")):
                raise fail("intercept must be a finite number")
            return cls(method, features, coefficients, float(entry["intercept"]), configuration=configuration,
                       position_scale=scale)
        if method == "isotonic":
            x, y = numbers("x"), numbers("y", 0.0, 1.0)
            if len(features) != 1 or not x or len(x) != len(y) or any(b < a for a, b in zip(x, x[1:])):
                raise fail("an isotonic map needs one feature and ascending x of y's length")
            if any(b < a for a, b in zip(y, y[1:])):
                raise fail("y must be non-decreasing (an isotonic map)")
            return cls(method, features, x=x, y=y, configuration=configuration, position_scale=scale)
        if method == "constant":
            if not _is_number(entry.get("probability"), 0.0, 1.0):
                raise fail("probability must be a number in [0, 1]")
            return cls(method, features, intercept=float(entry["probability"]), configuration=configuration,
                       position_scale=scale)
        raise fail(f"unknown method; known: {', '.join(METHODS)}, constant")

    def differences(self, sequence_settings: Mapping[str, Any] | None = None,
                    techniques: Sequence[str] = ()) -> list[str]:
        """What of a voter's configuration differs from the one this map was learned for, one phrase
        each: the sequence stage's settings that shape its score (path: sequence_length and the
        velocities; hmm: the velocities' centre, hmm_band, hmm_floor and the lost state's settings, a file
        from before the lost state counting as hmm_lost 0) and the techniques (when both
        name them). Values the file does not record are not compared."""
        learned = self.configuration
        out = []
        stage = dict(learned.get("sequence_settings") or {})
        used = dict(sequence_settings or {})
        if stage and used and stage.get("sequence") == used.get("sequence") and used.get("sequence") != "none":
            names = (("sequence_length", "velocity_min", "velocity_max", "velocity_steps") if used["sequence"] == "path"
                     else ("velocity_min", "velocity_max", "hmm_band", "hmm_floor") + LOST_SETTINGS)
            out += [f"{name} {used[name]} (learned with {stage[name]})" for name in names
                    if name in stage and name in used and used[name] != stage[name]]
            if used["sequence"] == "hmm" and "hmm_lost" not in stage and used.get("hmm_lost", 0.0) > 0.0:
                out.append(f"hmm_lost {used['hmm_lost']} (learned before the hmm had a lost state)")
        if techniques and learned.get("techniques") and sorted(techniques) != sorted(learned["techniques"]):
            out.append(f"voters {', '.join(techniques)} (learned with {', '.join(learned['techniques'])})")
        return out

    def describe(self) -> str:
        """One line: the configuration and the map."""
        c = self.configuration
        head = f"{c.get('rule', '?')}, K = {c.get('k', '?')}, sequence {c.get('sequence', 'none')}"
        if self.position_scale is not None:
            head += f", position scale {self.position_scale:.3g} spacings"
        if self.method == "logistic":
            terms = " + ".join(f"{w:.3g} {f}" for w, f in zip(self.coefficients, self.features))
            return f"{head}: logistic, z = {self.intercept:.3g} + {terms}"
        if self.method == "isotonic":
            return f"{head}: isotonic in {self.features[0]} ({len(self.x)} breakpoints)"
        return f"{head}: constant {self.intercept:.3f}"


# ---- the file ----

def write_calibrations(path: str | Path, calibrations: Sequence[Calibration], comment: str = "") -> None:
    """The file the voter loads: every calibration learned, one entry each."""
    document = {"format": FORMAT, "comment": comment, "calibrations": [c.to_json() for c in calibrations]}
    Path(path).write_text(json.dumps(document, indent=1, sort_keys=True) + "\n")


def load_calibration(path: str | Path, rule: str | None = None, sequence: str | None = None,
                     k: int | None = None) -> Calibration:
    """The calibration in `path` learned for `rule` and `sequence` (the stage's name; None: any) and
    K = `k` (None: the largest K learned). A file of one entry needs no names, but a named rule or
    stage must match it. CalibrationError names the entries available otherwise."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"calibration file {path} does not exist; write one with vpr-evaluate --calibrate")
    try:
        document = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise CalibrationError(f"calibration file {path} is not UTF-8 text; write it with vpr-evaluate "
                               "--calibrate") from None
    except OSError as error:
        reason = (error.strerror or type(error).__name__).lower()
        raise CalibrationError(f"calibration file {path} cannot be read ({reason})") from None
    except json.JSONDecodeError as error:  # its message names the position only
        raise CalibrationError(f"calibration file {path} is not JSON (line {error.lineno}, column {error.colno}); "
                               "write it with vpr-evaluate --calibrate") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise CalibrationError(f"{path} is not a calibration file (format {FORMAT!r}); write it with vpr-evaluate --calibrate")
    listed = document.get("calibrations", [])
    if not isinstance(listed, list):
        raise CalibrationError(f"{path}: calibrations must be a list; re-create it with vpr-evaluate --calibrate")
    entries = [Calibration.from_json(e, f"{path} entry {i}") for i, e in enumerate(listed)]
    if not entries:
        raise CalibrationError(f"{path} holds no calibration")
    chosen = [c for c in entries
              if (rule is None or c.configuration.get("rule") == rule)
              and (sequence is None or c.configuration.get("sequence", "none") == sequence)
              and (k is None or c.configuration.get("k") == k)]
    if not chosen:
        available = "; ".join(c.describe() for c in entries)
        asked = ", ".join(f"{n} {v}" for n, v in (("rule", rule), ("sequence", sequence), ("K", k)) if v is not None)
        raise CalibrationError(f"{path} has no calibration for {asked}; it has: {available}. Run vpr-evaluate "
                               "--calibrate with that rule (and --sequence) to learn one")
    return max(chosen, key=lambda c: int(c.configuration.get("k", 0)))

