"""Issue 25's targets: the sequence stage off the map (it knows when it is lost), and its calibrated
confidence on the next run.

Off-map cases are built from the Nordland slice (../shared/data/nordland: 1,000 winter queries,
summer references, one frame of tolerance): references [a, b) are removed from the map and the rest
renumbered (HOG and SAD rank only the remaining references; their top-20 are the ballots), queries
[a, b) get an empty ground truth (off the map). The rule (plurality, borda), then the sequence stage
(`vote_batch`, then `sequence_batch`), over all 1,000 frames. Per case and stage:
- on-map accuracy before the stretch (frames < a), after it (>= b) and in all;
- the first correct answer after the stretch, in frames after b;
- at the threshold that gives 99% precision over all queries (a query is published when its
  confidence >= the threshold; precision = correct on-map published / published, an off-map query
  published is a false positive; the lowest such threshold): the recall of on-map queries (correct
  published / on-map queries) and the off-map queries' silence (unpublished / off-map queries).
The cases: "dev" removes 300-399 (its frames 0-499 are the development data the lost state's
defaults were chosen on, `--development` prints that sweep); the others (600-699, 500-699, 100-199)
are measured only. Stages: the hmm as at HEAD (hmm_lost = 0, no lost state) and with the lost state
(the defaults); the path at L = 10.

Calibrated recall off the map: the cases' on-map recall at 99% precision with the hmm's confidence and with a
calibrated P(correct), each half of a case's frames calibrated on the other half of another case (`PARTNERS`).

Calibration: learned on Nordland frames 0-499 (the whole map, every query on it), measured on 500-999,
plurality and borda + hmm: ECE, AUC-PR, recall at 99% precision, with the evidence as it was (the
four features of issue 13) and with today's `FEATURES`.

A ratio test on the hmm's belief (`distinctiveness`: the winner's window against the strongest other
window) in place of the stage's confidence, measured only: the same recall and silence at 99% precision.

    python benchmarks/bench_offmap.py [--development]
"""
from __future__ import annotations

import argparse
import sys
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sequence import NORDLAND, nordland_similarities, top_ballots  # noqa: E402

from vpr_voter.evaluation.calibrate import fit_calibration  # noqa: E402
from vpr_voter.evaluation.metrics import correct_matches  # noqa: E402
from vpr_voter.evaluation.reliability import reliability  # noqa: E402
from vpr_voter.stages.calibration import FEATURES, batch_evidence  # noqa: E402
from vpr_voter.stages.sequence import SequenceSettings, sequence_batch  # noqa: E402
from vpr_voter.voting.vote import vote_batch  # noqa: E402

CASES = {"dev 300-399": (300, 400), "600-699": (600, 700), "500-699": (500, 700), "100-199": (100, 200)}
PRECISION = 0.99
OLD_FEATURES = ("rule_confidence", "margin", "agreement", "sequence_score")  # issue 13's evidence


@dataclass(frozen=True)
class Case:
    """Ballots over the map without references [a, b), renumbered, and the queries' ground truth."""

    name: str
    a: int
    b: int
    ids: np.ndarray
    scores: np.ndarray
    truth: list[set[int]]
    places: int


def off_map_case(name: str, matrices: dict[str, np.ndarray], truth: list[set[int]], a: int, b: int) -> Case:
    kept = np.r_[0:a, b:matrices["hog"].shape[1]]
    ids, scores = top_ballots([matrices[n][:, kept] for n in ("hog", "sad")])
    gone = b - a
    renumbered = [set() if a <= f < b else {r - gone if r >= b else r for r in t if not a <= r < b}
                  for f, t in enumerate(truth)]
    return Case(name, a, b, ids, scores, renumbered, len(kept))


def at_precision(confidence: np.ndarray, correct: np.ndarray, on_map: np.ndarray,
                 precision: float = PRECISION) -> tuple[float, float, float]:
    """(threshold, recall of on-map queries, silence of off-map queries) at the lowest threshold whose
    published queries (confidence >= it) have at least `precision`; (inf, 0, 1) when none has."""
    best = (np.inf, 0.0, 1.0)
    for threshold in np.unique(confidence)[::-1]:
        published = confidence >= threshold
        if correct[published].sum() >= precision * published.sum() - 1e-12:
            best = (float(threshold), float(correct[published].sum() / max(on_map.sum(), 1)),
                    float(1.0 - published[~on_map].mean()) if (~on_map).any() else 1.0)
    return best


def figures(case: Case, winners: np.ndarray, confidence: np.ndarray, frames: slice = slice(None)) -> dict[str, float]:
    correct = correct_matches(winners, case.truth)
    on_map = np.array([bool(t) for t in case.truth])
    f = np.arange(len(winners))
    chosen = np.zeros(len(winners), bool)
    chosen[frames] = True
    before, after = chosen & on_map & (f < case.a), chosen & on_map & (f >= case.b)
    later = np.flatnonzero(correct & (f >= case.b))
    threshold, recall, silence = at_precision(confidence[chosen], correct[chosen], on_map[chosen])
    return {"before": correct[before].mean() if before.any() else np.nan,
            "after": correct[after].mean() if after.any() else np.nan,
            "all": correct[chosen & on_map].mean(), "delay": float(later[0] - case.b) if len(later) else np.inf,
            "threshold": threshold, "recall": recall, "silence": silence,
            "off-map median": float(np.median(confidence[chosen & ~on_map])) if (chosen & ~on_map).any() else np.nan}


STAGES = {"hmm at HEAD (hmm_lost 0)": SequenceSettings("hmm", hmm_lost=0.0), "hmm, lost state": SequenceSettings("hmm"),
          "path L=10": SequenceSettings("path", 10)}


def report(cases: list[Case], rules: tuple[str, ...] = ("plurality", "borda")) -> None:
    print(f"{'case':>12} {'rule':>9} {'stage':>24} | {'before':>6} {'after':>6} {'all':>6} {'delay':>5} | "
          f"{'thresh':>6} {'recall':>6} {'silent':>6} {'off-map median':>14}")
    for case in cases:
        for rule in rules:
            fused = vote_batch(rule, case.ids, case.scores)
            for label, settings in STAGES.items():
                stage = sequence_batch(settings, fused.ranking, fused.scores, places=case.places)
                m = figures(case, stage.winners, stage.confidence)
                print(f"{case.name:>12} {rule:>9} {label:>24} | {m['before']:6.3f} {m['after']:6.3f} {m['all']:6.3f} "
                      f"{m['delay']:5.0f} | {m['threshold']:6.3f} {m['recall']:6.3f} {m['silence']:6.3f} "
                      f"{m['off-map median']:14.3f}")
    print("(delay: frames from the stretch's end to the first correct answer; thresh: the lowest confidence "
          f"threshold with {PRECISION:.0%} precision over all queries; recall: of on-map queries there; silent: "
          "off-map queries unpublished there)")


def development(case: Case) -> None:
    """The sweep the lost state's defaults were chosen on: the dev case's frames 0-499 only."""
    fused = vote_batch("plurality", case.ids, case.scores)
    print(f"\nDevelopment: {case.name}, plurality + hmm, frames 0-499 only; each row one setting changed from the "
          "defaults")
    base = SequenceSettings("hmm")
    grid = {"hmm_lost": (0.0, 0.001, 0.003, 0.01, 0.03, 0.1), "hmm_return": (0.01, 0.03, 0.1, 0.3, 1.0),
            "hmm_lost_emission": (1.1, 1.2, 1.3, 1.4, 1.5, 1.7)}
    print(f"{'setting':>24} | {'before':>6} {'after':>6} {'all':>6} {'delay':>5} | {'thresh':>6} {'recall':>6} "
          f"{'silent':>6}")
    for name, values in grid.items():
        for value in values:
            settings = replace(base, **{name: value})
            stage = sequence_batch(settings, fused.ranking, fused.scores, places=case.places)
            m = figures(case, stage.winners, stage.confidence, slice(0, 500))
            print(f"{name + ' ' + str(value):>24} | {m['before']:6.3f} {m['after']:6.3f} {m['all']:6.3f} "
                  f"{m['delay']:5.0f} | {m['threshold']:6.3f} {m['recall']:6.3f} {m['silence']:6.3f}")


def calibration(matrices: dict[str, np.ndarray], truth: list[set[int]]) -> None:
    ids, scores = top_ballots([matrices["hog"], matrices["sad"]])
    places = matrices["hog"].shape[1]
    learn, held = np.arange(500), np.arange(500, 1000)
    print("\nCalibration: learned on Nordland frames 0-499, measured on 500-999 (logistic; the whole map)")
    print(f"{'rule':>9} {'stage':>20} {'evidence':>9} {'acc':>6} | {'ECE':>6} {'AUC-PR':>6} {'R@99%P':>6}")
    for rule in ("plurality", "borda"):
        fused = vote_batch(rule, ids, scores)
        for label, settings in (("hmm", SequenceSettings("hmm")),
                                ("hmm at HEAD", SequenceSettings("hmm", hmm_lost=0.0))):
            stage = sequence_batch(settings, fused.ranking, fused.scores, places=places)
            hits = correct_matches(stage.winners, truth)
            evidence = batch_evidence(fused, ids, stage)
            own = reliability(stage.confidence[held], hits[held])
            print(f"{rule:>9} {label:>20} {'(stage)':>9} {hits[held].mean():6.3f} | {own.ece:6.3f} {own.auc_pr:6.3f} "
                  f"{own.recall_at_99_precision:6.3f}")
            for name, columns in (("issue 13", [FEATURES.index(f) for f in OLD_FEATURES]),
                                  ("today", list(range(len(FEATURES))))):
                masked = np.zeros_like(evidence)
                masked[:, columns] = evidence[:, columns]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fitted = fit_calibration(masked[learn], hits[learn])
                r = reliability(fitted.probabilities(masked[held]), hits[held])
                print(f"{rule:>9} {label:>20} {name:>9} {hits[held].mean():6.3f} | {r.ece:6.3f} {r.auc_pr:6.3f} "
                      f"{r.recall_at_99_precision:6.3f}")
    print("(R@99%P: recall over all held-out frames at 99% precision; targets: ECE <= 0.05, R@99%P >= 0.7)")


# For the calibrated recall: each half of a case's frames gets a calibration learnt on the other half of another
# case whose off-map stretch lies in that other half (no frame, and no query image, is both learnt and measured).
PARTNERS = {"dev 300-399": ("600-699", "100-199"), "600-699": ("dev 300-399", "100-199"),
            "500-699": ("dev 300-399", "100-199"), "100-199": ("600-699", "dev 300-399")}


def calibrated_recall(cases: list[Case], rule: str = "plurality") -> None:
    """On-map recall and off-map silence at 99% precision with the hmm's own confidence against a logistic
    calibration (today's `FEATURES`) learnt as PARTNERS says: frames 0-499 by the partner's 500-999, and back."""
    by_name = {case.name: case for case in cases}
    runs = {}
    for case in cases:
        fused = vote_batch(rule, case.ids, case.scores)
        stage = sequence_batch(SequenceSettings("hmm"), fused.ranking, fused.scores, places=case.places)
        runs[case.name] = stage, batch_evidence(fused, case.ids, stage), correct_matches(stage.winners, case.truth)
    first, second = np.arange(500), np.arange(500, 1000)
    print(f"\nCalibrated confidence off the map: {rule} + hmm; each half's calibration learnt on the other half of "
          "another case (PARTNERS)")
    print(f"{'case':>12} | {'own recall':>10} {'silent':>6} | {'cal recall':>10} {'silent':>6} {'thresh':>6}")
    for name, (for_first, for_second) in PARTNERS.items():
        stage, evidence, _ = runs[name]
        probability = np.zeros(len(evidence))
        for measured, partner, learnt in ((first, for_first, second), (second, for_second, first)):
            _, partner_evidence, partner_hits = runs[partner]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fitted = fit_calibration(partner_evidence[learnt], partner_hits[learnt])
            probability[measured] = fitted.probabilities(evidence[measured])
        own, cal = figures(by_name[name], stage.winners, stage.confidence), figures(by_name[name], stage.winners, probability)
        print(f"{name:>12} | {own['recall']:10.3f} {own['silence']:6.3f} | {cal['recall']:10.3f} {cal['silence']:6.3f} "
              f"{cal['threshold']:6.3f}")


def distinctiveness(stage, places: int, band: int) -> np.ndarray:
    """Per frame, the winner's share of the two strongest modes of the hmm's belief: near / (near + rival),
    near = the belief within +-band of the winner, rival = the largest belief within +-band of any other place
    once the winner's window is taken out (a ratio test, as Lowe's on descriptor matches). `stage` from
    `sequence_batch(..., ranking_size=places)`, so its ranking holds the whole on-map belief."""
    out = np.zeros(len(stage.winners))
    kernel = np.ones(2 * band + 1)
    for t, (w, ids, scores) in enumerate(zip(stage.winners, stage.ranking, stage.scores)):
        belief = np.zeros(places)
        keep = ids >= 0
        belief[ids[keep]] = np.nan_to_num(scores[keep])
        near = belief[max(w - band, 0):w + band + 1].sum()
        belief[max(w - band, 0):w + band + 1] = 0.0
        rival = np.convolve(belief, kernel, mode="same").max() if places else 0.0
        out[t] = near / (near + rival) if near + rival > 0 else 0.0
    return out


def distinctiveness_check(cases: list[Case], matrices: dict[str, np.ndarray], truth: list[set[int]]) -> None:
    """Not the stage's confidence today: what thresholding the ratio test (`distinctiveness`) instead of the
    belief near the winner gives, at the same 99% precision, on every case and on both halves of the full line."""
    settings = SequenceSettings("hmm")
    print("\nA ratio test on the hmm's belief in place of its confidence (measured only; the stage is unchanged)")
    print(f"{'case':>16} {'rule':>9} | {'own recall':>10} {'silent':>6} | {'ratio recall':>12} {'silent':>6} {'thresh':>6}")
    ids, scores = top_ballots([matrices["hog"], matrices["sad"]])
    whole = Case("whole line", 1000, 1000, ids, scores, truth, matrices["hog"].shape[1])
    for case in cases + [whole]:
        for rule in ("plurality", "borda"):
            fused = vote_batch(rule, case.ids, case.scores)
            stage = sequence_batch(settings, fused.ranking, fused.scores, places=case.places, ranking_size=case.places)
            ratio = distinctiveness(stage, case.places, settings.hmm_band)
            halves = (("", slice(None)),) if case is not whole else (("0-499", slice(0, 500)), ("500-999", slice(500, 1000)))
            for suffix, frames in halves:
                own, alt = figures(case, stage.winners, stage.confidence, frames), figures(case, stage.winners, ratio, frames)
                label = f"{case.name} {suffix}".strip()
                print(f"{label:>16} {rule:>9} | {own['recall']:10.3f} {own['silence']:6.3f} | {alt['recall']:12.3f} "
                      f"{alt['silence']:6.3f} {alt['threshold']:6.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--development", action="store_true", help="also the sweep the defaults were chosen on")
    args = parser.parse_args()
    if not NORDLAND.exists():
        print(f"{NORDLAND} is missing: nothing to measure")
        return
    matrices, truth = nordland_similarities()
    cases = [off_map_case(name, matrices, truth, a, b) for name, (a, b) in CASES.items()]
    if args.development:
        development(cases[0])
    print("\nOff-map cases: HOG + SAD top-20, all 1,000 frames")
    report(cases)
    calibrated_recall(cases)
    calibration(matrices, truth)
    distinctiveness_check(cases, matrices, truth)


if __name__ == "__main__":
    main()
