"""The evaluation report: every rule and technique at every K, written as JSON, CSV, PNG, Markdown and
HTML (report.html: summary.md with its figures embedded, one self-contained page; see `html`).

Written into a staging folder beside the output and renamed into place when complete (see `output`),
so a report is never left half-written and nothing the tool did not write is deleted. The JSON is
deterministic (sorted keys, rounded numbers, no times).
"""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from tqdm import tqdm

from vpr_msgs_py.bags import ShortRead
from vpr_msgs_py.markdown import pipe_table
from vpr_voter.evaluation import localisation, significance, stages
from vpr_voter.evaluation.ballots import BallotTable, DamagedImage
from vpr_voter.evaluation.decisions import decision_figures, r
from vpr_voter.evaluation.figures import LOCALISATION, caption, kind_of, write_figures
from vpr_voter.evaluation.html import write_html
from vpr_voter.evaluation.metrics import RECALL_NS, correct_matches, oracle_bound
from vpr_voter.evaluation.output import check_output, staged
from vpr_voter.stages.raw_confidence import published_confidence
from vpr_voter.voting.result import BatchResult
from vpr_voter.voting.rules import RULES
from vpr_voter.voting.vote import DEFAULT_FALLBACK_RULE, vote_batch

def ground_truth_kind(table: BallotTable) -> np.ndarray:
    """(F,) decisions.csv's `ground_truth` of each frame: on-map, off-map, or none (no ground-truth message)."""
    return np.where(table.on_map, "on-map", np.where(table.off_map, "off-map", "none"))


def technique_decisions(ids: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A technique's own decisions from its (F, K) ballots: its top-1 id, with its top-1 score as the
    confidence (frames it abstained on: no decision, ranked below every other frame)."""
    decided = ids[:, 0] >= 0
    confidence = np.where(decided, scores[:, 0], -np.inf)
    if decided.any():
        confidence[~decided] = confidence[decided].min() - 1.0
    return ids[:, 0], confidence


def best_techniques(techniques: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The technique(s) with the most correct top-1 matches: every one of a tie is named."""
    if not techniques:
        return {"name": "", "names": [], "accuracy": 0.0, "correct": 0}
    most = max(e["correct"] for e in techniques.values())
    names = sorted(t for t, e in techniques.items() if e["correct"] == most)
    return {"name": " = ".join(names), "names": names, "accuracy": techniques[names[0]]["accuracy"], "correct": most}


def evaluate(table: BallotTable, rules: list[str], ks: list[int], tie_break: str | None = None,
             weights: dict[str, float] | None = None, frames: np.ndarray | None = None,
             progress: bool = False, fallback_rule: str | None = DEFAULT_FALLBACK_RULE,
             ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Summary dict and per-frame rows for each K (on the frames selected by `frames`, default all).

    The figures are those of the labelled frames among them (`decision_figures`); a frame without a
    ground-truth message has a row, never a figure. A rule's R@N is of its fused ranking at K (N = 1..25:
    past the ids its K-long ballots list it stops rising); a technique's of its full ballot (the table's
    depth, whatever K: N = 1..min(25, depth), `recall_depth` in the summary). Rules are ranked by correct
    matches, then AUC-PR; `ranking_groups` holds the ties (equal correct matches) in that order. A frame a rule refuses (kemeny beyond its exact
    bound) is decided by `fallback_rule`, as the live voter decides it (None: undecided); either way it
    is counted in the rule's `refused_frames`. Rows carry the sequence stage's columns empty (`ROW_FIELDS`;
    `stages.run` fills them)."""
    frames = np.arange(len(table.stamps)) if frames is None else np.asarray(frames)
    has_truth = table.truth is not None
    measured = np.flatnonzero(table.labelled[frames])  # positions in `frames` of the labelled frames
    truth = [table.truth[f] for f in frames[measured]] if has_truth else None
    off_map = table.off_map[frames[measured]]
    kinds = ground_truth_kind(table)
    w = None if weights is None else np.array([weights.get(t, 1.0) for t in table.techniques])
    summary: dict[str, Any] = {"techniques": table.techniques, "rules": rules, "frames": int(len(frames)),
                               "reference_set": table.reference_set, "has_ground_truth": has_truth,
                               "queries": {"on_map": int(len(off_map) - off_map.sum()), "off_map": int(off_map.sum()),
                                           "without_ground_truth": int(len(frames) - len(measured))},
                               "fallback_rule": fallback_rule or "", "recall_depth": table.k, "by_k": {}}
    full_ids = table.ids[frames][measured]  # every technique's full ballot: its recall@N whatever K
    depths = (table.ids >= 0).sum(axis=2).max(axis=0, initial=0)  # per technique, its longest ballot
    technique_ns = [[n for n in RECALL_NS if n <= depth] for depth in depths]  # (a bag of 5 ids and one of 20 mixed)
    rows = []
    for k in tqdm(ks, desc="K", disable=not progress, leave=False):
        ids, scores = table.top(k)
        ids, scores = ids[frames], scores[frames]
        entry: dict[str, Any] = {"rules": {}, "techniques": {}}
        results: dict[str, BatchResult] = {}
        for rule in rules:
            results[rule] = vote_batch(rule, ids, scores, weights=w, tie_break=tie_break, fallback_rule=fallback_rule)
        correct: dict[str, np.ndarray] = {}
        for rule, result in results.items():
            confidence = published_confidence(result.confidence, result.winners, ids, scores, w)  # as the voter's
            item: dict[str, Any] = {"mean_confidence": r(confidence.mean()) if len(frames) else 0.0,
                                    "refused_frames": int(result.refused.sum())}
            hits = np.zeros(len(frames), bool)
            if has_truth:
                hits[measured] = correct[rule] = correct_matches(result.winners[measured], truth)
                item.update(decision_figures(result.winners[measured], confidence[measured],
                                             result.ranking[measured], correct[rule], truth, off_map))
            entry["rules"][rule] = item
            labelled = table.labelled[frames]
            for f, frame in enumerate(frames):
                rows.append(dict(ROW_DEFAULTS, frame=int(frame), stamp_ns=int(table.stamps[frame]), k=k, rule=rule,
                                 ground_truth=kinds[frame], reference_id=int(result.winners[f]), confidence=r(confidence[f]),
                                 correct=int(hits[f]) if labelled[f] else ""))
        top1 = ids[measured, :, 0]
        technique_correct: dict[str, np.ndarray] = {}
        if has_truth:
            for n, technique in enumerate(table.techniques):
                winners, confidence = technique_decisions(ids[measured, n], scores[measured, n])
                hits = technique_correct[technique] = correct_matches(winners, truth)
                entry["techniques"][technique] = decision_figures(winners, confidence, full_ids[:, n], hits, truth, off_map,
                                                                  technique_ns[n])
            on = ~off_map
            on_truth = [t for t, o in zip(truth, on) if o]
            entry["oracle"] = r(oracle_bound(top1[on], on_truth))
            entry["oracle_correct"] = int(round(oracle_bound(top1[on], on_truth) * int(on.sum())))
            entry["mcnemar"] = significance.pairwise(correct)
            entry["ranking"] = sorted(results, key=lambda x: (-entry["rules"][x]["correct"], -entry["rules"][x]["auc_pr"], x))
            entry["ranking_groups"] = ranking_groups(entry)
            entry["best_technique"] = best_techniques(entry["techniques"])
            entry["mcnemar_best"] = significance.against(correct, {t: technique_correct[t]
                                                                   for t in entry["best_technique"]["names"]})
        summary["by_k"][str(k)] = entry
    return summary, rows


ROW_FIELDS = ("frame", "stamp_ns", "k", "rule", "reference_id", "confidence", "correct", "ground_truth", "stage",
              "stage_reference_id", "stage_confidence", "stage_correct", "probability")  # new columns go last
ROW_DEFAULTS = {"stage": "none", "stage_reference_id": "", "stage_confidence": "", "stage_correct": "", "probability": ""}


def ranking_groups(entry: Mapping[str, Any]) -> list[list[str]]:
    """The ranking's ties: runs of rules with equal correct matches, in the ranking's order."""
    groups: list[list[str]] = []
    for rule in entry["ranking"]:
        if groups and entry["rules"][groups[-1][0]]["correct"] == entry["rules"][rule]["correct"]:
            groups[-1].append(rule)
        else:
            groups.append([rule])
    return groups


def ranking_sentence(k: str, entry: Mapping[str, Any], positives: int) -> str:
    """The ranking as summary.md states it: its criterion, ties as `a = b (97/111)`, McNemar's verdict."""
    order = " > ".join(" = ".join(g) + f" ({entry['rules'][g[0]]['correct']}/{positives})"
                       for g in entry.get("ranking_groups") or ranking_groups(entry))
    return (f"Rules ordered by accuracy at K = {k}, then AUC-PR (equal correct matches are a tie, written =; the "
            f"tables list a tie by AUC-PR): {order}. McNemar's test: {significance.verdict(entry['mcnemar'])}.")


def write_report(out: Path, summary: dict[str, Any], rows: list[dict[str, Any]], extra: dict[str, Any] | None = None,
                 writers: Mapping[str, Callable[[Path], None]] | None = None,
                 pose_figures: Callable[[Path, dict[str, Any]], list[str]] | None = None) -> Path:
    """Write report.json, decisions.csv, summary.md, figures and `writers`' files ({name: write(path)})
    into `out` atomically (see `output`); returns the folder written. `pose_figures(folder, report)` writes
    the localisation section's figures (a posed run) and returns their names. A failed write (a full disk) is an
    EvaluationError naming `out`, the staging folder removed."""
    out = check_output(out)
    with staged(out) as staging:
        report = dict(summary, **(extra or {}))
        (staging / "report.json").write_text(json.dumps(report, sort_keys=True, indent=1) + "\n")
        with open(staging / "decisions.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=ROW_FIELDS)
            writer.writeheader()
            writer.writerows(rows)
        figures = write_figures(staging, report) if report["has_ground_truth"] else []
        if pose_figures is not None and "localisation" in report:
            figures += pose_figures(staging, report)
        stages.write_figures(staging, report)  # the sequence, calibration and selection sections embed them
        (staging / "summary.md").write_text(markdown(report, figures))
        write_html(staging)
        for name, write in (writers or {}).items():
            write(staging / name)
    return out


def markdown(report: dict[str, Any], figures: list[str]) -> str:
    lines = [f"# VPR ensemble evaluation: {report['reference_set']}", "",
             f"{report['frames']} queries, techniques: {', '.join(report['techniques'])}", ""]
    if not report["has_ground_truth"]:
        lines += ["**No ground truth in the input: accuracy, PR curves and McNemar tests are not reported.**", ""]
    queries = report.get("queries", {})
    if report["has_ground_truth"] and queries.get("without_ground_truth"):
        lines += [f"{queries['without_ground_truth']} of {report['frames']} frames have no ground truth message: they "
                  "are left out of every figure (an empty ground truth, an off-map query, is a negative).", ""]
    lines += damage_markdown(report.get("damaged_input"))
    for k, entry in report["by_k"].items():
        lines += [f"## K = {k}", ""]
        for rule, e in entry["rules"].items():
            if e.get("refused_frames"):
                fallback = report.get("fallback_rule")
                lines += [f"{rule} refused {e['refused_frames']} of {report['frames']} frames at K = {k} "
                          f"({RULES[rule].refuses}): " + (f"decided by the fallback rule {fallback}, as the live "
                          "voter decides them." if fallback else "no decision, so not matched."), ""]
        if report["has_ground_truth"]:
            lines += metrics_table("rule", {rule: entry["rules"][rule] for rule in entry["ranking"]})
            lines += off_map_markdown(k, entry, queries)
            positives = queries.get("on_map", report["frames"])
            lines += ["", ranking_sentence(k, entry, positives) if entry["ranking"] else "No rules.", "",
                      f"Best single technique: {best_sentence(entry['best_technique'], positives)}; oracle "
                      f"bound (some technique's top-1 is correct): {entry['oracle']:.3f}.", ""]
            lines += metrics_table("technique", entry["techniques"])
            lines += ["", f"A technique's PR curve ranks its top-1 matches by its top-1 score; its R@N is of its full "
                      f"ballot, whatever K the rules vote on: the ballots hold {report['recall_depth']} ids, so R@N for "
                      f"N = 1..{min(report['recall_depth'], RECALL_NS[-1])}"
                      + (f" (none beyond N = {report['recall_depth']})." if report["recall_depth"] < RECALL_NS[-1] else ".")
                      + f" A rule's R@N is of its fused ranking at K = {k}: it lists only the ids its K-long ballots "
                      "hold, so past them it stops rising. EP: Extended Precision, (P_R0 + R_P100) / 2 (precision at "
                      "the lowest recall, highest recall at 100% precision; Ferrarini et al., RA-L 2020).", ""]
            if entry["ranking"]:
                lines += [f"### McNemar's test, K = {k}", ""] + significance.markdown(entry, entry["ranking"])
            lines += [f"![{caption(name)}]({name})" for name in figures
                      if name.endswith(f"_k{k}.png") and kind_of(name) not in LOCALISATION] + [""]
        else:
            lines += pipe_table(["rule", "mean confidence"],
                                ([rule, f"{e['mean_confidence']:.3f}"] for rule, e in entry["rules"].items()), "lr") + [""]
    if "calibration" in report:
        c = report["calibration"]
        lines += ["## Calibration (weights learned on one half, measured on the other)", "",
                  f"Weights: {', '.join(f'{t} {w:.3f}' for t, w in c['weights'].items())}", ""]
        lines += pipe_table(["rule", "K", "unweighted", "weighted"],
                            ([row["rule"], str(row["k"]), f"{row['unweighted']:.3f}", f"{row['weighted']:.3f}"]
                             for row in c["held_out"]), "lrrr") + [""]
    if "localisation" in report:
        lines += localisation.markdown(report["localisation"])
        lines += [f"![{caption(name)}]({name})" for name in figures if kind_of(name) in LOCALISATION] + [""]
    lines += stages.markdown(report)
    lines += [f"![{caption(name)}]({name})" for name in figures if not any(name.endswith(f"_k{k}.png") for k in report["by_k"])]
    return "\n".join(lines) + "\n"


def off_map_markdown(k: str, entry: Mapping[str, Any], queries: Mapping[str, int]) -> list[str]:
    """The off-map queries' table of one K (no lines when every labelled query is on the map)."""
    if not queries.get("off_map"):
        return []
    lines = ["", f"### Off-map queries, K = {k}", "",
             f"{queries['off_map']} off-map queries (an empty ground truth: no reference is correct) beside "
             f"{queries['on_map']} on the map: accuracy and recall are over the on-map queries, and an answer to an "
             "off-map query is a false positive.", ""]
    rows = []
    for rule in entry["ranking"]:
        e = entry["rules"][rule]
        off = e["off_map"]
        threshold = "none reaches it" if off["threshold_99_precision"] is None else f"{off['threshold_99_precision']:.3f}"
        rows.append([rule, f"{e['accuracy']:.3f}", f"{e['recall_at_99_precision']:.3f}", f"{off['answered']:.3f}",
                     f"{off['answered_at_99_precision']:.3f} ({threshold})"])
    return lines + pipe_table(["rule", "on-map accuracy", "recall @ 99% precision", "off-map answered",
                               "at 99% precision (threshold)"], rows, "lrrrr")


def damaged_input(short_reads: Sequence[ShortRead], images: Sequence[DamagedImage]) -> dict[str, Any] | None:
    """The report's account of damaged input it went on with: bags read short (one entry per bag) and
    images used as they decoded although their JPEG structure is broken; None when there is none."""
    if not short_reads and not images:
        return None
    bags = [{"bag": str(s.bag), "read": s.read_total, "expected": s.expected_total, "error": s.error,
             "topics": {t: {"read": s.read[t], "expected": n} for t, n in sorted(s.expected.items())}}
            for s in short_reads]
    return {"partial_bags": bags, "images": [image.as_json() for image in images]}


def damage_markdown(damage: Mapping[str, Any] | None) -> list[str]:
    if not damage:
        return []
    lines = ["## Damaged input", ""]
    if damage["partial_bags"]:
        lines += ["Bags read only in part (`--allow-partial`): the report covers the messages read.", ""]
        for bag in damage["partial_bags"]:
            topics = ", ".join(f"{t} {c['read']} of {c['expected']}" for t, c in bag["topics"].items())
            lines.append(f"- {bag['bag']}: {bag['read']} of {bag['expected']} messages read ({topics})"
                         + (f"; the reader stopped with {bag['error']}" if bag["error"] else ""))
        lines.append("")
    if damage["images"]:
        lines += [f"{len(damage['images'])} images used as they decoded although their JPEG structure is broken "
                  "(libjpeg fills what it cannot read):", ""]
        lines += [f"- {e['image']} {e['index']}" + (f" (frame {e['stamp_ns']} ns)" if e["stamp_ns"] is not None else "")
                  + f" of {e['bag']}: {e['problem']}" for e in damage["images"]] + [""]
    return lines


def metrics_table(what: str, items: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Markdown rows of correct, accuracy, AUC-PR, EP, recall @ 100% precision and R@N of rules or techniques
    ("–" where the ballots are not N deep)."""
    rows = []
    for name, e in items.items():
        rn = e["recall_at_n"]
        rows.append([name, str(e["correct"]), *(f"{e[field]:.3f}" for field in
                                                  ("accuracy", "auc_pr", "extended_precision", "recall_at_100_precision")),
                     *(f"{rn[n]:.3f}" if n in rn else "–" for n in ("1", "5", "10", "25"))])
    return pipe_table([what, "correct", "accuracy", "AUC-PR", "EP", "recall @ 100% precision",
                       "R@1", "R@5", "R@10", "R@25"], rows, "l" + "r" * 9)


def best_sentence(best: Mapping[str, Any], frames: int) -> str:
    """"HybridNet (100 of 111, 0.901)", or a tie: "AMOSNet and HybridNet, tied (100 of 111 each, 0.901)"."""
    names = best["names"]
    if len(names) > 1:
        listed = ", ".join(names[:-1]) + " and " + names[-1]
        return f"{listed}, tied ({best['correct']} of {frames} each, {best['accuracy']:.3f})"
    return f"{best['name']} ({best['correct']} of {frames}, {best['accuracy']:.3f})"
