"""Whether an EKF can weigh the voter's pose covariance: hog and sad run in-process against a map (K = 10),
each rule fuses them, and `estimate_pose` (the voter's defaults: 5 candidates, 0.5 m and 0.05 rad floors, the
map's `place_spacing`, p = the frame's confidence) gives each query's pose, as the voter publishes it.

Data sets: the bundled campus bags (bags/campus: the route revisited with a sideways offset), and
route-campus split in two (map: the even images, queries: the odd ones, each about 3 m from two map places;
bags written to a temporary folder by `vpr-import folder`; the queries' truth is their CSV pose). p is the
rule's raw confidence (the covariance with the default position scale 1/2), or the calibrated P(correct) of a
logistic calibration learnt with `fit_calibration` (vpr-evaluate --calibrate's map and evidence) and its position
scale (`fit_position_scale`, the right decisions' RMS error in spacings): `cal-run` learnt on the other half of
the same run's queries (even -> odd and odd -> even: README step 3 learns on the posed query run), `cal-other`
learnt on the other data set. Correct: error <= 10 m.
Printed per data set, rule and p, against the targets of issue 25:
- NEES: mean over correct matches of the normalised estimation error squared of the 2-D position,
  e' S^-1 e with S the x-y block of the covariance (target 1-3; 2 for a covariance that fits);
- within 2 sigma: share of all published poses with error <= 2 sigma, sigma = sqrt((S_xx + S_yy) / 2)
  (target >= 0.90);
- sigma / error: median sigma over median error of the correct matches (target <= 3);
- gated: share of wrong matches (> 10 m) with Mahalanobis distance sqrt(e' S^-1 e) > 3 (target >= 0.80);
With --min-confidence P, poses below P are not published (as the voter's min_confidence), and the wrong
matches it withholds count as kept out of the EKF beside the gated ones.

    python benchmarks/bench_pose_covariance.py [--rules plurality,borda,condorcet,contingent,irv]
        [--route ../shared/data/route-campus] [--min-confidence 0.0]
"""
from __future__ import annotations

import argparse
import csv
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vpr_msgs_py.dataset_bags import read_query_poses, read_reference_poses
from vpr_voter.evaluation.calibrate import fit_calibration
from vpr_voter.evaluation.compute import compute_ballots
from vpr_voter.evaluation.inputs import read_bag
from vpr_voter.evaluation.localisation import PosedRun, fit_position_scale, pose_table
from vpr_voter.importers.folder import import_folder
from vpr_voter.stages.calibration import batch_evidence
from vpr_voter.stages.pose_estimate import estimate_pose, place_spacing
from vpr_voter.voting.vote import vote_batch

REPO = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("VPR_SHARED") or REPO.parent / "shared")
CAMPUS = REPO / "bags" / "campus"
WRONG_M = 10.0
PAPER_RULES = "plurality,borda,condorcet,contingent,irv"


@dataclass
class DataSet:
    name: str
    ids: np.ndarray  # (F, 2, 10)
    scores: np.ndarray
    places: list
    truth: np.ndarray  # (F, 2) x, y of each query
    posed: PosedRun  # the same poses, as the evaluator holds them


def load(name: str, queries: Path, map_bag: Path) -> DataSet:
    table = compute_ballots(read_bag(queries), ["hog", "sad"], 10, progress=False, reference=read_bag(map_bag))
    poses = read_query_poses(queries)
    truth = np.array([poses[int(stamp)][:2] for stamp in table.stamps])
    places = read_reference_poses(map_bag)
    posed = PosedRun(pose_table([poses[int(stamp)] for stamp in table.stamps]), pose_table(places), places, poses, map_bag)
    return DataSet(name, table.ids, table.scores, places, truth, posed)


def split_route(folder: Path, scratch: Path) -> tuple[Path, Path]:
    """route-campus's even images -> a map bag, its odd ones -> a query bag (ground truth within 5 m)."""
    rows = sorted(csv.reader(open(folder / "data.csv")), key=lambda r: int(r[0].split("_")[1].split(".")[0]))
    for part, parity in (("even", 0), ("odd", 1)):
        (scratch / part).mkdir()
        kept = [r for r in rows if int(r[0].split("_")[1].split(".")[0]) % 2 == parity]
        for r in kept:
            (scratch / part / r[0]).symlink_to(folder / r[0])
        with open(scratch / f"{part}.csv", "w", newline="") as file:
            csv.writer(file).writerows(kept)
    import_folder(scratch / "even", scratch / "map", scratch / "even.csv", name="route-campus-even")
    import_folder(scratch / "odd", scratch / "queries", scratch / "odd.csv", map_bag=scratch / "map", gt_radius=5.0)
    return scratch / "queries", scratch / "map"


def decisions(data: DataSet, rule: str):
    result = vote_batch(rule, data.ids, data.scores)
    errors = np.array([np.asarray(data.places[w][:2]) for w in result.winners]) - data.truth
    return result, errors, np.hypot(*errors.T) <= WRONG_M


def figures(data: DataSet, result, errors: np.ndarray, probability: np.ndarray, scale: np.ndarray,
            min_confidence: float) -> str:
    spacing = place_spacing(data.places)
    published = probability >= min_confidence
    covariances = np.array([estimate_pose(result.frame(f).ranking, result.frame(f).scores, data.places,
                                          probability=float(probability[f]), spacing=spacing,
                                          position_scale=float(scale[f])).covariance[:2, :2]
                            for f in range(len(errors))])
    distance = np.hypot(*errors.T)
    nees = np.einsum("fi,fij,fj->f", errors, np.linalg.inv(covariances), errors)
    sigma = np.sqrt((covariances[:, 0, 0] + covariances[:, 1, 1]) / 2)
    right, wrong = published & (distance <= WRONG_M), distance > WRONG_M
    gated = wrong & published & (np.sqrt(nees) > 3)
    kept_out = f"{(gated | (wrong & ~published)).sum()} of {wrong.sum()}" if wrong.any() else "-"
    return (f"{np.unique(scale).round(3).tolist()} | {published.sum()} of {len(errors)} | {nees[right].mean():.2f} | {np.mean(distance[published] <= 2 * sigma[published]):.3f} | "
            f"{np.median(sigma[right]) / np.median(distance[right]):.2f} ({np.median(sigma[right]):.1f} / "
            f"{np.median(distance[right]):.1f}) | {f'{gated.sum()} of {(wrong & published).sum()}' if wrong.any() else '-'} | "
            f"{kept_out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rules", default=PAPER_RULES)
    parser.add_argument("--route", type=Path, default=SHARED / "data" / "route-campus",
                        help="route-campus's folder (image_N.png, data.csv)")
    parser.add_argument("--min-confidence", type=float, default=0.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-pose-") as scratch:
        sets = [load("campus", CAMPUS / "queries", CAMPUS / "map"),
                load("route-campus", *split_route(args.route, Path(scratch)))]
    rules = args.rules.split(",")
    found = {(d.name, rule): decisions(d, rule) for d in sets for rule in rules}
    print(f"hog + sad, K = 10; min_confidence {args.min_confidence:g}; p: raw = the rule's confidence (scale 1/2), "
          "cal-run = calibrated on the other half of the run's queries, cal-other = on the other data set")
    print("| data set | rule | p | position scale | published | NEES of correct (1-3) | within 2 sigma (>= 0.90) | "
          "sigma / error of correct (<= 3) m | wrong gated at 3 (>= 80%) | wrong kept out |")
    print("| --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for data, other in zip(sets, sets[::-1]):
        for rule in rules:
            result, errors, correct = found[data.name, rule]
            evidence = batch_evidence(result, data.ids)
            learnt_on, _, learnt_correct = found[other.name, rule]
            calibration = fit_calibration(batch_evidence(learnt_on, other.ids), learnt_correct)
            other_scale = fit_position_scale(learnt_on.winners, learnt_correct, other.posed)
            frames = np.arange(len(errors))
            run_p, run_scale = np.zeros(len(errors)), np.zeros(len(errors))
            for fold in (0, 1):  # learnt on one half of the queries, applied to the other
                learn, held = frames % 2 == fold, frames % 2 != fold
                fold_calibration = fit_calibration(evidence[learn], correct[learn])
                run_p[held] = fold_calibration.probabilities(evidence[held])
                run_scale[held] = fit_position_scale(result.winners, correct & learn, data.posed)
            half = np.full(len(errors), 0.5)
            for label, probability, scale in (("raw", result.confidence, half),
                                              ("cal-run", run_p, run_scale),
                                              ("cal-other", calibration.probabilities(evidence),
                                               np.full(len(errors), other_scale))):
                print(f"| {data.name} | {rule} | {label} | "
                      f"{figures(data, result, errors, probability, scale, args.min_confidence)} |")


if __name__ == "__main__":
    main()
