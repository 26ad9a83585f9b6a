"""Several datasets in one vpr-evaluate call: each dataset's own report, and the cross-dataset summary.

`vpr-evaluate A B C` with bags of several datasets (see `datasets` for how bags are grouped) writes
OUT/<dataset>/ (each a full report, as if evaluated alone, with the same options) and, at OUT/, the
paper's question "is there one best rule?" answered in one table: at each K, every rule's rank on
each dataset (1 = most correct matches; rules with equal counts share the mean of their places),
its mean rank over the datasets, and the datasets on which it is best; report.json, summary.md,
report.html (this summary and every dataset's report on one page) and datasets_kK.png (one axis
per dataset: the rules' accuracies, the best technique's and the oracle's).
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Callable

from vpr_msgs_py.markdown import pipe_table
from vpr_voter.evaluation.datasets import Dataset
from vpr_voter.evaluation.errors import EvaluationError
from vpr_voter.evaluation.figures import caption, datasets_figure, plotted_rules, save
from vpr_voter.evaluation.html import write_html
from vpr_voter.evaluation.output import check_output, staged

DIGITS = 6


def ranks(correct: dict[str, int]) -> dict[str, float]:
    """Rank of each rule by its correct matches (1 = most); equal counts share the mean of their places."""
    out = {}
    for rule, c in correct.items():
        above = sum(other > c for other in correct.values())
        level = sum(other == c for other in correct.values())
        out[rule] = above + (level + 1) / 2
    return out


def summarise(reports: dict[str, dict[str, Any]], plotted: int = 5) -> dict[str, Any]:
    """The cross-dataset summary of the datasets' report.json contents ({name: report})."""
    names = list(reports)
    common = [k for k in next(iter(reports.values()))["by_k"] if all(k in r["by_k"] for r in reports.values())]
    summary: dict[str, Any] = {"datasets": names, "by_k": {},
                               "frames": {d: reports[d]["frames"] for d in names},
                               "reference_sets": {d: reports[d]["reference_set"] for d in names},
                               "techniques": {d: reports[d]["techniques"] for d in names}}
    without = [d for d in names if not reports[d]["has_ground_truth"]]
    if without:
        summary["note"] = f"{', '.join(without)} without ground truth: no cross-dataset ranking"
        return summary
    for k in common:
        entries = {d: reports[d]["by_k"][k] for d in names}
        rules = list(dict.fromkeys(rule for e in entries.values() for rule in e["rules"]))
        per = {d: ranks({rule: e["rules"][rule]["correct"] for rule in e["rules"]}) for d, e in entries.items()}
        mean = {rule: round(sum(per[d][rule] for d in names if rule in per[d]) / max(1, sum(rule in per[d] for d in names)),
                            DIGITS) for rule in rules}
        best_on = {rule: [d for d in names if per[d].get(rule) == min(per[d].values())] for rule in rules}
        order = sorted(rules, key=lambda rule: (mean[rule], -len(best_on[rule]), rule))
        pseudo = {"rules": {rule: {} for rule in rules}, "ranking": order}
        summary["by_k"][k] = {
            "ranks": {rule: {d: per[d][rule] for d in names if rule in per[d]} for rule in rules},
            "mean_rank": mean,
            "ranking": order,
            "best_on": best_on,
            "accuracy": {rule: {d: entries[d]["rules"][rule]["accuracy"] for d in names if rule in entries[d]["rules"]}
                         for rule in rules},
            "best_technique": {d: entries[d]["best_technique"] for d in names},
            "oracle": {d: entries[d]["oracle"] for d in names},
            "best_everywhere": [rule for rule in order if len(best_on[rule]) == len(names)],
            "plotted_rules": plotted_rules(pseudo, plotted),
        }
    return summary


def markdown(summary: dict[str, Any], figures: list[str]) -> str:
    names = summary["datasets"]
    lines = [f"# VPR ensemble evaluation across {len(names)} datasets", "",
             "Each dataset's full report is in its folder: " + ", ".join(
                 f"{d}/ ({summary['frames'][d]} queries of {summary['reference_sets'][d]}; techniques: "
                 f"{', '.join(summary['techniques'][d])})" for d in names) + ".", "",
             "A rule's rank on a dataset: 1 for the most correct matches; rules with equal counts share the mean "
             "of their places. Mean rank: over the datasets where the rule was computed.", ""]
    for k, entry in summary["by_k"].items():
        lines += [f"## K = {k}", ""]
        everywhere = entry["best_everywhere"]
        if len(everywhere) == 1:
            lines += [f"**One best rule: {everywhere[0]}** is best on every dataset.", ""]
        elif everywhere and len(everywhere) == len(entry["ranking"]):
            lines += ["**The rules do not differ here:** all of them tie on every dataset.", ""]
        elif everywhere:
            lines += [f"**Tied best on every dataset: {', '.join(everywhere)}.**", ""]
        else:
            per = "; ".join(f"{d}: {', '.join(r for r in entry['ranking'] if d in entry['best_on'][r])}" for d in names)
            lines += [f"**No single rule is best on every dataset** (best on {per}). Best mean rank: "
                      f"{entry['ranking'][0]} ({entry['mean_rank'][entry['ranking'][0]]:.2f}).", ""]
        rows = []
        for rule in entry["ranking"]:
            ranks = [f"{entry['ranks'][rule][d]:g} ({entry['accuracy'][rule][d]:.3f})" if d in entry["ranks"][rule]
                     else "not computed" for d in names]
            rows.append([rule, *ranks, f"{entry['mean_rank'][rule]:.2f}", ", ".join(entry["best_on"][rule]) or "-"])
        best = [f"{' = '.join(entry['best_technique'][d]['names'])} ({entry['best_technique'][d]['accuracy']:.3f})"
                for d in names]
        rows += [["best single technique", *best, None, None],
                 ["oracle bound", *(f"{entry['oracle'][d]:.3f}" for d in names), None, None]]
        lines += pipe_table(["rule", *(f"rank on {d} (accuracy)" for d in names), "mean rank", "best on"], rows,
                            "l" + "r" * (len(names) + 1) + "l")
        lines += [""] + [f"![{caption(name)}]({name})" for name in figures
                         if name == f"datasets_k{k}.png"] + [""]
    return "\n".join(lines) + "\n"


def evaluate_several(args: argparse.Namespace, datasets: list[Dataset],
                     run: Callable[[argparse.Namespace, Dataset], object]) -> None:
    """Each dataset through `run` (vpr-evaluate's evaluation of one dataset, given `args` with that
    dataset's bags and, as --out, its folder in a staging folder), then the summary; the whole folder
    appears at --out when complete (see `output`); an error or Ctrl-C leaves nothing."""
    if getattr(args, "weights_out", None) is not None:
        raise EvaluationError("--weights-out names one file, but the bags hold several datasets: leave it out, and "
                              "each dataset's report holds its own weights.yaml")
    out = check_output(args.out)
    with staged(out) as staging:
        reports = {}
        for dataset in datasets:
            print(f"vpr-evaluate: dataset {dataset.name} ({dataset.reference_set or 'no reference set'}): "
                  f"{', '.join(map(str, dataset.bags))}", file=sys.stderr)
            run(argparse.Namespace(**{**vars(args), "bags": dataset.bags, "out": staging / dataset.name}), dataset)
            reports[dataset.name] = json.loads((staging / dataset.name / "report.json").read_text())
        summary = summarise(reports)
        figures = []
        for k in summary["by_k"]:
            save(datasets_figure(summary, k), staging / f"datasets_k{k}.png")
            figures.append(f"datasets_k{k}.png")
        (staging / "report.json").write_text(json.dumps(summary, sort_keys=True, indent=1) + "\n")
        text = markdown(summary, figures)
        if "note" in summary:
            text += f"\n**{summary['note']}.**\n"
        (staging / "summary.md").write_text(text)
        write_html(staging, [d.name for d in datasets])
    print(f"vpr-evaluate: {len(datasets)} datasets; report written to {out}/ (summary.md, report.html, report.json, "
          f"and each dataset's report in {', '.join(d.name + '/' for d in datasets)})")
