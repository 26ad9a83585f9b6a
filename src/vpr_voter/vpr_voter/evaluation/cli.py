"""`vpr-evaluate BAG... [--rules ...] [--techniques ...] [--top-k 1,5,10,20] [--tie-break ...] [--out DIR]`

Replays ballots bags (or runs image techniques in-process on a dataset bag), applies each rule with
the batch API (the same code as the live voter), and writes the report (see `report`).
`--calibrate` learns per-technique weights on the even-indexed queries and reports the weighted
and unweighted rules on the odd-indexed ones, and writes the weights file the voter accepts.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagError
from vpr_voter.evaluation.ballots import BallotTable, EvaluationError, compute_ballots, load_ballot_bags
from vpr_voter.evaluation.metrics import correct_matches
from vpr_voter.evaluation.report import evaluate, r, write_report
from vpr_voter.rules import PAPER_RULES, RULES
from vpr_voter.weights import write_weights


def learn_weights(table: BallotTable, frames: np.ndarray) -> dict[str, float]:
    """Each technique's weight: its top-1 accuracy on `frames`, scaled so the weights average 1."""
    truth = [table.truth[f] for f in frames]
    accuracy = np.array([correct_matches(table.ids[frames, n, 0], truth).mean() for n in range(len(table.techniques))])
    scaled = accuracy / accuracy.mean() if accuracy.mean() > 0 else np.ones_like(accuracy)
    return {t: r(w) for t, w in zip(table.techniques, scaled)}


def load(bags: list[Path], techniques: list[str], k_max: int, progress: bool) -> BallotTable:
    from vpr_msgs_py.bags import topics_of
    from vpr_msgs_py.dataset import BALLOT_TOPIC

    for bag in bags:
        if not bag.exists():
            raise EvaluationError(f"{bag} does not exist")
    with_ballots = [b for b in bags if BALLOT_TOPIC in topics_of(b)]
    if with_ballots:
        table = load_ballot_bags(with_ballots, k_max)
        return table.select(techniques) if techniques else table
    if not techniques:
        raise EvaluationError(f"{bags[0]} holds no ballots: name image techniques to run with --techniques (hog,sad,...)")
    return compute_ballots(bags[0], techniques, k_max, progress)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vpr-evaluate", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("bags", nargs="+", type=Path)
    parser.add_argument("--rules", default=",".join(PAPER_RULES), help=f"comma-separated, or 'all' ({', '.join(RULES)})")
    parser.add_argument("--techniques", default="", help="ballots to use (default: all in the bags)")
    parser.add_argument("--top-k", default="5", help="K, or several: 1,5,10,20")
    parser.add_argument("--tie-break", default="total,id")
    parser.add_argument("--out", type=Path, default=Path("reports/evaluation"))
    parser.add_argument("--calibrate", action="store_true")
    parser.add_argument("--weights-out", type=Path, default=None, help="where --calibrate writes weights (default OUT/weights.yaml)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    rules = list(RULES) if args.rules == "all" else [x for x in args.rules.split(",") if x]
    unknown = [x for x in rules if x not in RULES]
    try:
        if unknown:
            raise EvaluationError(f"unknown rule(s) {unknown}; valid rules: {', '.join(RULES)}")
        ks = sorted({int(k) for k in args.top_k.split(",")})
        if not ks or ks[0] < 1:
            raise EvaluationError("--top-k takes positive integers, e.g. 1,5,10,20")
        table = load(args.bags, [t for t in args.techniques.split(",") if t], max(ks), not args.quiet)
        for warning in table.warnings[:10]:
            print(f"vpr-evaluate: warning: {warning}", file=sys.stderr)
        if table.truth is None:
            print(f"vpr-evaluate: warning: {', '.join(map(str, args.bags))} carry no ground truth; "
                  "the report has no accuracy figures", file=sys.stderr)
        summary, rows = evaluate(table, rules, ks, args.tie_break, progress=not args.quiet)
        extra = {}
        if args.calibrate:
            if table.truth is None:
                raise EvaluationError("--calibrate needs ground truth in the bags")
            learn, held = np.arange(0, len(table.stamps), 2), np.arange(1, len(table.stamps), 2)
            weights = learn_weights(table, learn)
            plain, _ = evaluate(table, rules, ks, args.tie_break, frames=held)
            weighted, _ = evaluate(table, rules, ks, args.tie_break, weights=weights, frames=held)
            extra["calibration"] = {"weights": weights, "learned_on": "even queries", "measured_on": "odd queries",
                                    "held_out": [{"rule": rule, "k": k, "unweighted": plain["by_k"][str(k)]["rules"][rule]["accuracy"],
                                                  "weighted": weighted["by_k"][str(k)]["rules"][rule]["accuracy"]}
                                                 for k in ks for rule in rules]}
        out = write_report(args.out, summary, rows, extra)
        if args.calibrate:
            target = args.weights_out or out / "weights.yaml"
            write_weights(target, extra["calibration"]["weights"], "vpr-evaluate --calibrate: top-1 accuracy on even queries, mean 1")
            print(f"vpr-evaluate: weights written to {target} (voter: -p weights:={target})")
    except (EvaluationError, BagError) as error:
        print(f"vpr-evaluate: {error}", file=sys.stderr)
        return 1
    print(f"vpr-evaluate: report written to {out}/ (summary.md, report.json, decisions.csv, figures)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
