"""The report's figures, checked on their artists: the radar's reference rings, radius floor, one colour
per rule and labels clear of the ticks; PR curves of rules and techniques, legible at 19 rules; the
cross-dataset radar."""
from __future__ import annotations

import itertools

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vpr_voter.evaluation import figures  # noqa: E402
from vpr_voter.voting.rules import PAPER_RULES, RULES  # noqa: E402


def curve(auc: float) -> dict:
    return {"auc_pr": auc, "pr_curve": {"precision": [1.0, auc], "recall": [0.1, 0.9]}, "accuracy": auc}


def entry_of(correct: dict[str, int], best: int = 90, oracle: int = 105, techniques: dict[str, int] | None = None) -> dict:
    techniques = techniques or {"t1": best, "t2": best - 20}
    ranking = sorted(correct, key=lambda r: (-correct[r], r))
    return {"rules": {r: {"correct": c, **curve(c / 111)} for r, c in correct.items()},
            "techniques": {t: {"correct": c, **curve(c / 111)} for t, c in techniques.items()},
            "ranking": ranking, "oracle": oracle / 111, "oracle_correct": oracle,
            "best_technique": {"name": "t1", "names": ["t1"], "correct": best, "accuracy": best / 111}}


def overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_radar_draws_rules_in_their_colours_against_best_technique_and_oracle_rings():
    correct = {"plurality": 96, "borda": 99, "condorcet": 101, "contingent": 96, "irv": 97}
    fig = figures.radar(entry_of(correct, best=100, oracle=109), 111, 5)
    ax = fig.axes[0]
    rings = {line.get_label(): line for line in ax.lines if line.get_label().startswith(("best", "oracle"))}
    best = next(v for k, v in rings.items() if k.startswith("best single technique: t1"))
    oracle = next(v for k, v in rings.items() if k.startswith("oracle bound"))
    assert np.allclose(best.get_ydata(), 100) and np.allclose(oracle.get_ydata(), 109)
    assert np.ptp(best.get_xdata()) > 6  # a full ring, not a point
    floor, top = ax.get_ylim()
    assert 0 < floor < 96 and top == 111  # a floor below the lowest value, not 0; the rim: all queries
    points = ax.collections[0]
    assert np.allclose(points.get_offsets()[:, 1], list(correct.values()))
    colours = [tuple(c) for c in points.get_facecolors()]
    assert len(set(colours)) == 5 and colours == [figures.rule_colour(r) for r in correct]
    plt.close(fig)


def test_radar_spoke_labels_are_clear_of_the_radial_ticks_and_of_each_other():
    for rules in (list(PAPER_RULES), list(RULES)):
        correct = {r: 80 + (7 * i) % 25 for i, r in enumerate(rules)}
        fig = figures.radar(entry_of(correct), 111, 5)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        ax = fig.axes[0]
        spokes = [t.get_window_extent(renderer) for t in ax.texts]
        ticks = [t.get_window_extent(renderer) for t in ax.get_yticklabels() if t.get_text()]
        assert len(spokes) == len(rules) and ticks
        assert not any(overlaps(s, t) for s in spokes for t in ticks)
        assert not any(overlaps(a, b) for a, b in itertools.combinations(spokes, 2))
        plt.close(fig)


def test_a_rule_far_behind_sits_at_the_centre_instead_of_flattening_the_rest():
    correct = {r: 95 + i % 6 for i, r in enumerate(RULES)}
    correct["kemeny"] = 29
    fig = figures.radar(entry_of(correct), 111, 5)
    ax = fig.axes[0]
    floor = ax.get_ylim()[0]
    assert floor > 29 and "kemeny" in ax.get_title()
    assert min(ax.collections[0].get_offsets()[:, 1]) == floor
    plt.close(fig)


@pytest.mark.parametrize("floor_case", [([50, 60, 70], 111), ([0.4, 0.9], 1.0), ([100, 101], 111)])
def test_radius_floor_is_round_below_the_lowest_value(floor_case):
    values, top = floor_case
    floor = figures.radius_floor(values, top)
    assert 0 <= floor < min(values) and floor == pytest.approx(round(floor, 6))


def test_pr_figure_draws_the_paper_rules_and_the_best_others_beside_every_technique():
    correct = {r: 60 + i for i, r in enumerate(RULES)}  # the later rules are better
    entry = entry_of(correct, techniques={"hog": 50, "sad": 40, "cohog": 45})
    drawn = figures.plotted_rules(entry)
    assert set(PAPER_RULES) <= set(drawn) and len(drawn) == len(PAPER_RULES) + figures.BEST_RULES
    assert set(drawn) - set(PAPER_RULES) == set(entry["ranking"][: figures.BEST_RULES])
    fig = figures.pr_figure(entry, 5)
    rules_axes = [ax for ax in fig.axes if ax.get_title().startswith("Rules")]
    techniques_ax = next(ax for ax in fig.axes if ax.get_title().startswith("Techniques"))
    assert len(rules_axes) == 2  # 10 lines: two panels of 5 (small multiples past 6 lines)
    assert sorted(line.get_label().split(" ")[0] for ax in rules_axes for line in ax.lines) == sorted(drawn)
    assert sorted(line.get_label().split(" ")[0] for line in techniques_ax.lines) == ["cohog", "hog", "sad"]
    assert "9 more rules in report.json" in fig._suptitle.get_text()
    plt.close(fig)
    few = entry_of({"plurality": 90, "borda": 95})
    assert figures.plotted_rules(few) == ["borda", "plurality"]


def test_cross_dataset_radar_has_an_axis_per_dataset_and_a_polygon_per_rule():
    names = ["corridor", "nordland", "toy"]
    rules = ["plurality", "borda", "condorcet"]
    cross = {"datasets": names, "by_k": {"5": {
        "plotted_rules": rules,
        "accuracy": {r: {d: 0.5 + 0.1 * i + 0.05 * j for j, d in enumerate(names)} for i, r in enumerate(rules)},
        "best_technique": {d: {"accuracy": 0.8} for d in names}, "oracle": {d: 0.95 for d in names}}}}
    fig = figures.datasets_figure(cross, 5)
    ax = fig.axes[0]
    assert ax.name == "polar"
    labels = [line.get_label() for line in ax.lines]
    assert labels[:3] == rules and "best single technique" in labels and "oracle bound" in labels
    closed = ax.lines[0]
    assert len(closed.get_ydata()) == len(names) + 1 and np.allclose(closed.get_ydata()[:3], [0.5, 0.55, 0.6])
    assert sorted(t.get_text() for t in ax.texts) == sorted(names)
    plt.close(fig)
    two = {"datasets": names[:2], "by_k": {"5": {**cross["by_k"]["5"],
                                                  "best_technique": {d: {"accuracy": 0.8} for d in names[:2]},
                                                  "oracle": {d: 0.95 for d in names[:2]}}}}
    fig = figures.datasets_figure(two, 5)
    assert fig.axes[0].name != "polar" and len(fig.axes[0].patches) == 2 * len(rules)  # grouped bars
    plt.close(fig)


def test_captions_name_each_figure():
    radar = figures.caption("radar_k5.png")
    assert radar.startswith("Performance bounds") and ", K = 5. Read: " in radar and "\n" not in radar  # what, how to read
    assert figures.caption("other.png") == "other.png"


def test_a_cropped_figure_is_cut_from_one_draw_as_savefig_would_crop_it(tmp_path, monkeypatch):
    """save() crops the drawn canvas to the artists (one draw); savefig(bbox_inches="tight") draws twice. Both
    give the same picture size, and a figure with an artist beyond the canvas falls back to savefig."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    correct = {"plurality": 96, "borda": 99, "condorcet": 101, "contingent": 96, "irv": 97}
    draws = []
    original = FigureCanvasAgg.draw
    monkeypatch.setattr(FigureCanvasAgg, "draw", lambda self, *a, **k: (draws.append(1), original(self, *a, **k))[1])
    figures.save(figures.radar(entry_of(correct, best=100, oracle=109), 111, 5), tmp_path / "one.png")
    assert len(draws) == 1
    fig = figures.radar(entry_of(correct, best=100, oracle=109), 111, 5)
    fig.savefig(tmp_path / "tight.png", dpi=figures.DPI, bbox_inches="tight", pad_inches=figures.CROP_PAD_INCHES)
    ours, tight = plt.imread(tmp_path / "one.png"), plt.imread(tmp_path / "tight.png")
    assert abs(ours.shape[0] - tight.shape[0]) <= 2 and abs(ours.shape[1] - tight.shape[1]) <= 2
    assert ours.std() > 0.05  # a picture, not a blank crop
    plt.close(fig)

    fig = figures._figure((3, 2), constrained=False)
    fig.subplots().plot([0, 1])
    fig.text(0.5, -0.5, "below the canvas")
    draws.clear()
    figures.save(fig, tmp_path / "beyond.png")
    assert len(draws) >= 2 and plt.imread(tmp_path / "beyond.png").shape[0] > 2 * figures.DPI  # taller: cropped by savefig
