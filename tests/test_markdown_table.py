"""vpr_msgs_py.markdown.pipe_table: the one writer of the Markdown tables of the docs and the reports."""
from __future__ import annotations

import pytest

from vpr_msgs_py.markdown import pipe_table


def test_header_separator_and_rows():
    assert pipe_table(["rule", "K", "accuracy"], [["borda", "5", "0.874"], ["irv", "5", "0.865"]], "lrr") == [
        "| rule | K | accuracy |", "| --- | ---: | ---: |", "| borda | 5 | 0.874 |", "| irv | 5 | 0.865 |"]


def test_one_letter_aligns_every_column_and_a_table_may_have_no_rows():
    assert pipe_table(["a", "b"], []) == ["| a | b |", "| --- | --- |"]
    assert pipe_table(["a", "b"], iter([["1", "2"]]), "r") == ["| a | b |", "| ---: | ---: |", "| 1 | 2 |"]


def test_an_empty_cell_is_padded_and_a_blank_one_is_one_space():
    assert pipe_table(["rule", None, "definition"], [["`dowdall`", "", "points"]]) == [
        "| rule | | definition |", "| --- | --- | --- |", "| `dowdall` |  | points |"]
    assert pipe_table(["rule", "mean rank", "best on"], [["oracle bound", None, None]])[-1] == "| oracle bound | | |"


@pytest.mark.parametrize("align", ["lr", "lrrr", "lrx"])
def test_an_align_that_does_not_fit_the_columns_is_refused(align):
    with pytest.raises(ValueError, match="one letter of l/r for every column"):
        pipe_table(["a", "b", "c"], [], align)


def test_a_row_of_another_width_is_refused():
    with pytest.raises(ValueError, match=r"a table row of 2 cells under 3 columns \(\| x \| y \|\)"):
        pipe_table(["a", "b", "c"], [["1", "2", "3"], ["x", "y"]])
