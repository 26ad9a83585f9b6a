"""`vpr-evaluate BAG... [--rules ...] [--techniques ...] [--top-k 1,5,10,20] [--tie-break ...] [--out DIR]`

Replays ballots bags (or runs image techniques in-process on a dataset bag), applies each rule with
the batch API (the same code as the live voter), and writes the report (see `report`).
`--map MAP_BAG`: the image techniques run on a query bag's frames against this map's references; with
poses in the map and the queries (/vpr/query/pose), the report adds localisation metrics (`localisation`).
`--calibrate` learns per-technique weights on the calibration frames of `--split` (default blocks: the
first half of the frames) and reports the weighted and unweighted rules on the held-out ones, and writes
the weights file the voter accepts (and the probability calibration, learnt on the same split, see
`stages`); `--calibration FILE` applies a calibration learnt on another run.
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vpr_msgs_py.bags import BagError, PartialBagError, ShortReads
from vpr_voter.evaluation import across, datasets, figures, localisation, stages
from vpr_voter.evaluation.ballots import BallotTable
from vpr_voter.evaluation.compute import parse_params
from vpr_voter.evaluation.errors import EvaluationError
from vpr_voter.evaluation.inputs import BagInput, read_bag
from vpr_voter.evaluation.metrics import RECALL_NS, correct_matches
from vpr_voter.evaluation.output import cannot_write, check_output
from vpr_voter.evaluation.report import damaged_input, evaluate, r, write_report
from vpr_voter.evaluation.selection import technique_weights
from vpr_voter.evaluation.splits import split_frames
from vpr_voter.voting.rules import PAPER_RULES, RULES
from vpr_voter.voting.vote import DEFAULT_FALLBACK_RULE, rules_to_compile, warm_up
from vpr_voter.voting.weights import write_weights


DEFAULT_K = 5


@dataclass(frozen=True)
class Options:
    """vpr-evaluate's options as `check` finds them: what the run evaluates and where it writes."""

    rules: list[str]
    fallback: str | None  # the rule deciding the frames a rule refuses (None: they stay undecided)
    ks: list[int]  # ascending
    out: Path  # the report folder (see `output.check_output`)
    weights_target: Path | None  # where --calibrate's weights go (None without --calibrate)
    techniques: list[str]
    params: dict[str, dict[str, Any]]
    cache_dir: str | None  # the descriptor cache (None: the default, "": none)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vpr-evaluate", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("bags", nargs="+", type=Path)
    p.add_argument("--rules", default=",".join(PAPER_RULES), help=f"comma-separated, or 'all' ({', '.join(RULES)})")
    p.add_argument("--techniques", default="", help="ballots to use (default: all in the bags)")
    p.add_argument("--top-k", default=None,
                   help=f"K, or several: 1,5,10,20; at most the ballots' length (default {DEFAULT_K}, or less when the ballots are shorter)")
    p.add_argument("--tie-break", default="total,id")
    p.add_argument("--fallback-rule", default=DEFAULT_FALLBACK_RULE,
                   help=f"decides the frames a rule refuses, as the voter's fallback_rule does (default "
                        f"{DEFAULT_FALLBACK_RULE}; 'none': they stay undecided); they are counted either way")
    p.add_argument("--out", type=Path, default=Path("reports/evaluation"),
                   help="report folder: new, empty, or an earlier report (replaced); anything else is refused")
    p.add_argument("--calibrate", action="store_true")
    p.add_argument("--weights-out", type=Path, default=None, help="where --calibrate writes weights (default OUT/weights.yaml)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--map", type=Path, default=None,
                   help="map bag: the references techniques run against, and the poses of localisation metrics")
    p.add_argument("--param", action="append", default=[], metavar="TECHNIQUE.NAME=VALUE",
                   help="an option of a technique run in-process, e.g. alexnet.weights=alexnet.pt (repeatable)")
    p.add_argument("--cache-dir", default="",
                   help="descriptor cache (default ~/.cache/vpr-ensemble/descriptors; 'none': no cache)")
    p.add_argument("--allow-partial", action="store_true",
                   help="evaluate a damaged bag on the messages that could be read (default: refused); the "
                        "report says how many of how many were read")
    stages.add_arguments(p)
    return p


def check_weights_target(weights_out: Path | None, out: Path) -> Path:
    """Where --calibrate writes its weights: OUT/weights.yaml by default; an outside folder must be writable."""
    target = out / "weights.yaml" if weights_out is None else weights_out.expanduser().resolve()
    if target.parent != out:
        if target.is_dir():
            raise EvaluationError(f"--weights-out {target} is a folder; name a file, e.g. {target / 'weights.yaml'}")
        if not target.parent.is_dir() or not os.access(target.parent, os.W_OK):
            raise EvaluationError(f"--weights-out {target}: {target.parent} is not a writable folder")
    return target


def check(args: argparse.Namespace) -> Options:
    """The options, or EvaluationError saying what to change; nothing is read or computed before this."""
    rules = list(RULES) if args.rules == "all" else [x for x in args.rules.split(",") if x]
    unknown = [x for x in rules if x not in RULES]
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
    techniques = [t for t in args.techniques.split(",") if t]
    params = parse_params(args.param, techniques)
    for bag in args.bags:
        if not bag.exists():
            raise EvaluationError(f"{bag} does not exist")
    return Options(rules, fallback, ks, out, weights_target, techniques, params,
                   {"": None, "none": ""}.get(args.cache_dir, args.cache_dir))


def read_inputs(args: argparse.Namespace, short_reads: ShortReads | None) -> dict[Path, BagInput]:
    """Every bag of the command line and the --map bag, each read once (`inputs.read_bag`)."""
    read: dict[Path, BagInput] = {}
    for path in [*args.bags, *([args.map] if args.map is not None else [])]:
        if path not in read:
            read[path] = read_bag(path, short_reads)
    return read


def calibration_entry(table: BallotTable, options: Options, ks: list[int], tie_break: str, split: str) -> dict[str, Any]:
    """--calibrate's report entry: the weights learnt on the calibration frames of `split`
    (`selection.technique_weights` of the top-1 answers to their on-map queries), and each rule's accuracy
    with and without them on the held-out frames."""
    learn, held = split_frames(len(table.stamps), split)
    learn = learn[table.on_map[learn]]
    truth = [table.truth[f] for f in learn]
    top1 = np.stack([correct_matches(table.ids[learn, n, 0], truth) for n in range(len(table.techniques))], axis=1)
    scaled = technique_weights(top1) if len(learn) else np.ones(len(table.techniques))
    weights = {t: r(w) for t, w in zip(table.techniques, scaled)}
    plain, _ = evaluate(table, options.rules, ks, tie_break, frames=held, fallback_rule=options.fallback)
    weighted, _ = evaluate(table, options.rules, ks, tie_break, weights=weights, frames=held,
                           fallback_rule=options.fallback)
    learned_on, measured_on = stages.SPLIT_NAMES[split]
    return {"weights": weights, "learned_on": learned_on, "measured_on": measured_on,
            "held_out": [{"rule": rule, "k": k, "unweighted": plain["by_k"][str(k)]["rules"][rule]["accuracy"],
                          "weighted": weighted["by_k"][str(k)]["rules"][rule]["accuracy"]}
                         for k in ks for rule in options.rules]}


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


def report_damage(table: BallotTable, short_reads: ShortReads | None, bags: Sequence[Path]) -> dict | None:
    """Warn of the damaged input the evaluation of `bags` went on with; its section of the report (or None)."""
    partial = [short for short in short_reads.per_bag() if short.bag in bags] if short_reads is not None else []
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


def warn_of(table: BallotTable, bags: Sequence[Path]) -> None:
    """The table's warnings (the first ten), and that `bags` carry no ground truth when they carry none."""
    for warning in table.warnings[:10]:
        print(f"vpr-evaluate: warning: {warning}", file=sys.stderr)
    if table.truth is None:
        print(f"vpr-evaluate: warning: {', '.join(map(str, bags))} carry no ground truth; "
              "the report has no accuracy figures", file=sys.stderr)


def evaluate_dataset(args: argparse.Namespace, options: Options, bags: Sequence[BagInput], map_bag: BagInput | None,
                     short_reads: ShortReads | None) -> tuple[Path, dict[str, float] | None]:
    """One dataset's report, written to `options.out`: its folder, and --calibrate's weights (None without)."""
    table = datasets.load(bags, options.techniques, max(options.ks), not args.quiet, strict=args.top_k is not None,
                          reference=map_bag, params=options.params, cache_dir=options.cache_dir,
                          depth=RECALL_NS[-1])  # full ballots: a technique's recall@N whatever K
    ks = options.ks
    if args.top_k is None and table.k < DEFAULT_K:
        print(f"vpr-evaluate: the ballots hold {table.k} ids: reporting K = {table.k} "
              f"(the default K = {DEFAULT_K} is beyond them)", file=sys.stderr)
        ks = [table.k]
    warn_of(table, args.bags)
    rules, fallback = options.rules, options.fallback
    calibrations = stages.check(args, table, rules, ks)  # refusals (--calibration's entries) before voting
    warm_up(rules_to_compile(rules, fallback))  # compile the kernels (or load them from numba's cache) first
    summary, rows = evaluate(table, rules, ks, args.tie_break, progress=not args.quiet, fallback_rule=fallback)
    extra: dict[str, Any] = {}
    posed = localisation.posed_run(bags, map_bag, table)
    located = localisation.for_report(posed, table, rows, ks)
    if located is not None:
        extra["localisation"] = located
    damage = report_damage(table, short_reads, [b.path for b in bags] + ([map_bag.path] if map_bag else []))
    if damage is not None:
        extra["damaged_input"] = damage
    writers = {}
    weights = None
    if args.calibrate:
        extra["calibration"] = calibration_entry(table, options, ks, args.tie_break, args.split)
        weights = extra["calibration"]["weights"]
        if options.weights_target.parent == options.out:  # inside the report: written with it, so the next run may replace it
            writers[options.weights_target.name] = lambda path: write_weights(path, weights, weights_comment(args.split))
    extra.update(stages.run(args, table, rules, ks, writers, rows, calibrations, posed))  # --sequence, probabilities, --select
    pose_figures = None if located is None else lambda folder, report: figures.write_localisation_figures(
        folder, report, localisation.figure_data(posed, table, rows, ks))  # the route and the error CDF
    return write_report(options.out, summary, rows, extra, writers, pose_figures), weights


def weights_comment(split: str) -> str:
    """The comment of --calibrate's weights file: what the weights are, learnt on which frames."""
    return f"vpr-evaluate --calibrate: top-1 accuracy on {stages.SPLIT_NAMES[split][0]}, mean 1"


def save_weights(weights: dict[str, float], target: Path, report: Path, split: str) -> None:
    """--calibrate's weights at `target` (already there when it lies in the report), and where they are."""
    if target.parent != report:
        try:
            write_weights(target, weights, weights_comment(split))
        except OSError as error:
            raise cannot_write(f"the weights {target} (the report {report} is written)", error) from error
    print(f"vpr-evaluate: weights written to {target} (voter: -p weights:={target})")


def failure_status(error: BaseException, out: Path, written: Path | None) -> int | None:
    """The exit status of a run that raised `error`, said on stderr: 130 for Ctrl-C, 2 for input the evaluator
    refuses; None for any other error (a bug: raised on)."""
    if caused_by(error, KeyboardInterrupt):
        said = f"the report is in {written}/" if written else f"{out} was not written"
        print(f"vpr-evaluate: interrupted; {said}", file=sys.stderr)
        return 130
    if not isinstance(error, (EvaluationError, BagError)):
        return None
    hint = ", or pass --allow-partial to evaluate the messages read" if caused_by(error, PartialBagError) else ""
    print(f"vpr-evaluate: {error}{hint}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    short_reads = ShortReads() if args.allow_partial else None
    written: Path | None = None  # the report folder, once it is in place
    try:
        options = check(args)
        read = read_inputs(args, short_reads)
        bags, map_bag = [read[p] for p in args.bags], (read[args.map] if args.map is not None else None)
        several = datasets.plan(bags, map_bag)
        if several:  # each dataset as if evaluated alone, with the same options, into its folder
            across.evaluate_several(args, several, lambda one, dataset: evaluate_dataset(
                one, check(one), [read[p] for p in dataset.bags], map_bag, short_reads))
            return 0
        written, weights = evaluate_dataset(args, options, bags, map_bag, short_reads)
        if weights is not None:
            save_weights(weights, options.weights_target, written, args.split)
    except BaseException as error:
        status = failure_status(error, args.out, written)
        if status is None:
            raise
        return status
    print(f"vpr-evaluate: report written to {written}/ (summary.md, report.json, decisions.csv, figures)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
