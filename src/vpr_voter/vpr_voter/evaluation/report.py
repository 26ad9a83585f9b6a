"""The evaluation report: every rule and technique at every K, written as JSON, CSV, PNG, Markdown and
HTML (report.html: summary.md with its figures embedded, one self-contained page; see `html`).

Written into a staging folder beside the output and renamed into place when complete (see `output`),
so a report is never left half-written and nothing the tool did not write is deleted. The JSON is
deterministic (sorted keys, rounded numbers, no times).
"""
from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from vpr_msgs_py.bags import ShortRead
from vpr_voter.evaluation import significance, stages
from vpr_voter.evaluation.ballots import BallotTable, DamagedImage
from vpr_voter.evaluation.figures import caption, write_figures
from vpr_voter.evaluation.html import write_html
from vpr_voter.evaluation.metrics import correct_matches, oracle_bound, pr_curve, recall_at_n
from vpr_voter.evaluation.output import cannot_write, check_output, commit, new_staging
from vpr_voter.result import BatchResult
from vpr_voter.rules import RULES
from vpr_voter.voting import DEFAULT_FALLBACK_RULE, vote_batch

DIGITS = 6


def r(x: float) -> float:
    return round(float(x), DIGITS)


def pr_items(confidence: np.ndarray, hits: np.ndarray, ranking: np.ndarray, truth: list[set[int]]) -> dict[str, Any]:
    """AUC-PR, recall at 100% precision, R@N and the PR curve of decisions with this confidence."""
    curve = pr_curve(confidence, hits)
    return dict(auc_pr=r(curve.auc), recall_at_100_precision=r(curve.recall_at_full_precision),
                recall_at_n={str(n): r(v) for n, v in recall_at_n(ranking, truth).items()},
                pr_curve={"precision": [r(x) for x in curve.precision], "recall": [r(x) for x in curve.recall]})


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

    A frame a rule refuses (kemeny beyond its exact bound) is decided by `fallback_rule`, as the live
    voter decides it (None: undecided); either way it is counted in the rule's `refused_frames`."""
    from tqdm import tqdm

    frames = np.arange(len(table.stamps)) if frames is None else frames
    truth = [table.truth[f] for f in frames] if table.truth is not None else None
    w = None if weights is None else np.array([weights.get(t, 1.0) for t in table.techniques])
    summary: dict[str, Any] = {"techniques": table.techniques, "rules": rules, "frames": int(len(frames)),
                               "reference_set": table.reference_set, "has_ground_truth": truth is not None,
                               "fallback_rule": fallback_rule or "", "by_k": {}}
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
            item: dict[str, Any] = {"mean_confidence": r(result.confidence.mean()) if len(frames) else 0.0,
                                    "refused_frames": int(result.refused.sum())}
            if truth is not None:
                hits = correct_matches(result.winners, truth)
                correct[rule] = hits
                item.update(correct=int(hits.sum()), accuracy=r(hits.mean()),
                            **pr_items(result.confidence, hits, result.ranking, truth))
            entry["rules"][rule] = item
            for f, frame in enumerate(frames):
                rows.append({"frame": int(frame), "stamp_ns": int(table.stamps[frame]), "k": k, "rule": rule,
                             "winner": int(result.winners[f]), "confidence": r(result.confidence[f]),
                             "correct": "" if truth is None else int(correct[rule][f])})
        top1 = ids[:, :, 0]
        technique_correct: dict[str, np.ndarray] = {}
        for n, technique in enumerate(table.techniques):
            if truth is not None:
                winners, confidence = technique_decisions(ids[:, n], scores[:, n])
                hits = technique_correct[technique] = correct_matches(winners, truth)
                entry["techniques"][technique] = {"correct": int(hits.sum()), "accuracy": r(hits.mean()),
                                                  **pr_items(confidence, hits, ids[:, n], truth)}
        if truth is not None:
            entry["oracle"] = r(oracle_bound(top1, truth))
            entry["oracle_correct"] = int(round(oracle_bound(top1, truth) * len(frames)))
            entry["mcnemar"] = significance.pairwise(correct)
            entry["ranking"] = sorted(results, key=lambda x: (-entry["rules"][x]["correct"], -entry["rules"][x]["auc_pr"], x))
            entry["best_technique"] = best_techniques(entry["techniques"])
            entry["mcnemar_best"] = significance.against(correct, {t: technique_correct[t]
                                                                   for t in entry["best_technique"]["names"]})
        summary["by_k"][str(k)] = entry
    return summary, rows


def write_report(out: Path, summary: dict[str, Any], rows: list[dict[str, Any]], extra: dict[str, Any] | None = None,
                 writers: Mapping[str, Callable[[Path], None]] | None = None) -> Path:
    """Write report.json, decisions.csv, summary.md, figures and `writers`' files ({name: write(path)})
    into `out` atomically (see `output`); returns the folder written. A failed write (a full disk) is an
    EvaluationError naming `out`, the staging folder removed."""
    out = check_output(out)
    staging: Path | None = None
    try:
        staging = new_staging(out)
        report = dict(summary, **(extra or {}))
        (staging / "report.json").write_text(json.dumps(report, sort_keys=True, indent=1) + "\n")
        with open(staging / "decisions.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=["frame", "stamp_ns", "k", "rule", "winner", "confidence", "correct"])
            writer.writeheader()
            writer.writerows(rows)
        figures = write_figures(staging, report) if report["has_ground_truth"] else []
        stages.write_figures(staging, report)  # the sequence, calibration and selection sections embed them
        (staging / "summary.md").write_text(markdown(report, figures))
        write_html(staging)
        for name, write in (writers or {}).items():
            write(staging / name)
        commit(staging, out)
    except BaseException as error:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        if isinstance(error, OSError):
            raise cannot_write(f"the report {out}", error) from error
        raise
    return out


def markdown(report: dict[str, Any], figures: list[str]) -> str:
    lines = [f"# VPR ensemble evaluation: {report['reference_set']}", "",
             f"{report['frames']} queries, techniques: {', '.join(report['techniques'])}", ""]
    if not report["has_ground_truth"]:
        lines += ["**No ground truth in the input: accuracy, PR curves and McNemar tests are not reported.**", ""]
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
            lines += ["", f"Best single technique: {best_sentence(entry['best_technique'], report['frames'])}; oracle "
                      f"bound (some technique's top-1 is correct): {entry['oracle']:.3f}. Rules from best to worst: "
                      f"{' > '.join(entry['ranking'])}.", ""]
            lines += metrics_table("technique", entry["techniques"])
            lines += ["", "A technique's PR curve ranks its top-1 matches by its top-1 score.", ""]
            if entry["ranking"]:
                lines += [f"### McNemar's test, K = {k}", ""] + significance.markdown(entry, entry["ranking"])
            lines += [f"![{caption(name)}]({name})" for name in figures if name.endswith(f"_k{k}.png")] + [""]
        else:
            lines += ["| rule | mean confidence |", "| --- | ---: |"]
            lines += [f"| {rule} | {e['mean_confidence']:.3f} |" for rule, e in entry["rules"].items()] + [""]
    if "calibration" in report:
        c = report["calibration"]
        lines += ["## Calibration (weights learned on one half, measured on the other)", "",
                  f"Weights: {', '.join(f'{t} {w:.3f}' for t, w in c['weights'].items())}", "",
                  "| rule | K | unweighted | weighted |", "| --- | ---: | ---: | ---: |"]
        for row in c["held_out"]:
            lines.append(f"| {row['rule']} | {row['k']} | {row['unweighted']:.3f} | {row['weighted']:.3f} |")
        lines.append("")
    if "localisation" in report:
        from vpr_voter.evaluation.localisation import markdown as localisation_markdown

        lines += localisation_markdown(report["localisation"])
    lines += stages.markdown(report)
    lines += [f"![{name}]({name})" for name in figures if not any(name.endswith(f"_k{k}.png") for k in report["by_k"])]
    return "\n".join(lines) + "\n"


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
    """Markdown rows of correct, accuracy, AUC-PR, recall @ 100% precision and R@N of rules or techniques."""
    lines = [f"| {what} | correct | accuracy | AUC-PR | recall @ 100% precision | R@1 | R@5 | R@10 |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for name, e in items.items():
        rn = e["recall_at_n"]
        lines.append(f"| {name} | {e['correct']} | {e['accuracy']:.3f} | {e['auc_pr']:.3f} | "
                     f"{e['recall_at_100_precision']:.3f} | {rn['1']:.3f} | {rn['5']:.3f} | {rn['10']:.3f} |")
    return lines


def best_sentence(best: Mapping[str, Any], frames: int) -> str:
    """"HybridNet (100 of 111, 0.901)", or a tie: "AMOSNet and HybridNet, tied (100 of 111 each, 0.901)"."""
    names = best["names"]
    if len(names) > 1:
        listed = ", ".join(names[:-1]) + " and " + names[-1]
        return f"{listed}, tied ({best['correct']} of {frames} each, {best['accuracy']:.3f})"
    return f"{best['name']} ({best['correct']} of {frames}, {best['accuracy']:.3f})"
