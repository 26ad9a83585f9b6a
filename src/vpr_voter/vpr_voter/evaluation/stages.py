"""The evaluator's stages beyond frame-by-frame voting: the sequence stage (`--sequence`), the
probability calibration (`--calibrate` learns one, `--calibration FILE` applies one learnt on another
run) and the chosen ensemble (`--select`); their report entries (report.json keys `sequence`,
`probability_calibration`, `selection`), decisions.csv's stage and probability columns, Markdown
sections and figures.

Splits (`--split`): `blocks` (default) learns on the first half of the frames and reports on the
second; `interleaved` on even and odd frames (see `splits.split_frames`). Nothing is tuned on
the split reported. The sequence stage runs over the whole stream (as live: causal, its window may
reach back across the split's border, by the ballots only, never by their truth).
Figures are those of the labelled frames (`decisions.decision_figures`): an off-map query (an empty
ground truth) is a negative, a frame without a ground-truth message has none. `--calibration FILE`
relearns nothing: each rule, K and the run's stage takes the file's entry for them
(`calibration.load_calibration`), measured on every labelled frame; decisions.csv's `probability` is
that entry's probability of the run's decision (with `--calibrate`: of the held-out frames only).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np

from vpr_msgs_py.markdown import pipe_table
from vpr_voter.evaluation.ballots import BallotTable, EvaluationError
from vpr_voter.evaluation.calibrate import fit_calibration
from vpr_voter.evaluation.decisions import decision_figures
from vpr_voter.evaluation.localisation import PosedRun, fit_position_scale
from vpr_voter.evaluation.metrics import correct_matches
from vpr_voter.evaluation.reliability import reliability
from vpr_voter.evaluation.selection import SelectionError, select_ensemble, write_voter_parameters
from vpr_voter.evaluation.splits import split_frames
from vpr_voter.stages.calibration import (METHODS, Calibration, CalibrationError, batch_evidence, load_calibration,
                                          write_calibrations)
from vpr_voter.stages.raw_confidence import published_confidence
from vpr_voter.stages.sequence import SEQUENCE_STAGES, SequenceError, SequenceSettings, sequence_batch
from vpr_voter.voting.rules import PAPER_RULES
from vpr_voter.voting.vote import vote_batch

DIGITS = 6
SWEEP = (1, 2, 3, 5, 10, 20)
SPLIT_NAMES = {"blocks": ("the first half of the frames", "the second half"),
               "interleaved": ("even frames", "odd frames")}
CALIBRATION_FILE = "calibration.json"
SELECTION_FILE = "ensemble.yaml"
SETTING_HELP = {"sequence_length": "L, frames of the path search", "velocity_min": "reference places per frame",
                "velocity_max": "reference places per frame", "hmm_band": "+-places of the hmm's transition",
                "hmm_floor": "the hmm's emission of an unlisted place (the fused winner's: 1 + floor); default %(default)s"}


def r(x: float) -> float:
    return round(float(x), DIGITS)


def setting_fields() -> list[dataclasses.Field]:
    """The sequence stage's settings beyond its name: each one an option --NAME-WITH-DASHES."""
    return [f for f in dataclasses.fields(SequenceSettings) if f.name != "sequence"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The stages' options of vpr-evaluate; one per `SequenceSettings` field, its default the dataclass's."""
    d = SequenceSettings()
    group = parser.add_argument_group("sequence stage, calibration and selection")
    group.add_argument("--sequence", default="none", choices=SEQUENCE_STAGES,
                       help="sequence stage after the rule: path (SeqSLAM-style) or hmm (default none)")
    for f in setting_fields():
        default = getattr(d, f.name)
        kind = (lambda text: text.strip().lower() in ("1", "true", "yes")) if isinstance(default, bool) else type(default)
        group.add_argument("--" + f.name.replace("_", "-"), type=kind, default=default,
                           help=SETTING_HELP.get(f.name, f"the voter's {f.name} (default %(default)s)"))
        if f.name == "sequence_length":
            group.add_argument("--sequence-sweep", default=",".join(map(str, SWEEP)),
                               help="the path stage's L values of the report's sweep ('' for none)")
    group.add_argument("--split", default="blocks", choices=tuple(SPLIT_NAMES),
                       help="calibration/held-out split of --calibrate's probabilities and of --select")
    group.add_argument("--calibration-method", default="logistic", choices=METHODS)
    group.add_argument("--calibration", type=Path, default=None, metavar="FILE",
                       help="apply a calibration.json of an earlier --calibrate (nothing relearnt): ECE, reliability "
                            "and recall at 99%% precision of its probabilities on this run")
    group.add_argument("--select", action="store_true",
                       help="search technique subsets x rules x K x sequence stage on the calibration split; writes "
                            "OUT/ensemble.yaml")
    group.add_argument("--select-weights", action="store_true", help="--select also tries accuracy weights")
    group.add_argument("--select-stages", default=",".join(SEQUENCE_STAGES),
                       help="the sequence stages --select tries, with the --sequence-* / --hmm-* settings "
                            "(default %(default)s)")


def sequence_settings(args: argparse.Namespace, length: int | None = None, stage: str | None = None) -> SequenceSettings:
    values = {f.name: getattr(args, f.name) for f in setting_fields()}
    if length is not None:
        values["sequence_length"] = length
    try:
        return SequenceSettings(args.sequence if stage is None else stage, **values)
    except SequenceError as error:
        raise EvaluationError(f"--sequence: {error}") from None


def places_of(table: BallotTable) -> int:
    return int(table.reference_count) or int(table.ids.max(initial=0)) + 1


def check(args: argparse.Namespace, table: BallotTable, rules: list[str], ks: list[int]) -> dict[tuple[str, int], Calibration]:
    """Refusals before any voting: the stages' options, and the --calibration file's entries for each rule
    and K at the run's stage ({(rule, K): calibration}; empty without --calibration)."""
    settings = sequence_settings(args)
    for stage in select_stages(args):
        sequence_settings(args, stage=stage)
    if args.calibrate and args.calibration is not None:
        raise EvaluationError("--calibrate learns a calibration and --calibration FILE applies one: use one of them")
    wants = settings.enabled or args.calibrate or args.select or args.calibration is not None
    if wants and table.truth is None:
        raise EvaluationError("--sequence, --calibrate, --calibration and --select need ground truth in the bags")
    if args.calibration is None:
        return {}
    calibrations = {}
    for k in ks:
        for rule in rules:
            try:
                calibrations[rule, k] = load_calibration(args.calibration, rule=rule, sequence=settings.sequence, k=k)
            except CalibrationError as error:
                raise EvaluationError(f"--calibration {error}") from None
    for (rule, k), calibration in calibrations.items():
        for difference in calibration.differences(settings_json(settings), table.techniques):
            print(f"vpr-evaluate: warning: --calibration {args.calibration} ({rule}, K = {k}): {difference}",
                  file=sys.stderr)
    return calibrations


def select_stages(args: argparse.Namespace) -> list[str]:
    stages = [x.strip() for x in args.select_stages.split(",") if x.strip()]
    unknown = [x for x in stages if x not in SEQUENCE_STAGES]
    if not stages or unknown:
        raise EvaluationError(f"--select-stages {args.select_stages!r}: name stages among {', '.join(SEQUENCE_STAGES)}")
    return list(dict.fromkeys(stages))


def run(args: argparse.Namespace, table: BallotTable, rules: list[str], ks: list[int],
        writers: dict[str, Callable[[Path], None]], rows: list[dict[str, Any]] | None = None,
        calibrations: dict[tuple[str, int], Calibration] | None = None, posed: PosedRun | None = None) -> dict[str, Any]:
    """The report entries the options ask for; adds the files they write to `writers` and fills the
    stage and probability columns of `rows` (the evaluator's decisions.csv rows); `calibrations`: `check`'s;
    `posed`: the run's poses (`localisation.posed_run`), from which --calibrate learns the position scale."""
    extra: dict[str, Any] = {}
    calibrations = check(args, table, rules, ks) if calibrations is None else calibrations
    settings = sequence_settings(args)
    runs = Decisions(table, args.tie_break)
    by_rule: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for row in rows or []:
        by_rule.setdefault((int(row["k"]), row["rule"]), []).append(row)
    if settings.enabled:
        sweep = [int(x) for x in args.sequence_sweep.split(",") if x.strip()] if settings.sequence == "path" else []
        extra["sequence"] = sequence_entry(runs, rules, ks, settings, [sequence_settings(args, length) for length in sweep])
        for (k, rule), mine in by_rule.items():
            stage, truth = runs.staged(rule, k, settings), table.truth
            for row in mine:
                f = row["frame"]
                row.update(stage=settings.sequence, stage_reference_id=int(stage.winners[f]), stage_confidence=r(stage.confidence[f]),
                           stage_correct=int(int(stage.winners[f]) in truth[f]) if table.labelled[f] else "")
    probabilities: dict[tuple[str, int], np.ndarray] = {}
    if args.calibrate:
        entry, learned = calibration_entry(runs, rules, ks, settings, args.split, args.calibration_method, probabilities,
                                           posed)
        extra["probability_calibration"] = entry
        comment = f"vpr-evaluate --calibrate: learned on {entry['learned_on']} of {table.reference_set}"
        writers[CALIBRATION_FILE] = lambda path: write_calibrations(path, learned, comment)
    if calibrations:
        extra["probability_calibration"] = applied_entry(runs, calibrations, settings, args.calibration, probabilities)
    for (rule, k), probability in probabilities.items():
        for row in by_rule.get((k, rule), []):
            row["probability"] = "" if np.isnan(probability[row["frame"]]) else r(probability[row["frame"]])
    if args.select:
        stages = [sequence_settings(args, stage=stage) for stage in select_stages(args)]
        entry, selection = selection_entry(table, ks, args.split, args.select_weights, args.tie_break, stages)
        extra["selection"] = entry
        learned_on, measured_on = SPLIT_NAMES[args.split]
        writers[SELECTION_FILE] = lambda path: write_voter_parameters(path, selection, learned_on, measured_on)
        print(f"vpr-evaluate: --select searched {selection.searched} configurations in {selection.seconds:.1f} s",
              file=sys.stderr)
    return extra


class Decisions:
    """Each rule's batch decisions at each K over every frame, and the sequence stage's after them,
    computed once."""

    def __init__(self, table: BallotTable, tie_break: str | None):
        self.table, self.tie_break, self.places = table, tie_break, places_of(table)
        self._voted: dict[tuple[str, int], Any] = {}
        self._staged: dict[tuple[str, int, SequenceSettings], Any] = {}

    def voted(self, rule: str, k: int):
        if (rule, k) not in self._voted:
            ids, scores = self.table.top(k)
            self._voted[rule, k] = vote_batch(rule, ids, scores, tie_break=self.tie_break)  # refused: no decision
        return self._voted[rule, k]

    def staged(self, rule: str, k: int, settings: SequenceSettings):
        """The stage's `SequenceBatch` after the rule (None for sequence none)."""
        if not settings.enabled:
            return None
        if (rule, k, settings) not in self._staged:
            result = self.voted(rule, k)
            self._staged[rule, k, settings] = sequence_batch(settings, result.ranking, result.scores, places=self.places)
        return self._staged[rule, k, settings]

    def final(self, rule: str, k: int, settings: SequenceSettings) -> tuple[np.ndarray, np.ndarray]:
        """(winners, own confidence) of the decision published: the stage's when one runs, else the rule's
        (one ballot's margin where one ballot decided the frame, as the live voter publishes it)."""
        stage = self.staged(rule, k, settings)
        result = self.voted(rule, k)
        if stage is not None:
            return stage.winners, stage.confidence
        return result.winners, published_confidence(result.confidence, result.winners, *self.table.top(k))

    def figures(self, winners: np.ndarray, confidence: np.ndarray, ranking: np.ndarray,
                frames: np.ndarray | None = None) -> dict[str, Any]:
        """`decisions.decision_figures` of the labelled frames among `frames` (default all)."""
        table = self.table
        frames = np.arange(len(table.stamps)) if frames is None else np.asarray(frames)
        frames = frames[table.labelled[frames]]
        truth = [table.truth[f] for f in frames]
        return decision_figures(winners[frames], confidence[frames], ranking[frames],
                                correct_matches(winners[frames], truth), truth, table.off_map[frames])


def sequence_entry(runs: Decisions, rules: list[str], ks: list[int], settings: SequenceSettings,
                   sweep: list[SequenceSettings]) -> dict[str, Any]:
    """Each rule at each K followed by the stage: the figures of the stage's answers (accuracy, PR,
    recall at 99% precision, R@N, off-map answers) beside the frame-by-frame accuracy; the path stage's
    accuracy over the sweep's lengths."""
    entry: dict[str, Any] = {"settings": settings_json(settings), "by_k": {},
                             "sweep": {"lengths": [s.sequence_length for s in sweep], "by_k": {}}}
    for k in ks:
        rules_entry, sweep_entry = {}, {}
        for rule in rules:
            result, stage = runs.voted(rule, k), runs.staged(rule, k, settings)
            figures = runs.figures(stage.winners, stage.confidence, stage.ranking)
            figures.pop("pr_curve")
            rules_entry[rule] = dict(figures, frame_accuracy=runs.figures(result.winners, result.confidence,
                                                                          result.ranking)["accuracy"])
            sweep_entry[rule] = {str(s.sequence_length): runs.figures(*runs.final(rule, k, s),
                                                                      runs.staged(rule, k, s).ranking)["accuracy"]
                                 for s in sweep}
        entry["by_k"][str(k)] = {"rules": rules_entry}
        if sweep:
            entry["sweep"]["by_k"][str(k)] = sweep_entry
    return entry


def settings_json(settings: SequenceSettings) -> dict[str, Any]:
    """Every setting of the stage by its name (the voter's parameters of the same names)."""
    return dataclasses.asdict(settings)


def measures(runs: Decisions, confidence: np.ndarray, winners: np.ndarray, frames: np.ndarray) -> dict[str, Any]:
    """A confidence's calibration measures on the labelled `frames`: `reliability.reliability`'s bins and
    ECE (every labelled frame; an off-map query's decision is wrong), with AUC-PR and recall at 100% / 99%
    precision over the on-map queries (`decisions.decision_figures`) and the off-map queries answered."""
    table = runs.table
    frames = frames[table.labelled[frames]]
    hits = correct_matches(winners[frames], [table.truth[f] for f in frames])
    out = reliability(confidence[frames], hits).to_json(DIGITS)
    figures = runs.figures(winners, confidence, np.asarray(winners)[:, None], frames)
    out.update({key: figures[key] for key in ("auc_pr", "recall_at_100_precision", "recall_at_99_precision", "off_map")})
    return out


def calibration_entry(runs: Decisions, rules: list[str], ks: list[int], settings: SequenceSettings, split: str,
                      method: str, probabilities: dict[tuple[str, int], np.ndarray],
                      posed: PosedRun | None = None) -> tuple[dict[str, Any], list]:
    """The probability calibration of each rule at each K (and after the sequence stage when one runs):
    learned on the labelled frames of the calibration split, measured on those of the held-out one before
    (the rule's or the stage's own confidence) and after. `probabilities` receives, per (rule, K), the
    held-out frames' probabilities of the run's decision (NaN elsewhere). With `posed` (the run's poses),
    each calibration also carries the position scale of its correct decisions on the calibration split
    (`localisation.fit_position_scale`), the voter's pose covariance for a right decision."""
    table = runs.table
    learn, held = split_frames(len(table.stamps), split)
    learn, held = learn[table.labelled[learn]], held[table.labelled[held]]
    if not len(learn) or not len(held):
        raise EvaluationError("--calibrate needs at least two frames with ground truth (one on each split)")
    learned_on, measured_on = SPLIT_NAMES[split]
    stages = [SequenceSettings()] + ([settings] if settings.enabled else [])
    entries, calibrations = [], []
    for k in ks:
        ids, _ = table.top(k)
        for rule in rules:
            result = runs.voted(rule, k)
            for stage_settings in stages:
                stage = runs.staged(rule, k, stage_settings)
                winners, own = runs.final(rule, k, stage_settings)
                hits = correct_matches(winners, table.truth)
                evidence = batch_evidence(result, ids, stage)
                configuration = {"rule": rule, "k": int(k), "sequence": stage_settings.sequence,
                                 "techniques": list(table.techniques), "reference_set": table.reference_set,
                                 "learned_on": learned_on}
                if stage_settings.enabled:
                    configuration["sequence_settings"] = settings_json(stage_settings)
                fitted = learn[winners[learn] >= 0]
                calibration = fit_calibration(evidence[fitted], hits[fitted], method, configuration)
                if posed is not None:
                    scale = fit_position_scale(winners, np.isin(np.arange(len(winners)), fitted) & hits, posed)
                    calibration = dataclasses.replace(calibration, position_scale=scale) if scale else calibration
                calibrations.append(calibration)
                probability = np.where(winners >= 0, calibration.probabilities(evidence), 0.0)
                if stage_settings.sequence == settings.sequence:
                    probabilities[rule, k] = np.where(np.isin(np.arange(len(winners)), held), probability, np.nan)
                figures = runs.figures(winners, own, np.asarray(winners)[:, None], held)
                entries.append({"rule": rule, "k": int(k), "sequence": stage_settings.sequence,
                                "accuracy": figures["accuracy"], "map": calibration.describe(),
                                "before": measures(runs, own, winners, held),
                                "after": measures(runs, probability, winners, held)})
    return {"method": method, "split": split, "learned_on": learned_on, "measured_on": measured_on,
            "file": CALIBRATION_FILE, "entries": entries}, calibrations


def applied_entry(runs: Decisions, calibrations: dict[tuple[str, int], Calibration], settings: SequenceSettings,
                  path: Path, probabilities: dict[tuple[str, int], np.ndarray]) -> dict[str, Any]:
    """--calibration FILE: each rule at each K (after the run's stage) with the file's calibration for
    them, nothing relearnt, measured on every labelled frame before (its own confidence) and after;
    `probabilities` receives each (rule, K)'s probabilities of every frame's decision."""
    table = runs.table
    every = np.arange(len(table.stamps))
    entries, learned_on = [], set()
    for (rule, k), calibration in calibrations.items():
        ids, _ = table.top(k)
        winners, own = runs.final(rule, k, settings)
        evidence = batch_evidence(runs.voted(rule, k), ids, runs.staged(rule, k, settings))
        probability = probabilities[rule, k] = np.where(winners >= 0, calibration.probabilities(evidence), 0.0)
        learned_on.add(str(calibration.configuration.get("learned_on", "another run")))
        entries.append({"rule": rule, "k": int(k), "sequence": settings.sequence,
                        "accuracy": runs.figures(winners, own, np.asarray(winners)[:, None])["accuracy"],
                        "map": calibration.describe(), "before": measures(runs, own, winners, every),
                        "after": measures(runs, probability, winners, every)})
    return {"method": ", ".join(sorted({c.method for c in calibrations.values()})), "applied": str(path),
            "learned_on": f"{', '.join(sorted(learned_on))} of another run ({path.name})",
            "measured_on": "every frame of this run (nothing relearnt)", "file": str(path), "entries": entries}


def selection_entry(table: BallotTable, ks: list[int], split: str, weighted: bool, tie_break: str | None,
                    stages: list[SequenceSettings]) -> tuple[dict[str, Any], Any]:
    """--select over the on-map queries of each split (an off-map query has no correct answer to count;
    the sequence stages run over the whole stream)."""
    learn, held = split_frames(len(table.stamps), split)
    learn, held = learn[table.on_map[learn]], held[table.on_map[held]]
    learned_on, measured_on = SPLIT_NAMES[split]
    try:
        selection = select_ensemble(table.ids, table.scores, table.truth, table.techniques, learn, held, list(PAPER_RULES),
                                    ks, weighted=weighted, tie_break=tie_break, paper_rules=PAPER_RULES,
                                    stages=stages, reference_count=places_of(table))
    except SelectionError as error:
        raise EvaluationError(f"--select: {error}") from None
    entry = dict(selection.to_json(DIGITS), split=split, learned_on=learned_on, measured_on=measured_on,
                 rules=list(PAPER_RULES), ks=list(ks), weighted=weighted, stages=[s.sequence for s in stages],
                 file=SELECTION_FILE)
    return entry, selection


# ---- Markdown and figures ----

def markdown(report: dict[str, Any]) -> list[str]:
    """summary.md's sections for the stages in `report` (none: no lines)."""
    lines: list[str] = []
    if "sequence" in report:
        s = report["sequence"]
        st = SequenceSettings(**s["settings"])  # a setting the report lacks: the stage's default
        least, largest = st.hmm_steps()
        what = (f"path, L = {st.sequence_length}, velocities {st.velocity_min:g}..{st.velocity_max:g} "
                f"in {st.velocity_steps} steps" if st.sequence == "path"
                else f"hmm, band +-{st.hmm_band}, floor {st.hmm_floor:g}, steps centred on "
                     f"{(least + largest) // 2} place(s) per frame")
        lines += [f"## Sequence stage ({what})", "", "Causal: a frame's answer uses that frame and earlier ones only.", ""]
        rows = []
        for k, entry in s["by_k"].items():
            for rule, e in entry["rules"].items():
                off = f"{e['off_map']['answered']:.3f} of {e['off_map']['queries']}" if e["off_map"]["queries"] else "-"
                rows.append([rule, k, f"{e['frame_accuracy']:.3f}", f"{e['accuracy']:.3f}", f"{e['auc_pr']:.3f}",
                             f"{e['recall_at_100_precision']:.3f}", f"{e['recall_at_99_precision']:.3f}",
                             f"{e['recall_at_n']['5']:.3f}", off])
        lines += pipe_table(["rule", "K", "frame by frame", "sequence", "AUC-PR", "recall @ 100% precision",
                             "recall @ 99% precision", "R@5", "off-map answered"], rows, "l" + "r" * 8) + [""]
        if s["sweep"]["lengths"]:
            lengths = s["sweep"]["lengths"]
            lines += ["Accuracy over the sequence length L:", ""]
            lines += pipe_table(["rule", "K", *(f"L = {n}" for n in lengths)],
                                ([rule, k, *(f"{row[str(n)]:.3f}" for n in lengths)]
                                 for k, entry in s["sweep"]["by_k"].items() for rule, row in entry.items()),
                                "l" + "r" * (len(lengths) + 1))
            lines += [""] + [f"![sequence-k{k}.png](sequence-k{k}.png)" for k in s["sweep"]["by_k"]] + [""]
    if "probability_calibration" in report:
        c = report["probability_calibration"]
        lines += [f"## Calibrated confidence ({c['method']}; learned on {c['learned_on']}, measured on {c['measured_on']})", "",
                  f"Before: the rule's (or the sequence stage's) own confidence; after: the calibrated probability "
                  f"(`{c['file']}`, voter: `-p calibration:=FILE`). ECE over 10 equal bins.", ""]
        rows = [[e["rule"], str(e["k"]), e["sequence"], f"{e['accuracy']:.3f}",
                 *(f"{x[name]:.3f}" for name in ("ece", "auc_pr", "recall_at_100_precision", "recall_at_99_precision")
                   for x in (e["before"], e["after"]))] for e in c["entries"]]
        lines += pipe_table(["rule", "K", "sequence", "accuracy", "ECE before", "ECE after", "AUC-PR before", "after",
                             "R @ 100% P before", "after", "R @ 99% P before", "after"], rows, "lrl" + "r" * 9)
        lines += [""] + [f"![reliability-k{k}.png](reliability-k{k}.png)" for k in sorted({e["k"] for e in c["entries"]})] + [""]
    if "selection" in report:
        s = report["selection"]
        best = s["best"]
        label = f"{best['rule']}, K = {best['k']}, {' + '.join(best['techniques'])}"
        if "weights" in best:
            label += " (weighted)"
        if best.get("sequence", "none") != "none":
            label += f", sequence {best['sequence']}"
        lines += [f"## Selection (searched on {s['learned_on']}, measured on {s['measured_on']})", "",
                  f"{s['searched']} configurations (technique subsets x {', '.join(s['rules'])} x K = "
                  f"{', '.join(map(str, s['ks']))}{' x weights' if s['weighted'] else ''} x sequence stage "
                  f"{', '.join(s.get('stages', ['none']))}); the voter's parameters: "
                  f"`{s['file']}` (`vpr-voter --ros-args --params-file {s['file']}`).", ""]
        rows = [[f"selected: {label} (calibration split {s['learn_accuracy']:.3f})", f"{s['held_out_accuracy']:.3f}"],
                [f"best single technique: {s['best_single']['name']}", f"{s['best_single']['accuracy']:.3f}"],
                *([f"{rule}, all techniques, K = {best['k']}", f"{acc:.3f}"] for rule, acc in s["paper_rules"].items())]
        top = s.get("top")
        if top and (top["techniques"], top["rule"], top["k"]) != (best["techniques"], best["rule"], best["k"]):
            rows.append([f"highest on the calibration split: {top['rule']}, K = {top['k']}, {' + '.join(top['techniques'])}"
                         f" ({top['learn_accuracy']:.3f}; not chosen: a simpler one is within noise)",
                         f"{top['held_out_accuracy']:.3f}"])
        rows.append(["oracle bound (some technique's top-1 correct)", f"{s['oracle']:.3f}"])
        lines += pipe_table(["configuration", "held-out accuracy"], rows, "lr") + ["",
                  f"The choice is the simplest configuration within one standard error ({s.get('noise', 0):.3f}, from "
                  f"{s.get('folds', 0)} contiguous blocks of the calibration split) of the highest score there: a single "
                  "technique or a rule over all techniques first, else the fewest techniques; without a sequence "
                  "stage before with one.", "",
                  f"The selection closes {s['share_of_gap']:.2f} of the gap from the best single technique to the oracle.", ""]
    return lines


def write_figures(folder: Path, report: dict[str, Any]) -> list[str]:
    """Reliability diagrams (`reliability-kK.png`) and the sequence sweep (`sequence-kK.png`)."""
    if "probability_calibration" not in report and not report.get("sequence", {}).get("sweep", {}).get("lengths"):
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    if "probability_calibration" in report:
        entries = report["probability_calibration"]["entries"]
        for k in sorted({e["k"] for e in entries}):
            fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharey=True)
            for ax, when in zip(axes, ("before", "after")):
                ax.plot([0, 1], [0, 1], color="0.6", linestyle=":")
                for e in (e for e in entries if e["k"] == k):
                    bins = e[when]["bins"]
                    points = [(c, a) for c, a in zip(bins["confidence"], bins["accuracy"]) if c is not None]
                    if points:
                        label = e["rule"] + ("" if e["sequence"] == "none" else f" + {e['sequence']}")
                        ax.plot(*zip(*points), marker="o", label=f"{label} (ECE {e[when]['ece']:.3f})")
                ax.set_xlabel("confidence (bin mean)")
                ax.set_title(f"{when} calibration, K = {k}")
                ax.legend(fontsize=7)
            axes[0].set_ylabel("share correct")
            fig.savefig(folder / f"reliability-k{k}.png", dpi=90, bbox_inches="tight")
            plt.close(fig)
            names.append(f"reliability-k{k}.png")
    sweep = report.get("sequence", {}).get("sweep", {})
    for k, entry in sweep.get("by_k", {}).items():
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for rule, row in entry.items():
            ax.plot(sweep["lengths"], [row[str(n)] for n in sweep["lengths"]], marker="o", label=rule)
        ax.set_xlabel("sequence length L (frames)")
        ax.set_ylabel("top-1 accuracy")
        ax.set_title(f"Path stage over L, K = {k}")
        ax.legend(fontsize=7)
        fig.savefig(folder / f"sequence-k{k}.png", dpi=90, bbox_inches="tight")
        plt.close(fig)
        names.append(f"sequence-k{k}.png")
    return names
