"""McNemar's tests of the report: every rule against every other rule and against the best single
technique(s), as JSON cells, labels and Markdown tables.

A cell "A vs B" holds Nsf (A right, B wrong), Nfs (A wrong, B right), the paper's Z = (Nsf - Nfs) /
sqrt(Nsf + Nfs), the exact two-sided binomial p, `test` (which test decided the marks: "exact" when
Nsf + Nfs < 25, else "z"; see `metrics.mcnemar`) and `significant` per level (90/95/99%).
Its label is Z with one star per level reached (* 90%, ** 95%, *** 99%) and a dagger where the exact
test decided, e.g. "+2.24*†".
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from vpr_msgs_py.markdown import pipe_table
from vpr_voter.evaluation.metrics import ALPHAS, EXACT, EXACT_BELOW, mcnemar

DIGITS = 6
LEVELS = ("90%", "95%", "99%")
EXACT_MARK = "†"
LEGEND = (f"Z = (Nsf − Nfs) / √(Nsf + Nfs), row against column (positive: the row is right more often); "
          f"* / ** / ***: significant at 90 / 95 / 99%; {EXACT_MARK}: decided by the exact binomial test "
          f"(Nsf + Nfs < {EXACT_BELOW}), the others by Z.")


def cell(correct_a: np.ndarray, correct_b: np.ndarray) -> dict[str, Any]:
    """The JSON cell of McNemar's test of A (correct flags) against B."""
    test = mcnemar(correct_a, correct_b)
    return {"a_only": test.a_only, "b_only": test.b_only, "z": round(test.z, DIGITS),
            "p_value": round(test.p_value, DIGITS), "significant": test.significant, "test": test.test}


def pairwise(correct: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Cells "a vs b" of every ordered pair of distinct entries of `correct` (name -> correct flags)."""
    return {f"{a} vs {b}": cell(correct[a], correct[b]) for a in correct for b in correct if a != b}


def against(rules: Mapping[str, np.ndarray], techniques: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Cells "rule vs technique" of every rule against every technique given (the best ones)."""
    return {f"{rule} vs {t}": cell(rules[rule], techniques[t]) for rule in rules for t in techniques}


def significant_pairs(cells: Mapping[str, Mapping[str, Any]], level: str = "95%") -> list[tuple[str, str]]:
    """The unordered pairs ("a", "b"), a < b, whose cell "a vs b" (or "b vs a") is significant at `level`."""
    return sorted({tuple(sorted(key.split(" vs "))) for key, c in cells.items() if c["significant"].get(level)})


def verdict(cells: Mapping[str, Mapping[str, Any]], level: str = "95%") -> str:
    """One line of what the cells' tests found at `level`: "no pair differs significantly at alpha 0.05", or
    the pairs that do ("these pairs differ significantly at alpha 0.05: a and b, c and d; no other pair does")."""
    alpha = f"alpha {ALPHAS[level]:g}"
    pairs = significant_pairs(cells, level)
    if not pairs:
        return f"no pair differs significantly at {alpha}"
    return f"these pairs differ significantly at {alpha}: " + ", ".join(f"{a} and {b}" for a, b in pairs) + "; no other pair does"


def level(entry: Mapping[str, Any]) -> str:
    """The highest level at which the cell is significant, or ""."""
    reached = [name for name in LEVELS if entry["significant"].get(name)]
    return reached[-1] if reached else ""


def stars(entry: Mapping[str, Any]) -> str:
    return "*" * sum(bool(entry["significant"].get(name)) for name in LEVELS)


def label(entry: Mapping[str, Any]) -> str:
    """Z with its stars and, where the exact test decided, the dagger: "+2.24*†"."""
    return f"{entry['z']:+.2f}{stars(entry)}{EXACT_MARK if entry['test'] == EXACT else ''}"


def matrix(entry: Mapping[str, Any], rows: list[str]) -> tuple[list[str], list[list[dict[str, Any] | None]]]:
    """Columns (the rules `rows`, then the best techniques) and the cells of each row (None on the diagonal)."""
    best = list(entry.get("best_technique", {}).get("names", []))
    columns = rows + best
    cells = []
    for a in rows:
        row = []
        for b in columns:
            if a == b:
                row.append(None)
            elif b in rows:
                row.append(entry["mcnemar"].get(f"{a} vs {b}"))
            else:
                row.append(entry.get("mcnemar_best", {}).get(f"{a} vs {b}"))
        cells.append(row)
    return columns, cells


def markdown(entry: Mapping[str, Any], rows: list[str]) -> list[str]:
    """The Z table (rules by rank, against each other and the best techniques) and the legend."""
    columns, cells = matrix(entry, rows)
    best = set(columns) - set(rows)
    head = [f"{c} (technique)" if c in best else c for c in columns]
    lines = pipe_table(["McNemar Z", *head], ([a, *("" if c is None else _md(label(c)) for c in row)]
                                             for a, row in zip(rows, cells)), "l" + "r" * len(columns))
    exact = sum(c is not None and c["test"] == EXACT for row in cells for c in row)
    total = sum(c is not None for row in cells for c in row)
    return lines + ["", f"{_md(LEGEND)} Here the exact test decided {exact} of {total} cells.", ""]


def _md(text: str) -> str:
    """Stars as literal Markdown (not emphasis)."""
    return text.replace("*", "\\*")
