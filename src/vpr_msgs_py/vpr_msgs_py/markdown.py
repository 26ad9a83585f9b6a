"""Markdown pipe tables, as docs/ros-interface.md, docs/voting-rules.md and the evaluation reports write them.

A line of a table is `| a | b |`: each cell between a space and ` |`, so "" is an empty cell (`|  |`);
None is a blank cell, one space (`| |`: the unnamed column of the rule table, the summary rows of the
cross-dataset table). Under the header, a column is left aligned ("l": `---`, text) or right aligned
("r": `---:`, numbers).
"""
from __future__ import annotations

from typing import Iterable, Sequence

Cell = str | None
SEPARATORS = {"l": "---", "r": "---:"}


def row(cells: Sequence[Cell]) -> str:
    """One line of a table: `| a | b |`, a None cell blank (`| |`)."""
    return "|" + "".join(" |" if cell is None else f" {cell} |" for cell in cells)


def pipe_table(header: Sequence[Cell], rows: Iterable[Sequence[Cell]], align: str = "l") -> list[str]:
    """The lines of a table: the header, the separator of the columns' alignments, the rows. `align`: one
    letter per column ("l" left, "r" right), or one letter for every column."""
    aligns = align * len(header) if len(align) == 1 else align
    if len(aligns) != len(header) or not set(aligns) <= set(SEPARATORS):
        raise ValueError(f"align {align!r} for a table of {len(header)} columns: give one letter of "
                         f"{'/'.join(SEPARATORS)} for every column, or one for all")
    lines = [row(header), row([SEPARATORS[a] for a in aligns])]
    for cells in rows:
        if len(cells) != len(header):
            raise ValueError(f"a table row of {len(cells)} cells under {len(header)} columns ({row(cells)}): "
                             "give every row one cell per column")
        lines.append(row(cells))
    return lines
