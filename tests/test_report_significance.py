"""McNemar in the report: the paper's Z kept, the marks decided by the exact binomial test below 25
discordant frames (by Z from there on), the deciding test named in every cell and in summary.md,
every rule also compared with the best single technique, and the heatmap readable at 19 rules."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import REPO
from vpr_voter.evaluation import significance
from vpr_voter.evaluation.ballots import load_ballot_bags
from vpr_voter.evaluation.cli import main as evaluate_main
from vpr_voter.voting.rules import RULES

BALLOTS = REPO / "bags" / "corridor_ballots"


@pytest.fixture(scope="module")
def corridor_k5(tmp_path_factory):
    out = tmp_path_factory.mktemp("significance") / "report"
    assert evaluate_main([str(BALLOTS), "--top-k", "5", "--out", str(out), "--quiet"]) == 0
    return json.loads((out / "report.json").read_text()), (out / "summary.md").read_text(), out


def test_corridor_k5_condorcet_vs_plurality_is_not_significant_at_95(corridor_k5):
    report, summary, _ = corridor_k5
    cell = report["by_k"]["5"]["mcnemar"]["condorcet vs plurality"]
    assert (cell["a_only"], cell["b_only"]) == (5, 0)
    assert cell["z"] == pytest.approx(math.sqrt(5), abs=1e-6)  # the paper's Z, kept: 2.24 > 1.96
    assert cell["p_value"] == pytest.approx(0.0625)  # but the exact binomial p is 2 / 2^5
    assert cell["significant"] == {"90%": True, "95%": False, "99%": False}
    assert cell["test"] == "exact"
    assert report["by_k"]["5"]["mcnemar"]["plurality vs condorcet"]["significant"]["95%"] is False
    # summary.md: Z with one star (90%) and the dagger of the exact test, and the legend saying so
    assert r"+2.24\*†" in summary and "decided by the exact binomial test" in summary


def test_every_cell_names_its_test_by_the_discordant_count(corridor_k5):
    report, _, _ = corridor_k5
    entry = report["by_k"]["5"]
    cells = list(entry["mcnemar"].values()) + list(entry["mcnemar_best"].values())
    assert cells
    for cell in cells:
        assert cell["test"] == ("exact" if cell["a_only"] + cell["b_only"] < 25 else "z")


def test_rules_are_compared_with_the_best_technique(corridor_k5):
    report, summary, _ = corridor_k5
    entry = report["by_k"]["5"]
    assert entry["best_technique"]["names"] == ["HybridNet"]
    assert set(entry["mcnemar_best"]) == {f"{rule} vs HybridNet" for rule in entry["rules"]}
    table = load_ballot_bags([BALLOTS], 5)
    hybrid = np.array([int(table.ids[f, table.techniques.index("HybridNet"), 0]) in t for f, t in enumerate(table.truth)])
    rows = [line.split(",") for line in (corridor_k5[2] / "decisions.csv").read_text().splitlines()[1:]]
    condorcet = np.array([row[6] == "1" for row in rows if row[3] == "condorcet"])
    cell = entry["mcnemar_best"]["condorcet vs HybridNet"]
    assert (cell["a_only"], cell["b_only"]) == (int(np.sum(condorcet & ~hybrid)), int(np.sum(~condorcet & hybrid)))
    assert "HybridNet (technique)" in summary


def synthetic_entry(rules: list[str], frames: int = 300, seed: int = 0) -> dict:
    """A report entry of `rules` with random correct flags (some pairs far apart, most close)."""
    rng = np.random.default_rng(seed)
    base = rng.random(frames)
    correct = {rule: base < 0.55 + 0.3 * i / len(rules) + 0.05 * rng.random(frames) for i, rule in enumerate(rules)}
    tech = {"best": base < 0.8}
    entry = {"rules": {r: {"correct": int(c.sum())} for r, c in correct.items()},
             "mcnemar": significance.pairwise(correct), "mcnemar_best": significance.against(correct, tech),
             "best_technique": {"names": ["best"], "name": "best"}}
    entry["ranking"] = sorted(rules, key=lambda r: -entry["rules"][r]["correct"])
    return entry


def test_heatmap_frames_significant_cells_and_stays_readable_at_19_rules():
    from matplotlib.patches import Rectangle

    from vpr_voter.evaluation.figures import mcnemar_figure

    entry = synthetic_entry(list(RULES))
    fig = mcnemar_figure(entry, 5)
    ax = fig.axes[0]
    rows, (columns, cells) = entry["ranking"], significance.matrix(entry, entry["ranking"])
    assert len(columns) == 20  # 19 rules and the best technique
    framed = {(round(p.get_x() + 0.5), round(p.get_y() + 0.5)) for p in ax.patches if isinstance(p, Rectangle)
              and not p.get_fill()}
    expected = {(j, i) for i, row in enumerate(cells) for j, c in enumerate(row) if c and c["significant"]["95%"]}
    assert expected and framed == expected
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    cell_width = ax.transData.transform((1, 0))[0] - ax.transData.transform((0, 0))[0]
    texts = [t for t in ax.texts if t.get_text()]
    assert len(texts) == sum(c is not None for row in cells for c in row)
    image = ax.images[0]
    for text in texts:
        assert text.get_window_extent(renderer).width < 0.95 * cell_width, text.get_text()  # fits its cell
        x, y = text.get_position()
        rgba = image.cmap(image.norm(image.get_array()[int(round(y)), int(round(x))]))
        luminance = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2]
        ink = np.array(__import__("matplotlib").colors.to_rgb(text.get_color()))
        assert abs(luminance - ink.mean()) > 0.35, text.get_text()  # light text on dark cells, dark on light
    __import__("matplotlib.pyplot").pyplot.close(fig)


def test_labels_carry_stars_and_the_exact_dagger():
    exact = {"z": 2.236, "significant": {"90%": True, "95%": False, "99%": False}, "test": "exact"}
    by_z = {"z": -3.1, "significant": {"90%": True, "95%": True, "99%": True}, "test": "z"}
    assert significance.label(exact) == "+2.24*†" and significance.label(by_z) == "-3.10***"
    assert significance.level(exact) == "90%" and significance.level(by_z) == "99%"
