"""The report's figures, after the paper's: performance bounds (radar), PR curves, McNemar Z heatmap,
and the cross-dataset radar.

- Performance bounds, per K (`radar_kK.png`): one axis per rule, the radius its correct matches of
  the dataset's queries; each rule in its own colour (the same in every figure); the best single
  technique and the oracle bound (some technique's top-1 correct) as reference rings. The radius
  starts from a floor below the lowest value (stated in the title), not from 0, so the
  differences between rules are visible.
- PR curves (`pr_kK.png`): the rules (the paper's five and the best `BEST_RULES` others by the
  report's ranking, so the figure stays legible at 19 rules) beside the techniques (each ranks its
  top-1 matches by its top-1 score). Each curve starts at recall 0 with its first precision and steps
  to each point's precision (the area is the AUC-PR); the lines of a panel differ in line style and
  marker as well as colour (`STYLES`); past `PANEL_LINES` lines a plot splits into small multiples.
- Recall@N (`recall_kK.png`): R@N for N = 1..25 of every drawn rule (its fused ranking at K) and every
  technique (its full ballot, as deep as the ballots go), styled and split as the PR curves.
- McNemar (`mcnemar_kK.png`): Z of every rule (rows, by rank) against every rule and the best
  technique(s) (columns); the labels carry the stars and the exact-test dagger of `significance`,
  cells significant at 95% are framed; the text turns white on dark cells; the figure grows with
  the rules, so 19 stay readable.
- Localisation, posed runs only (`trajectory_kK.png`, `error_cdf_kK.png`): the map's poses, the
  queries' true poses and the decided places of the best-ranked rule and the best technique, coloured by
  position error, the wrong decisions (not in the ground truth) crossed and joined to their query; the
  empirical CDF of the position error of every rule and technique (a curve reaching 1 early is better;
  undecided queries keep it below 1).
- Across datasets (`datasets_kK.png`): one axis per dataset, the radius a rule's accuracy, one
  polygon per rule, plus the best technique's and the oracle's polygons (with fewer than three
  datasets, where a radar has no area, grouped bars instead).
"""
from __future__ import annotations

import textwrap
import weakref
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vpr_voter.evaluation import significance
from vpr_voter.voting.rules import PAPER_RULES, RULES

BEST_RULES = 5  # rules drawn beyond the paper's five: the best by the report's ranking
PANEL_LINES = 6  # more lines than this in one plot: small multiples
STYLES = (("-", "o"), ("--", "s"), (":", "^"), ("-.", "D"), ((0, (5, 1)), "v"), ((0, (3, 1, 1, 1, 1, 1)), "P"))
MARKERS_PER_LINE = 8
DPI = 100
BEST_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.6}
ORACLE_STYLE = {"color": "0.45", "linestyle": ":", "linewidth": 1.8}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


_FIXED: "weakref.WeakSet" = weakref.WeakSet()  # figures laid out at fixed positions (`_panel_figure`)


def _figure(figsize: tuple[float, float], constrained: bool = True):
    """A new Agg figure outside pyplot's registry (nothing to close), laid out once by constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained" if constrained else None)
    FigureCanvasAgg(fig)
    return fig


def chunks(names: Sequence[str], most: int = PANEL_LINES) -> list[list[str]]:
    """`names` in order, split into the fewest panels of at most `most`, as even as can be."""
    names = list(names)
    count = max(1, -(-len(names) // most))
    size = -(-len(names) // count) if names else 0
    return [names[i : i + size] for i in range(0, len(names), size)] if names else [[]]


def style(index: int, points: int) -> dict[str, Any]:
    """Line style and marker of the `index`th line of a panel (distinct up to `PANEL_LINES`), markers
    about `MARKERS_PER_LINE` a line, staggered so that lines sharing points do not hide each other's."""
    linestyle, marker = STYLES[index % len(STYLES)]
    every = max(1, points // MARKERS_PER_LINE)
    return {"linestyle": linestyle, "marker": marker, "markersize": 4.5, "markevery": (min(points - 1, 1 + index * every // len(STYLES)), every) if points > 1 else None}


def rule_colour(rule: str) -> tuple[float, float, float, float]:
    """A rule's colour, the same in every figure: tab20's dark shades first (the paper's five get
    five distinct ones), then its light shades."""
    from matplotlib import colormaps

    names = list(RULES)
    index = names.index(rule) if rule in names else len(names) + sum(map(ord, rule)) % 7
    order = list(range(0, 20, 2)) + list(range(1, 20, 2))
    return colormaps["tab20"](order[index % 20])


def technique_colour(index: int) -> tuple[float, float, float, float]:
    from matplotlib import colormaps

    return colormaps["Dark2"](index % 8)


def plotted_rules(entry: Mapping[str, Any], best: int = BEST_RULES) -> list[str]:
    """The rules a legible figure draws: the paper's five that were computed, and the `best` best of
    the others by the report's ranking (all of them when there are no more than that)."""
    ranking = list(entry.get("ranking") or entry["rules"])
    paper = [x for x in PAPER_RULES if x in entry["rules"]]
    others = [x for x in ranking if x not in paper][:best]
    return [x for x in ranking if x in paper or x in others]


def radius_floor(values: Sequence[float], top: float) -> float:
    """A round radius below the lowest of `values` (a quarter of their spread below it, at least 5%
    of `top`), never below 0, so the polygon does not crowd the rim."""
    from matplotlib.ticker import MaxNLocator

    low = float(min(values))
    pad = max(0.25 * (top - low), 0.05 * top)
    start = max(0.0, low - pad)
    ticks = MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10]).tick_values(start, top)
    below = [t for t in ticks if t <= start + 1e-12]
    return max(0.0, float(below[-1] if below else ticks[0]))


def low_outliers(values: Sequence[float]) -> list[int]:
    """Indices of values below Tukey's lower fence (Q1 - 1.5 IQR, and below the median by over 10%):
    a rule far behind the others, which would otherwise squash every other rule against the rim."""
    v = np.asarray(values, float)
    if len(v) < 4:
        return []
    q1, median, q3 = np.percentile(v, [25, 50, 75])
    fence = min(q1 - 1.5 * (q3 - q1), 0.9 * median)
    return [i for i, x in enumerate(v) if x < fence]


def _radar_axes(fig, labels: Sequence[str], floor: float, top: float, colours: Sequence[Any] | None = None):
    """A polar axes with one spoke per label (clockwise from the top), radius from `floor` to `top`,
    the radial tick labels between the first two spokes, the spoke labels outside the rim."""
    from matplotlib.ticker import MaxNLocator

    ax = fig.add_subplot(polar=True)
    angles = np.linspace(0, 2 * np.pi, len(labels), endpoint=False)
    ax.set_theta_offset(np.pi / 2)
    ax.set_theta_direction(-1)
    ax.set_ylim(floor, top)
    ticks = [t for t in MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]).tick_values(floor, top) if floor <= t <= top]
    ax.set_yticks(ticks)
    ax.set_yticklabels([f"{t:g}" for t in ticks], fontsize=7, color="0.35")
    ax.set_rlabel_position(float(np.degrees(angles[1] / 2)) if len(labels) > 1 else 22.5)
    ax.set_xticks(angles)
    ax.set_xticklabels([])
    for i, (angle, text) in enumerate(zip(angles, labels)):
        x = np.sin(angle)  # clockwise from the top: right half has x > 0
        ha = "left" if x > 0.15 else "right" if x < -0.15 else "center"
        va = "bottom" if np.cos(angle) > 0.5 else "top" if np.cos(angle) < -0.5 else "center"
        ax.text(angle, top + (top - floor) * 0.08, text, ha=ha, va=va, fontsize=8,
                color=colours[i] if colours is not None else "black", fontweight="bold" if colours is not None else None)
    ax.grid(True, color="0.85")
    return ax, angles


def radar(entry: Mapping[str, Any], frames: int, k: int | str, title: str = ""):
    """Performance bounds at one K: every computed rule's correct matches, the rings of the best
    technique and of the oracle bound."""
    rules = list(entry["rules"])
    values = [entry["rules"][x]["correct"] for x in rules]
    best = entry["best_technique"]
    oracle = entry.get("oracle_correct", round(entry["oracle"] * frames))
    top = float(frames)
    outliers = low_outliers(values)
    floor = radius_floor([v for i, v in enumerate(values) if i not in outliers] + [best["correct"], oracle], top)
    drawn = [max(v, floor) for v in values]  # an outlier sits at the centre; its label gives its count
    fig = _figure((7.2, 6.9), constrained=False)
    fig.subplots_adjust(bottom=1.2 / 6.9, top=1 - 0.77 / 6.9)  # room on the canvas for the legend below the rim
    colours = [rule_colour(x) for x in rules]
    ax, angles = _radar_axes(fig, [f"{x}\n{v}" for x, v in zip(rules, values)], floor, top, colours)
    closed = np.r_[angles, angles[:1]]
    ax.plot(closed, drawn + drawn[:1], color="0.3", linewidth=1.2, zorder=2)
    ax.fill(closed, drawn + drawn[:1], color="0.6", alpha=0.12, zorder=1)
    ax.scatter(angles, drawn, c=colours, s=46, zorder=3, edgecolors="black", linewidths=0.5)
    ring = np.linspace(0, 2 * np.pi, 200)
    ax.plot(ring, np.full_like(ring, best["correct"]), label=f"best single technique: {_names(best)} ({best['correct']})",
            **BEST_STYLE)
    ax.plot(ring, np.full_like(ring, oracle), label=f"oracle bound: some technique right ({oracle})", **ORACLE_STYLE)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), fontsize=8, frameon=False, ncol=1)
    below = f"; at the centre, below it: {', '.join(rules[i] for i in outliers)}" if outliers else ""
    ax.set_title((title + "\n" if title else "") + f"Correctly matched queries of {frames}, K = {k} "
                 f"(radius from {floor:g}{below})", fontsize=10, pad=34)
    return fig


def _names(best: Mapping[str, Any]) -> str:
    names = best.get("names") or [best["name"]]
    return names[0] if len(names) == 1 else " = ".join(names) + " (tie)"


def _grid(panels: int):
    """Rows and columns of `panels` small multiples: one row up to three, else two columns."""
    columns = panels if panels <= 3 else 2 if panels == 4 else 3
    return -(-panels // columns), columns


def _panel_figure(groups: Sequence[tuple[str, list[str]]], width: float = 4.2, height: float = 3.6):
    """A figure of one axes per (title, names) group, in `_grid` order, at fixed positions (no layout pass:
    the legends sit inside the axes); returns the figure and the axes."""
    rows, columns = _grid(len(groups))
    fig = _figure((width * columns, height * rows + 0.5), constrained=False)
    _FIXED.add(fig)  # fixed axes: saved as laid out, not cropped (one draw, not two)
    top = 1 - 0.5 / (height * rows + 0.5)
    fig.subplots_adjust(left=0.6 / (width * columns), right=1 - 0.15 / (width * columns), bottom=0.5 / (height * rows + 0.5),
                        top=top - 0.25 / (height * rows + 0.5), wspace=0.12, hspace=0.35)
    axes = fig.subplots(rows, columns, squeeze=False, sharex=True, sharey=True).ravel()
    for ax in axes[len(groups):]:
        ax.set_visible(False)
    return fig, axes[: len(groups)]


def _outer_labels(axes, x: str, y: str) -> None:
    """Axis labels on the outer panels only (the panels share their axes)."""
    for ax in axes:
        if ax.get_subplotspec().is_last_row() or not ax.get_subplotspec().is_first_col():
            ax.set_xlabel(x if ax.get_subplotspec().is_last_row() else "")
        if ax.get_subplotspec().is_first_col():
            ax.set_ylabel(y)
        ax.tick_params(labelbottom=True)


def _numbered(title: str, chunk: int, count: int) -> str:
    return f"{title} ({chunk + 1} of {count})" if count > 1 else title


def pr_figure(entry: Mapping[str, Any], k: int | str, title: str = "", best: int = BEST_RULES):
    """PR curves of the drawn rules and of every technique, in panels of at most `PANEL_LINES` lines."""
    rules = plotted_rules(entry, best)
    hidden = len(entry["rules"]) - len(rules)
    rule_title = f"Rules: the paper's five and the best {best} others" if hidden else "Rules"
    rule_panels, technique_panels = chunks(rules), chunks(list(entry["techniques"]))
    groups = ([("rule", _numbered(rule_title, i, len(rule_panels)), c) for i, c in enumerate(rule_panels)]
              + [("technique", _numbered("Techniques (top-1 ranked by its score)", i, len(technique_panels)), c)
                 for i, c in enumerate(technique_panels)])
    fig, axes = _panel_figure([(t, c) for _, t, c in groups])
    colours = {t: technique_colour(n) for n, t in enumerate(entry["techniques"])}
    for ax, (kind, panel_title, names) in zip(axes, groups):
        for i, name in enumerate(names):
            e = entry["rules" if kind == "rule" else "techniques"][name]
            precision, recall = e["pr_curve"]["precision"], e["pr_curve"]["recall"]
            x, y = [0.0, *recall], [precision[0] if precision else 0.0, *precision]
            ep = f", EP {e['extended_precision']:.3f}" if "extended_precision" in e else ""
            ax.step(x, y, where="pre", color=rule_colour(name) if kind == "rule" else colours[name],
                    linewidth=1.9 if kind == "rule" and name in PAPER_RULES else 1.3,
                    label=f"{name} (AUC {e['auc_pr']:.3f}{ep})", **style(i, len(x)))
        ax.set_title(panel_title, fontsize=9)
        ax.set(xlim=(0, 1.0), ylim=(0, 1.02))
        ax.grid(True, color="0.9")
        ax.legend(loc="lower left", fontsize=6.5, framealpha=0.85, handlelength=3.2)
    _outer_labels(axes, "recall", "precision")
    note = f"; {hidden} more rules in report.json" if hidden else ""
    fig.suptitle((title + ": " if title else "") + f"PR curves from the decision confidence, K = {k}{note}", fontsize=10)
    return fig


def recall_figure(entry: Mapping[str, Any], k: int | str, title: str = "", best: int = BEST_RULES):
    """Recall@N against N of the drawn rules (fused ranking at K) and every technique (full ballot)."""
    rules = plotted_rules(entry, best)
    rule_panels, technique_panels = chunks(rules), chunks(list(entry["techniques"]))
    groups = ([("rule", _numbered(f"Rules (fused ranking at K = {k})", i, len(rule_panels)), c)
               for i, c in enumerate(rule_panels)]
              + [("technique", _numbered("Techniques (full ballot)", i, len(technique_panels)), c)
                 for i, c in enumerate(technique_panels)])
    fig, axes = _panel_figure([(t, c) for _, t, c in groups], height=3.9)
    colours = {t: technique_colour(n) for n, t in enumerate(entry["techniques"])}
    depth = 1
    for ax, (kind, panel_title, names) in zip(axes, groups):
        for i, name in enumerate(names):
            rn = entry["rules" if kind == "rule" else "techniques"][name]["recall_at_n"]
            ns = sorted(int(n) for n in rn)
            depth = max(depth, ns[-1] if ns else 1)
            ax.plot(ns, [rn[str(n)] for n in ns], color=rule_colour(name) if kind == "rule" else colours[name],
                    linewidth=1.6, label=f"{name} (R@1 {rn['1']:.3f})" if "1" in rn else name, **style(i, len(ns)))
        ax.set_title(panel_title, fontsize=9)
        ax.grid(True, color="0.9")
        ax.legend(loc="lower right", fontsize=6.5, framealpha=0.85, handlelength=3.2)
    low = min((v for kind, _, names in groups for name in names
               for v in entry["rules" if kind == "rule" else "techniques"][name]["recall_at_n"].values()), default=0.0)
    axes[0].set(xlim=(0.5, depth + 0.5), ylim=(max(0.0, np.floor(low * 10 - 0.5) / 10 - 0.35), 1.02))  # room for the legend
    _outer_labels(axes, "N (first N places of the ranking)", "recall@N")
    fig.suptitle((title + ": " if title else "") + f"Recall@N, K = {k}: share of queries with a correct place "
                 "among the first N", fontsize=10)
    return fig


def mcnemar_figure(entry: Mapping[str, Any], k: int | str, title: str = ""):
    """The Z heatmap: rules by rank (rows) against rules and the best technique(s) (columns)."""
    from matplotlib import colormaps
    from matplotlib.patches import Rectangle

    rows = list(entry.get("ranking") or entry["rules"])
    columns, cells = significance.matrix(entry, rows)
    z = np.array([[np.nan if c is None else c["z"] for c in row] for row in cells], dtype=float)
    finite = np.abs(z[np.isfinite(z)])
    limit = max(float(finite.max()) if len(finite) else 0.0, 2.6)
    n_rows, n_cols = len(rows), len(columns)
    size = 8 if n_cols <= 8 else 7 if n_cols <= 14 else 6.5
    best = columns[n_rows:]
    labels = [c + " (technique)" if c in best else c for c in columns]
    # margins in inches, generous so that every label lies on the canvas (saved from one draw, then cropped):
    # a label character takes about 0.6 em (DejaVu Sans), the 45-degree column labels 0.71 of their length
    char = 0.6 * (size + 1) / 72
    left, right, top = 0.3 + char * max(map(len, rows)), 0.9, 0.55
    width = left + 0.62 * n_cols + 0.6 + right
    legend = textwrap.wrap(significance.LEGEND, max(60, int(13 * (width - left))))
    bottom = 0.35 + 0.71 * char * max(map(len, labels)) + 0.15 + len(legend) * 7 * 1.35 / 72
    height = bottom + 0.42 * n_rows + 0.4 + top
    fig = _figure((width, height), constrained=False)
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height)
    ax = fig.subplots()
    cmap = colormaps["RdBu"].with_extremes(bad="0.92")
    image = ax.imshow(np.ma.masked_invalid(z), cmap=cmap, vmin=-limit, vmax=limit, aspect="auto")
    ax.set_xticks(range(n_cols), labels, rotation=45, ha="right", fontsize=size + 1)
    ax.set_yticks(range(n_rows), rows, fontsize=size + 1)
    for i, row in enumerate(cells):
        for j, c in enumerate(row):
            if c is None:
                continue
            dark = abs(c["z"]) / limit > 0.55
            ax.text(j, i, significance.label(c), ha="center", va="center", fontsize=size,
                    color="white" if dark else "black", fontweight="bold" if c["significant"].get("95%") else None)
            if c["significant"].get("95%"):
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="black", linewidth=1.6))
    if best:
        ax.axvline(n_rows - 0.5, color="white", linewidth=4)
    fig.colorbar(image, label="McNemar Z (row vs column)", fraction=0.035, pad=0.02)
    ax.set_title((title + ": " if title else "") + f"Pairwise McNemar Z, K = {k}; framed: significant at 95%",
                 fontsize=10)
    ax.set_xlabel("\n".join(legend), fontsize=7, loc="left")
    return fig


def trajectory_figure(places: np.ndarray, truth: np.ndarray, panels: Sequence[tuple[str, np.ndarray, np.ndarray]],
                      k: int | str, title: str = "", scale_m: float = 25.0):
    """The route seen from above: the map's poses (`places` (N, 7), NaN rows unposed), the queries' true
    poses (`truth` (F, 7)) and, per panel (name, decided places (F,) ids, wrong (F,) bool), the decided
    places coloured by position error (0 to `scale_m`, beyond it the last colour), the wrong ones crossed
    and joined to their query."""
    from vpr_voter.evaluation.localisation import decision_errors

    fig = _figure((5.2 * len(panels) + 0.8, 5.0))
    axes = fig.subplots(1, len(panels), squeeze=False, sharex=True, sharey=True).ravel()
    errors = [decision_errors(ids, truth, places)[0] for _, ids, _ in panels]
    top = scale_m
    image = None
    for ax, (name, ids, wrong), error in zip(axes, panels, errors):
        ids = np.asarray(ids, np.int64)
        ok = (ids >= 0) & (ids < len(places))
        decided = np.full((len(ids), 2), np.nan)
        decided[ok] = places[ids[ok], :2]
        ax.plot(places[:, 0], places[:, 1], color="0.75", linewidth=1.0, marker=".", markersize=3, label="map poses")
        ax.scatter(truth[:, 0], truth[:, 1], s=22, facecolors="none", edgecolors="black", linewidths=0.7,
                   label="queries (true pose)")
        image = ax.scatter(decided[:, 0], decided[:, 1], c=np.nan_to_num(error, nan=top), cmap="viridis", vmin=0,
                           vmax=max(top, 1e-9), s=16, zorder=3, label="decided place (colour: error)")
        bad = np.asarray(wrong, bool) & ok
        if bad.any():
            ax.plot(np.c_[truth[bad, 0], decided[bad, 0], np.full(bad.sum(), np.nan)].ravel(),
                    np.c_[truth[bad, 1], decided[bad, 1], np.full(bad.sum(), np.nan)].ravel(), color="red", linewidth=0.7)
        ax.scatter(decided[bad, 0], decided[bad, 1], marker="x", color="red", s=34, zorder=4,
                   label=f"wrong ({int(bad.sum())} of {len(ids)})")
        ax.set_title(name, fontsize=9)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)")
        ax.grid(True, color="0.92")
        ax.legend(loc="best", fontsize=7, framealpha=0.85)
    axes[0].set_ylabel("y (m)")
    if image is not None:
        fig.colorbar(image, ax=list(axes), label="position error of the decided place (m)", shrink=0.85, extend="max")
    fig.suptitle((title + ": " if title else "") + f"The route and the decided places, K = {k}", fontsize=10)
    return fig


def error_cdf_figure(errors: Mapping[str, np.ndarray], rules: Sequence[str], k: int | str, radii: Sequence[float] = (),
                     title: str = ""):
    """The empirical CDF of the position error (m) of each rule and technique (`errors`: name -> (Q,) errors
    over the posed queries, NaN where undecided: the curve ends below 1 by their share); `rules` names
    which are rules (drawn in their colours), the others techniques; dotted verticals at `radii`."""
    names = list(errors)
    groups = ([("Rules", c) for c in chunks([n for n in names if n in rules])]
              + [("Techniques", c) for c in chunks([n for n in names if n not in rules])])
    groups = [(t, c) for t, c in groups if c]
    fig, axes = _panel_figure(groups)
    finite = np.concatenate([e[np.isfinite(e)] for e in errors.values()]) if errors else np.zeros(0)
    right = float(finite.max()) * 1.2 if len(finite) else 1.0
    left = min(0.1, float(finite[finite > 0].min()) * 0.8) if (finite > 0).any() else 0.1  # a log axis
    for ax, (kind, names_) in zip(axes, groups):
        for i, name in enumerate(names_):
            e = np.asarray(errors[name], float)
            x = np.sort(e[np.isfinite(e)])
            y = np.arange(1, len(x) + 1) / max(len(e), 1)
            x, y = np.r_[left, np.maximum(x, left), right], np.r_[0.0, y, y[-1] if len(y) else 0.0]
            ax.step(x, y, where="post", color=rule_colour(name) if kind == "Rules" else technique_colour(i),
                    linewidth=1.6, label=f"{name} (median {np.median(x[1:-1]):.1f} m)" if len(x) > 2 else name,
                    **style(i, len(x)))
        for radius in radii:
            ax.axvline(radius, color="0.6", linestyle=":", linewidth=0.8)
        ax.set_title(kind, fontsize=9)
        ax.grid(True, color="0.92")
        ax.legend(loc="lower right", fontsize=6.5, framealpha=0.85, handlelength=3.2)
    axes[0].set(xscale="log", xlim=(left, max(right, left * 10)), ylim=(0, 1.02))
    _outer_labels(axes, "position error of the decided place (m)", "share of posed queries")
    fig.suptitle((title + ": " if title else "") + f"Position error, cumulative, K = {k}", fontsize=10)
    return fig


def write_localisation_figures(folder: Path, report: Mapping[str, Any], data: Mapping[str, Any]) -> list[str]:
    """Trajectory and error-CDF figures of every K of a posed run into `folder`; returns the file names.
    `data`: `localisation.figure_data`'s poses and decisions."""
    names = []
    for k, decisions in data["by_k"].items():
        entry = report["by_k"].get(k, {})
        best_rule = (entry.get("ranking") or list(decisions["rules"]))[0]
        best_technique = (entry.get("best_technique", {}).get("names") or list(decisions["techniques"]))[0]
        panels = [(f"rule {best_rule} (ranked first)", *decisions["rules"][best_rule]),
                  (f"technique {best_technique} (best single technique)", *decisions["techniques"][best_technique])]
        save(trajectory_figure(data["places"], data["truth"], panels, k, scale_m=max(data.get("radii", (25.0,)))),
             folder / f"trajectory_k{k}.png")
        posed = np.isfinite(data["truth"][:, 0])
        errors = {name: errs[posed] for name, errs in decisions["errors"].items()}
        save(error_cdf_figure(errors, list(decisions["rules"]), k, data.get("radii", ())), folder / f"error_cdf_k{k}.png")
        names += [f"trajectory_k{k}.png", f"error_cdf_k{k}.png"]
    return names


def datasets_figure(cross: Mapping[str, Any], k: int | str):
    """Across datasets at one K: a rule's accuracy on each dataset (one axis each), one polygon per
    drawn rule, the best technique's and the oracle's polygons."""
    plt = _pyplot()
    entry = cross["by_k"][str(k)]
    names = cross["datasets"]
    rules = entry["plotted_rules"]
    best = [entry["best_technique"][d]["accuracy"] for d in names]
    oracle = [entry["oracle"][d] for d in names]
    values = {rule: [entry["accuracy"][rule].get(d, np.nan) for d in names] for rule in rules}
    every = [v for vs in values.values() for v in vs if np.isfinite(v)] + best + oracle
    if len(names) < 3:
        fig, ax = plt.subplots(figsize=(1.8 + 0.5 * len(rules) * len(names), 4.6))
        width = 0.8 / max(len(rules), 1)
        for i, rule in enumerate(rules):
            ax.bar(np.arange(len(names)) + (i - (len(rules) - 1) / 2) * width, values[rule], width,
                   color=rule_colour(rule), label=rule)
        for d in range(len(names)):
            ax.hlines(best[d], d - 0.45, d + 0.45, label="best single technique" if d == 0 else None, **BEST_STYLE)
            ax.hlines(oracle[d], d - 0.45, d + 0.45, label="oracle bound" if d == 0 else None, **ORACLE_STYLE)
        ax.set_xticks(range(len(names)), names)
        ax.set_ylim(radius_floor(every, 1.0), 1.0)
        ax.set_ylabel("accuracy (top-1 correct)")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=7, ncol=4, frameon=False)
        ax.set_title(f"Rules across datasets, K = {k} (a radar needs three datasets)", fontsize=10)
        return fig
    floor = radius_floor(every, 1.0)
    fig = plt.figure(figsize=(7.4, 6.8))
    ax, angles = _radar_axes(fig, names, floor, 1.0)
    closed = np.r_[angles, angles[:1]]
    for rule in rules:
        v = np.nan_to_num(np.asarray(values[rule], float), nan=floor)
        ax.plot(closed, np.r_[v, v[:1]], color=rule_colour(rule), linewidth=1.8 if rule in PAPER_RULES else 1.2,
                marker="o", markersize=3.5, label=rule)
    ax.plot(closed, best + best[:1], label="best single technique", **BEST_STYLE)
    ax.plot(closed, oracle + oracle[:1], label="oracle bound", **ORACLE_STYLE)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), fontsize=7, ncol=4, frameon=False)
    ax.set_title(f"Accuracy of the rules across datasets, K = {k} (radius from {floor:g})", fontsize=10, pad=34)
    return fig


CROP_PAD_INCHES = 0.1  # white margin kept around the artists of a cropped figure (savefig's pad_inches)


def save(fig, path: Path) -> None:
    """Write `fig` as PNG at `DPI`: a figure with a layout engine (constrained) or fixed axes
    (`_panel_figure`) as laid out; any other cropped to its artists plus `CROP_PAD_INCHES`. The crop is cut
    from the one drawn canvas when the artists lie on it; artists beyond the canvas (a legend below the
    figure) make savefig draw it again on a larger one."""
    fixed = fig.get_layout_engine() is not None or fig in _FIXED
    if fixed or not _save_cropped(fig, path):
        fig.savefig(path, dpi=DPI, bbox_inches=None if fixed else "tight")
    if fig.canvas.manager is not None:  # a pyplot figure (those of `_figure` are outside pyplot)
        _pyplot().close(fig)


def _save_cropped(fig, path: Path) -> bool:
    """Draw `fig` once and write the part of the canvas holding its artists; False (nothing written) when
    some artist lies beyond the canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.image import imsave

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    fig.set_dpi(DPI)
    canvas.draw()
    box = fig.get_tightbbox(canvas.get_renderer()).padded(CROP_PAD_INCHES).transformed(fig.dpi_scale_trans)
    pixels = np.asarray(canvas.buffer_rgba())
    height, width = pixels.shape[:2]
    x0, y0, x1, y1 = (int(round(v)) for v in box.extents)
    if x0 < 0 or y0 < 0 or x1 > width or y1 > height:
        return False
    imsave(path, pixels[height - y1:height - y0, x0:x1], format="png", dpi=DPI)
    return True


CAPTIONS = {"radar": ("Performance bounds: correct matches of each rule, the best technique and the oracle",
                      "farther out is better; the dashed ring is the best technique, the dotted one the oracle"),
            "pr": ("PR curves of the rules and the techniques",
                   "up and to the right is better; the legend gives AUC-PR and Extended Precision"),
            "recall": ("Recall@N of the rules (fused ranking at K) and the techniques (full ballots)",
                       "higher is better; a curve that flattens has found all it will within its ranking"),
            "mcnemar": ("McNemar's test: Z of each rule against the others and the best technique",
                        "red: the row is right more often; framed cells are significant at 95%"),
            "trajectory": ("The route: map poses, queries' true poses and the decided places of the best rule and "
                           "technique", "dark dots are close decisions; a red cross is a wrong one, its line leads "
                           "to its query"),
            "error_cdf": ("Position error of the decided places, cumulative, per rule and technique",
                          "a curve reaching 1 sooner is better; it stays below 1 by the share of undecided queries"),
            "datasets": ("The rules across datasets: accuracy on each, the best technique and the oracle",
                         "farther out is better on that dataset's axis")}
LOCALISATION = ("trajectory", "error_cdf")  # figures of the localisation section


def kind_of(name: str) -> str:
    """The figure kind of a report file name ("error_cdf_k5.png" -> "error_cdf"), "" for others."""
    kind, _, k = name.rsplit(".", 1)[0].rpartition("_k")
    return kind if kind in CAPTIONS and k.isdigit() else ""


def caption(name: str) -> str:
    """The one-line caption of a figure file the report writes: what it shows and how to read it
    ("radar_k5.png" -> "Performance bounds: ..., K = 5. Read: farther out is better; ...")."""
    kind = kind_of(name)
    if not kind:
        return name
    what, read = CAPTIONS[kind]
    return f"{what}, K = {name.rsplit('.', 1)[0].rpartition('_k')[2]}. Read: {read}."


def write_figures(folder: Path, report: Mapping[str, Any]) -> list[str]:
    """Radar, PR, recall@N and McNemar figures of every K into `folder`; returns the file names."""
    names = []
    for k, entry in report["by_k"].items():
        if not entry["rules"]:
            continue
        for kind, draw in (("radar", lambda: radar(entry, report["frames"], k)), ("pr", lambda: pr_figure(entry, k)),
                           ("recall", lambda: recall_figure(entry, k)), ("mcnemar", lambda: mcnemar_figure(entry, k))):
            save(draw(), folder / f"{kind}_k{k}.png")
            names.append(f"{kind}_k{k}.png")
    return names
