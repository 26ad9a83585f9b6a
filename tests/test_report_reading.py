"""The report as a VPR researcher reads it (issue 28): a ranking that states its criterion, shows ties as
ties and says what McNemar's test found; recall@N of a technique from its full ballots whatever K the
rules vote on; Extended Precision; PR curves told apart by line style and marker, in small multiples past
six lines; trajectory and error-CDF figures of a posed run; one name, `reference_id`, for the decision."""
from __future__ import annotations

import csv
import itertools
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from conftest import REPO  # noqa: E402
from vpr_voter.evaluation import figures  # noqa: E402
from vpr_voter.evaluation.ballots import load_ballot_bags  # noqa: E402
from vpr_voter.evaluation.cli import main as evaluate_main  # noqa: E402
from vpr_voter.evaluation import metrics  # noqa: E402
from vpr_voter.voting.rules import RULES  # noqa: E402

BALLOTS = REPO / "bags" / "corridor_ballots"
CAMPUS = REPO / "bags" / "campus"


def run(tmp_path, *args) -> tuple[dict, str]:
    out = tmp_path / "report"
    assert evaluate_main([*map(str, args), "--out", str(out), "--quiet"]) == 0
    return json.loads((out / "report.json").read_text()), (out / "summary.md").read_text()


def test_the_ranking_states_its_criterion_shows_ties_and_the_mcnemar_verdict(tmp_path):
    report, summary = run(tmp_path, BALLOTS, "--top-k", "1,5")
    queries = report["queries"]["on_map"]
    tied = False
    for k, entry in report["by_k"].items():
        groups = [list(g) for _, g in itertools.groupby(entry["ranking"], key=lambda x: entry["rules"][x]["correct"])]
        tied |= any(len(g) > 1 for g in groups)
        order = " > ".join(" = ".join(g) + f" ({entry['rules'][g[0]]['correct']}/{queries})" for g in groups)
        assert f"ordered by accuracy at K = {k}, then AUC-PR" in summary
        assert order in summary, order
        pairs = sorted({tuple(sorted(key.split(" vs "))) for key, c in entry["mcnemar"].items() if c["significant"]["95%"]})
        verdict = ("no pair differs significantly at alpha 0.05" if not pairs else
                   "differ significantly at alpha 0.05: " + ", ".join(f"{a} and {b}" for a, b in pairs))
        assert verdict in summary, verdict
        assert entry["ranking_groups"] == groups
    assert tied  # Corridor at K = 1: rules with equal correct matches, which a '>' would rank
    assert "Rules from best to worst" not in summary


def test_recall_at_n_of_a_technique_comes_from_its_full_ballots_whatever_k(tmp_path):
    report, summary = run(tmp_path, BALLOTS, "--top-k", "1")
    table = load_ballot_bags([BALLOTS], 20)  # the bag's ballots hold 20 ids
    entry = report["by_k"]["1"]
    differs = []
    for n, name in enumerate(table.techniques):
        got = entry["techniques"][name]["recall_at_n"]
        assert sorted(map(int, got)) == list(range(1, 21)), name  # N = 1..20: no deeper than the ballots
        for depth in (1, 5, 10, 20):
            within = np.mean([bool(set(table.ids[f, n, :depth].tolist()) & table.truth[f]) for f in range(len(table.stamps))])
            assert got[str(depth)] == pytest.approx(within, abs=1e-6), (name, depth)
        differs.append(got["5"] > got["1"])
    assert all(differs)  # at K = 1 the ballots cut to K would give R@5 = R@1
    for rule, e in entry["rules"].items():
        assert sorted(map(int, e["recall_at_n"])) == list(range(1, 26)) and e["recall_at_n"]["1"] == e["accuracy"], rule
    assert report["recall_depth"] == 20 and "hold 20 ids" in summary
    assert (tmp_path / "report" / "recall_k1.png").stat().st_size > 0


def test_extended_precision_of_a_hand_computed_curve():
    # accepted by falling confidence, 0.8 twice together: (P, R) = (1, .2), (1, .6), (.75, .6), (.8, .8)
    curve = metrics.pr_curve(np.array([0.9, 0.8, 0.8, 0.7, 0.6]), np.array([1, 1, 1, 0, 1], bool), positives=5)
    assert metrics.extended_precision(curve) == pytest.approx((1.0 + 0.6) / 2)  # P_R0 = 1, R_P100 = 0.6
    wrong_first = metrics.pr_curve(np.array([0.9, 0.5]), np.array([0, 1], bool))  # (0, 0), (.5, .5): P_R0 = 0, R_P100 = 0
    assert metrics.extended_precision(wrong_first) == 0.0
    assert metrics.extended_precision(metrics.pr_curve(np.zeros(0), np.zeros(0, bool))) == 0.0


def test_extended_precision_is_in_the_report_per_rule_and_technique(tmp_path):
    report, summary = run(tmp_path, BALLOTS, "--top-k", "5")
    entry = report["by_k"]["5"]
    for e in [*entry["rules"].values(), *entry["techniques"].values()]:
        p, r = np.array(e["pr_curve"]["precision"]), np.array(e["pr_curve"]["recall"])
        full = r[p >= 1.0].max() if (p >= 1.0).any() else 0.0
        assert e["extended_precision"] == pytest.approx((p[0] + full) / 2, abs=1e-6)
    assert "| rule | correct | accuracy | AUC-PR | EP |" in summary and "| technique | correct | accuracy | AUC-PR | EP |" in summary


def entry_of(rules: list[str], techniques: list[str]) -> dict:
    def item(i: int) -> dict:
        auc = 0.5 + i / 100
        return {"correct": 60 + i, "auc_pr": auc, "extended_precision": auc, "accuracy": auc,
                "pr_curve": {"precision": [1.0, 1.0, auc], "recall": [0.1, 0.5, 0.9]}}

    return {"rules": {x: item(i) for i, x in enumerate(rules)}, "techniques": {t: item(i) for i, t in enumerate(techniques)},
            "ranking": list(reversed(rules))}


def test_pr_curves_differ_in_style_and_marker_and_split_into_small_multiples_past_six_lines():
    techniques = [f"t{i}" for i in range(8)]
    fig = figures.pr_figure(entry_of(list(RULES), techniques), 5)
    drawn = {"Rules": [], "Techniques": []}
    for ax in fig.axes:
        if not ax.lines:
            continue
        styles = [(line.get_linestyle(), line.get_marker()) for line in ax.lines]
        assert len(ax.lines) <= 6 and len(set(styles)) == len(styles), ax.get_title()
        assert all(line.get_marker() not in (None, "None", "") for line in ax.lines)
        drawn["Rules" if ax.get_title().startswith("Rules") else "Techniques"] += [l.get_label().split(" ")[0] for l in ax.lines]
    assert sorted(drawn["Techniques"]) == techniques
    assert sorted(drawn["Rules"]) == sorted(figures.plotted_rules(entry_of(list(RULES), techniques)))
    plt.close(fig)


def test_recall_curves_per_technique_and_rule():
    entry = entry_of(["borda", "plurality"], ["hog", "sad"])
    for e in [*entry["rules"].values(), *entry["techniques"].values()]:
        e["recall_at_n"] = {str(n): min(1.0, 0.5 + n / 50) for n in range(1, 21)}
    fig = figures.recall_figure(entry, 1)
    lines = {line.get_label().split(" ")[0]: line for ax in fig.axes for line in ax.lines}
    assert set(lines) >= {"borda", "plurality", "hog", "sad"}
    assert list(lines["hog"].get_xdata()) == list(range(1, 21))
    plt.close(fig)


@pytest.mark.slow
def test_a_posed_run_gets_trajectory_and_error_cdf_figures_and_an_unposed_one_none(tmp_path):
    out = tmp_path / "posed"
    assert evaluate_main([str(CAMPUS / "queries"), "--map", str(CAMPUS / "map"), "--techniques", "hog,sad",
                          "--out", str(out), "--quiet"]) == 0
    summary = (out / "summary.md").read_text()
    for name in ("trajectory_k5.png", "error_cdf_k5.png"):
        image = plt.imread(out / name)
        assert image.shape[0] > 100 and image.shape[1] > 100 and image[..., :3].std() > 0.05, name  # drawn, not blank
        assert f"]({name})" in summary
    assert summary.index("## Localisation") < summary.index("](trajectory_k5.png)")
    plain = tmp_path / "plain"
    assert evaluate_main([str(BALLOTS), "--out", str(plain), "--quiet"]) == 0
    assert not list(plain.glob("trajectory_*")) and not list(plain.glob("error_cdf_*"))


def test_decisions_csv_names_the_decided_place_reference_id(tmp_path):
    run(tmp_path, BALLOTS, "--top-k", "5", "--sequence", "hmm")
    with open(tmp_path / "report" / "decisions.csv") as f:
        rows = list(csv.DictReader(f))
    assert "reference_id" in rows[0] and "stage_reference_id" in rows[0]
    assert not [c for c in rows[0] if "winner" in c]
    assert all(int(row["stage_reference_id"]) >= -1 for row in rows)
