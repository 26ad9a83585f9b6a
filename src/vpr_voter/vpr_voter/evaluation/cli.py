"""`vpr-evaluate BAG... [--rules ...] [--techniques ...] [--top-k 1,5,10,20] [--tie-break ...] [--out DIR]`

Replays ballots bags (or runs image techniques in-process on a dataset bag), applies each rule with
the batch API (the same code as the live voter), and writes the report (see `report`).
`--map MAP_BAG`: the image techniques run on a query bag's frames against this map's references; with
poses in the map and the queries (/vpr/query/pose), the report adds localisation metrics (`localisation`).
`--calibrate` learns per-technique weights on the even-indexed queries and reports the weighted
and unweighted rules on the odd-indexed ones, and writes the weights file the voter accepts (and the
probability calibration, see `stages`); `--calibration FILE` applies a calibration learnt on another run.
Ground truth: an empty one is an off-map query, a negative (an answer to it is a false positive; accuracy
and recall count the on-map queries); a frame without a ground-truth message is in no figure.
Several bags of one dataset (the same reference set and frames) are combined: the techniques of
ballots bags, and the --techniques they lack computed on a dataset bag's images among them
(`--param technique.name=value` sets a technique's option; the reference descriptors come from the
descriptor cache, see `compute`). Bags of several datasets are evaluated each on its own, into
OUT/<dataset>/, with a cross-dataset summary at OUT/ (see `datasets`, `across`).
`--out` is checked before anything is computed: a new or empty folder, or an earlier report (it
holds the marker file .vpr-evaluate); the tool deletes nothing it did not write (see `output`).
Damaged input: a bag read short of its metadata's message counts is refused, or with `--allow-partial`
evaluated on what was read; JPEGs whose structure is broken are used as they decode; the report's
"Damaged input" section names both. A failed write (a full disk) and Ctrl-C (exit code 130) leave no
report and no staging folder.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagError, PartialBagError, ShortReads
from vpr_voter.evaluation import across, datasets, figures, localisation, stages
from vpr_voter.evaluation.ballots import BallotTable, EvaluationError, compute_ballots, load_ballot_bags
from vpr_voter.evaluation.compute import parse_params
from vpr_voter.evaluation.metrics import RECALL_NS, correct_matches
from vpr_voter.evaluation.output import cannot_write, check_output
from vpr_voter.evaluation.report import damaged_input, evaluate, r, write_report
from vpr_voter.voting.rules import PAPER_RULES, RULES
from vpr_voter.voting.vote import DEFAULT_FALLBACK_RULE, rules_to_compile, warm_up
from vpr_voter.voting.weights import write_weights


DEFAULT_K = 5
WEIGHTS_COMMENT = "vpr-evaluate --calibrate: top-1 accuracy on even queries, mean 1"


def learn_weights(table: BallotTable, frames: np.ndarray) -> dict[str, float]:
    """Each technique's weight: its top-1 accuracy on the on-map queries of `frames`, scaled so the weights
    average 1."""
    frames = frames[table.on_map[frames]]
    truth = [table.truth[f] for f in frames]
    accuracy = np.array([correct_matches(table.ids[frames, n, 0], truth).mean() if len(frames) else 0.0
                         for n in range(len(table.techniques))])
    scaled = accuracy / accuracy.mean() if accuracy.mean() > 0 else np.ones_like(accuracy)
    return {t: r(w) for t, w in zip(table.techniques, scaled)}


def check_weights_target(weights_out: Path | None, out: Path) -> Path:
    """Where --calibrate writes its weights: OUT/weights.yaml by default; an outside folder must be writable."""
    target = out / "weights.yaml" if weights_out is None else weights_out.expanduser().resolve()
    if target.parent != out:
        if target.is_dir():
            raise EvaluationError(f"--weights-out {target} is a folder; name a file, e.g. {target / 'weights.yaml'}")
        if not target.parent.is_dir() or not os.access(target.parent, os.W_OK):
            raise EvaluationError(f"--weights-out {target}: {target.parent} is not a writable folder")
    return target


def load(bags: list[Path], techniques: list[str], k_max: int, progress: bool, strict: bool = True,
         reference: Path | None = None, params: dict[str, dict] | None = None,
         cache_dir: str | Path | None = None, short_reads: ShortReads | None = None, depth: int = 0) -> BallotTable:
    """The ballots of ballots bags, or those of `techniques` run on a dataset or query bag against its own
    map or `reference`, a map bag (see `ballots`); with both, the named techniques the ballots lack are
    run on the dataset bag (see `datasets.load_mixed`). `short_reads`, `depth` (ids kept beyond K): see `ballots`."""
    from vpr_msgs_py.bags import topics_of
    from vpr_msgs_py.dataset import BALLOT_TOPIC

    for bag in bags:
        if not bag.exists():
            raise EvaluationError(f"{bag} does not exist")
    with_ballots = [b for b in bags if BALLOT_TOPIC in topics_of(b)]
    with_images = [b for b in bags if b not in with_ballots]
    if with_ballots:
        table = load_ballot_bags(with_ballots, k_max, strict, short_reads, depth)
        if with_images and techniques:
            return datasets.load_mixed(table, with_images[0], techniques, lambda bag, names: compute_ballots(
                bag, names, k_max, progress, strict, reference, params, cache_dir, short_reads=short_reads, depth=depth))
        return table.select(techniques) if techniques else table
    if not techniques:
        raise EvaluationError(f"{bags[0]} holds no ballots: name image techniques to run with --techniques (hog,sad,...)")
    return compute_ballots(bags[0], techniques, k_max, progress, strict, reference, params, cache_dir,
                           short_reads=short_reads, depth=depth)


def caused_by(error: BaseException, kind: type[BaseException]) -> BaseException | None:
    """`error` or the first exception of `kind` among its causes and contexts (numba's dispatcher, for one,
    turns a KeyboardInterrupt raised in a compiled call into a SystemError caused by it)."""
    seen: set[int] = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, kind):
            return error
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return None


def report_damage(table: BallotTable, short_reads: ShortReads | None) -> dict | None:
    """Warn of the damaged input the evaluation went on with; its section of the report (or None)."""
    partial = short_reads.per_bag() if short_reads is not None else []
    for short in partial:
        print(f"vpr-evaluate: warning: {short}; evaluated on the messages read (--allow-partial)", file=sys.stderr)
    images = table.damaged_images
    if images:
        more = f" and {len(images) - 20} more" if len(images) > 20 else ""
        names = ", ".join(image.name() for image in images[:20]) + more
        print(f"vpr-evaluate: warning: {len(images)} damaged images (broken JPEG structure, decoded with libjpeg's "
              f"gaps filled) were used as they decode: {names}; the report's \"Damaged input\" says what is broken",
              file=sys.stderr)
    return damaged_input(partial, images)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vpr-evaluate", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("bags", nargs="+", type=Path)
    parser.add_argument("--rules", default=",".join(PAPER_RULES), help=f"comma-separated, or 'all' ({', '.join(RULES)})")
    parser.add_argument("--techniques", default="", help="ballots to use (default: all in the bags)")
    parser.add_argument("--top-k", default=None,
                        help=f"K, or several: 1,5,10,20; at most the ballots' length (default {DEFAULT_K}, or less when the ballots are shorter)")
    parser.add_argument("--tie-break", default="total,id")
    parser.add_argument("--fallback-rule", default=DEFAULT_FALLBACK_RULE,
                        help=f"decides the frames a rule refuses, as the voter's fallback_rule does (default "
                             f"{DEFAULT_FALLBACK_RULE}; 'none': they stay undecided); they are counted either way")
    parser.add_argument("--out", type=Path, default=Path("reports/evaluation"),
                        help="report folder: new, empty, or an earlier report (replaced); anything else is refused")
    parser.add_argument("--calibrate", action="store_true")
    parser.add_argument("--weights-out", type=Path, default=None, help="where --calibrate writes weights (default OUT/weights.yaml)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--map", type=Path, default=None,
                        help="map bag: the references techniques run against, and the poses of localisation metrics")
    parser.add_argument("--param", action="append", default=[], metavar="TECHNIQUE.NAME=VALUE",
                        help="an option of a technique run in-process, e.g. alexnet.weights=alexnet.pt (repeatable)")
    parser.add_argument("--cache-dir", default="",
                        help="descriptor cache (default ~/.cache/vpr-ensemble/descriptors; 'none': no cache)")
    parser.add_argument("--allow-partial", action="store_true",
                        help="evaluate a damaged bag on the messages that could be read (default: refused); the "
                             "report says how many of how many were read")
    stages.add_arguments(parser)
    args = parser.parse_args(argv)
    short_reads = ShortReads() if args.allow_partial else None
    written: Path | None = None  # the report folder, once it is in place
    rules = list(RULES) if args.rules == "all" else [x for x in args.rules.split(",") if x]
    unknown = [x for x in rules if x not in RULES]
    try:
        fallback = None if args.fallback_rule == "none" else args.fallback_rule
        if fallback is not None and fallback not in RULES:
            unknown.append(fallback)
        if unknown:
            raise EvaluationError(f"unknown rule(s) {unknown}; valid rules: {', '.join(RULES)}")
        try:
            ks = sorted({int(k) for k in (args.top_k or str(DEFAULT_K)).split(",") if k.strip()})
        except ValueError:
            ks = []
        if not ks or ks[0] < 1:
            raise EvaluationError(f"--top-k takes positive integers, e.g. 1,5,10,20 (got {args.top_k!r})")
        out = check_output(args.out)
        weights_target = check_weights_target(args.weights_out, out) if args.calibrate else None
        if args.map is not None and not args.map.exists():
            raise EvaluationError(f"--map {args.map} does not exist")
        several = datasets.plan(args.bags, args.map, short_reads)
        if several:
            return across.evaluate_several(parser, args, several, main)
        techniques = [t for t in args.techniques.split(",") if t]
        table = load(args.bags, techniques, max(ks), not args.quiet, strict=args.top_k is not None, reference=args.map,
                     params=parse_params(args.param, techniques),
                     cache_dir={"": None, "none": ""}.get(args.cache_dir, args.cache_dir), short_reads=short_reads,
                     depth=RECALL_NS[-1])  # full ballots: a technique's recall@N whatever K
        if args.top_k is None and table.k < DEFAULT_K:
            print(f"vpr-evaluate: the ballots hold {table.k} ids: reporting K = {table.k} "
                  f"(the default K = {DEFAULT_K} is beyond them)", file=sys.stderr)
            ks = [table.k]
        for warning in table.warnings[:10]:
            print(f"vpr-evaluate: warning: {warning}", file=sys.stderr)
        if table.truth is None:
            print(f"vpr-evaluate: warning: {', '.join(map(str, args.bags))} carry no ground truth; "
                  "the report has no accuracy figures", file=sys.stderr)
        calibrations = stages.check(args, table, rules, ks)  # refusals (--calibration's entries) before voting
        warm_up(rules_to_compile(rules, fallback))  # compile the kernels (or load them from numba's cache) first
        summary, rows = evaluate(table, rules, ks, args.tie_break, progress=not args.quiet, fallback_rule=fallback)
        extra = {}
        posed = localisation.posed_run(args.bags, args.map, table, short_reads)
        located = localisation.for_report(posed, table, rows, ks)
        if located is not None:
            extra["localisation"] = located
        damage = report_damage(table, short_reads)
        if damage is not None:
            extra["damaged_input"] = damage
        if args.calibrate:
            if table.truth is None:
                raise EvaluationError("--calibrate needs ground truth in the bags")
            learn, held = np.arange(0, len(table.stamps), 2), np.arange(1, len(table.stamps), 2)
            weights = learn_weights(table, learn)
            plain, _ = evaluate(table, rules, ks, args.tie_break, frames=held, fallback_rule=fallback)
            weighted, _ = evaluate(table, rules, ks, args.tie_break, weights=weights, frames=held, fallback_rule=fallback)
            extra["calibration"] = {"weights": weights, "learned_on": "even queries", "measured_on": "odd queries",
                                    "held_out": [{"rule": rule, "k": k, "unweighted": plain["by_k"][str(k)]["rules"][rule]["accuracy"],
                                                  "weighted": weighted["by_k"][str(k)]["rules"][rule]["accuracy"]}
                                                 for k in ks for rule in rules]}
        writers = {}
        if args.calibrate:
            weights = extra["calibration"]["weights"]
            write = lambda path: write_weights(path, weights, WEIGHTS_COMMENT)  # noqa: E731
            if weights_target.parent == out:  # inside the report: written with it, so the next run may replace it
                writers[weights_target.name] = write
        extra.update(stages.run(args, table, rules, ks, writers, rows, calibrations, posed))  # --sequence, probabilities, --select
        pose_figures = None if located is None else lambda folder, report: figures.write_localisation_figures(
            folder, report, localisation.figure_data(posed, table, rows, ks))  # the route and the error CDF
        out = written = write_report(out, summary, rows, extra, writers, pose_figures)
        if args.calibrate:
            if weights_target.parent != out:
                try:
                    write(weights_target)
                except OSError as error:
                    raise cannot_write(f"the weights {weights_target} (the report {out} is written)", error) from error
            print(f"vpr-evaluate: weights written to {weights_target} (voter: -p weights:={weights_target})")
    except BaseException as error:
        if caused_by(error, KeyboardInterrupt):
            said = f"the report is in {written}/" if written else f"{args.out} was not written"
            print(f"vpr-evaluate: interrupted; {said}", file=sys.stderr)
            return 130
        if not isinstance(error, (EvaluationError, BagError)):
            raise
        hint = ", or pass --allow-partial to evaluate the messages read" if caused_by(error, PartialBagError) else ""
        print(f"vpr-evaluate: {error}{hint}", file=sys.stderr)
        return 2
    print(f"vpr-evaluate: report written to {out}/ (summary.md, report.json, decisions.csv, figures)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
