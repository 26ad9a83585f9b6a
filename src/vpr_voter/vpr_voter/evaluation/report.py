"""The evaluation report: every rule and technique at every K, written as JSON, CSV, PNG and Markdown.

Written into a temporary folder beside the output and renamed into place when complete, so a report
is never left half-written. The JSON is deterministic (sorted keys, rounded numbers, no times).
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from vpr_voter.evaluation.ballots import BallotTable
from vpr_voter.evaluation.metrics import correct_matches, mcnemar, oracle_bound, pr_curve, recall_at_n
from vpr_voter.result import BatchResult
from vpr_voter.voting import vote_batch

DIGITS = 6


def r(x: float) -> float:
    return round(float(x), DIGITS)


def evaluate(table: BallotTable, rules: list[str], ks: list[int], tie_break: str | None = None,
             weights: dict[str, float] | None = None, frames: np.ndarray | None = None,
             progress: bool = False) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Summary dict and per-frame rows for each K (on the frames selected by `frames`, default all)."""
    from tqdm import tqdm

    frames = np.arange(len(table.stamps)) if frames is None else frames
    truth = [table.truth[f] for f in frames] if table.truth is not None else None
    w = None if weights is None else np.array([weights.get(t, 1.0) for t in table.techniques])
    summary: dict[str, Any] = {"techniques": table.techniques, "rules": rules, "frames": int(len(frames)),
                               "reference_set": table.reference_set, "has_ground_truth": truth is not None,
                               "by_k": {}}
    rows = []
    for k in tqdm(ks, desc="K", disable=not progress, leave=False):
        ids, scores = table.top(k)
        ids, scores = ids[frames], scores[frames]
        entry: dict[str, Any] = {"rules": {}, "techniques": {}, "refused": {}}
        results: dict[str, BatchResult] = {}
        for rule in rules:
            try:
                results[rule] = vote_batch(rule, ids, scores, weights=w, tie_break=tie_break)
            except ValueError as error:  # e.g. kemeny beyond its exact bound: reported, not fatal
                entry["refused"][rule] = str(error)
        correct: dict[str, np.ndarray] = {}
        for rule, result in results.items():
            item: dict[str, Any] = {"mean_confidence": r(result.confidence.mean()) if len(frames) else 0.0}
            if truth is not None:
                hits = correct_matches(result.winners, truth)
                correct[rule] = hits
                curve = pr_curve(result.confidence, hits)
                item.update(correct=int(hits.sum()), accuracy=r(hits.mean()), auc_pr=r(curve.auc),
                            recall_at_100_precision=r(curve.recall_at_full_precision),
                            recall_at_n={str(n): r(v) for n, v in recall_at_n(result.ranking, truth).items()},
                            pr_curve={"precision": [r(x) for x in curve.precision], "recall": [r(x) for x in curve.recall]})
            entry["rules"][rule] = item
            for f, frame in enumerate(frames):
                rows.append({"frame": int(frame), "stamp_ns": int(table.stamps[frame]), "k": k, "rule": rule,
                             "winner": int(result.winners[f]), "confidence": r(result.confidence[f]),
                             "correct": "" if truth is None else int(correct[rule][f])})
        top1 = ids[:, :, 0]
        for n, technique in enumerate(table.techniques):
            if truth is not None:
                hits = correct_matches(top1[:, n], truth)
                entry["techniques"][technique] = {"correct": int(hits.sum()), "accuracy": r(hits.mean())}
        if truth is not None:
            entry["oracle"] = r(oracle_bound(top1, truth))
            entry["mcnemar"] = {}
            for a in results:
                for b in results:
                    if a != b:
                        test = mcnemar(correct[a], correct[b])
                        entry["mcnemar"][f"{a} vs {b}"] = {"a_only": test.a_only, "b_only": test.b_only, "z": r(test.z),
                                                            "p_value": r(test.p_value), "significant": test.significant}
            entry["ranking"] = sorted(results, key=lambda x: (-entry["rules"][x]["correct"], -entry["rules"][x]["auc_pr"], x))
            best = max(table.techniques, key=lambda t: (entry["techniques"][t]["accuracy"], t)) if table.techniques else ""
            entry["best_technique"] = {"name": best, "accuracy": entry["techniques"].get(best, {}).get("accuracy", 0.0)}
        summary["by_k"][str(k)] = entry
    return summary, rows


def write_report(out: Path, summary: dict[str, Any], rows: list[dict[str, Any]], extra: dict[str, Any] | None = None) -> Path:
    """Write report.json, decisions.csv, summary.md and figures into `out` atomically."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        report = dict(summary, **(extra or {}))
        (staging / "report.json").write_text(json.dumps(report, sort_keys=True, indent=1) + "\n")
        with open(staging / "decisions.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=["frame", "stamp_ns", "k", "rule", "winner", "confidence", "correct"])
            writer.writeheader()
            writer.writerows(rows)
        figures = write_figures(staging, report) if report["has_ground_truth"] else []
        (staging / "summary.md").write_text(markdown(report, figures))
        if out.exists():
            shutil.rmtree(out)
        os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return out


def write_figures(folder: Path, report: dict[str, Any]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    for k, entry in report["by_k"].items():
        rules, techniques = list(entry["rules"]), report["techniques"]
        labels = rules + techniques
        values = [entry["rules"][x]["correct"] for x in rules] + [entry["techniques"][t]["correct"] for t in techniques]
        angles = np.linspace(0, 2 * np.pi, len(labels), endpoint=False).tolist()
        fig = plt.figure(figsize=(6, 6))
        ax = fig.add_subplot(polar=True)
        ax.plot(angles + angles[:1], values + values[:1], marker="o")
        ax.fill(angles + angles[:1], values + values[:1], alpha=0.2)
        ax.set_xticks(angles)
        ax.set_xticklabels(labels, fontsize=8)
        ax.set_title(f"Correctly matched queries (of {report['frames']}), K = {k}")
        fig.savefig(folder / f"radar_k{k}.png", dpi=90, bbox_inches="tight")
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for rule in rules:
            curve = entry["rules"][rule]["pr_curve"]
            ax.step(curve["recall"], curve["precision"], where="post", label=f"{rule} (AUC {entry['rules'][rule]['auc_pr']:.3f})")
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.set_ylim(0, 1.02)
        ax.set_title(f"PR curves from the decision confidence, K = {k}")
        ax.legend(fontsize=7)
        fig.savefig(folder / f"pr_k{k}.png", dpi=90, bbox_inches="tight")
        plt.close(fig)
        z = np.array([[0.0 if a == b else entry["mcnemar"][f"{a} vs {b}"]["z"] for b in rules] for a in rules])
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        limit = max(float(np.abs(z).max()), 2.6)
        image = ax.imshow(z, cmap="RdBu", vmin=-limit, vmax=limit)
        ax.set_xticks(range(len(rules)), rules, rotation=45, ha="right")
        ax.set_yticks(range(len(rules)), rules)
        for i in range(len(rules)):
            for j in range(len(rules)):
                ax.text(j, i, f"{z[i, j]:.1f}", ha="center", va="center", fontsize=7)
        fig.colorbar(image, label="McNemar Z (row vs column)")
        ax.set_title(f"Pairwise McNemar Z, K = {k}")
        fig.savefig(folder / f"mcnemar_k{k}.png", dpi=90, bbox_inches="tight")
        plt.close(fig)
        names += [f"radar_k{k}.png", f"pr_k{k}.png", f"mcnemar_k{k}.png"]
    return names


def markdown(report: dict[str, Any], figures: list[str]) -> str:
    lines = [f"# VPR ensemble evaluation: {report['reference_set']}", "",
             f"{report['frames']} queries, techniques: {', '.join(report['techniques'])}", ""]
    if not report["has_ground_truth"]:
        lines += ["**No ground truth in the input: accuracy, PR curves and McNemar tests are not reported.**", ""]
    for k, entry in report["by_k"].items():
        lines += [f"## K = {k}", ""]
        if report["has_ground_truth"]:
            lines += ["| rule | correct | accuracy | AUC-PR | recall @ 100% precision | R@1 | R@5 | R@10 |",
                      "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
            for rule in entry["ranking"]:
                e = entry["rules"][rule]
                rn = e["recall_at_n"]
                lines.append(f"| {rule} | {e['correct']} | {e['accuracy']:.3f} | {e['auc_pr']:.3f} | "
                             f"{e['recall_at_100_precision']:.3f} | {rn['1']:.3f} | {rn['5']:.3f} | {rn['10']:.3f} |")
            best = entry["best_technique"]
            lines += ["", f"Best single technique: {best['name']} ({best['accuracy']:.3f}); oracle bound (some "
                      f"technique's top-1 is correct): {entry['oracle']:.3f}. Rules from best to worst: "
                      f"{' > '.join(entry['ranking'])}.", ""]
            lines += ["| technique | correct | accuracy |", "| --- | ---: | ---: |"]
            for t, e in entry["techniques"].items():
                lines.append(f"| {t} | {e['correct']} | {e['accuracy']:.3f} |")
            lines.append("")
            for rule, reason in entry["refused"].items():
                lines += [f"{rule}: not computed at K = {k}: {reason}", ""]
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
    lines += [f"![{name}]({name})" for name in figures]
    return "\n".join(lines) + "\n"
