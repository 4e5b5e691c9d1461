"""CSV, LaTeX (booktabs) and Markdown text of tables; number formats and display names."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.report.formatting import TableFormat, format_table, latex_escape, markdown_escape
from plpipe.report.numbers import format_fixed, format_scientific, scientific_parts
from plpipe.report.style import display_name, series_colours
from plpipe.report.tables import Table

SETTINGS = settings(max_examples=50, deadline=None)


@pytest.fixture
def tiny() -> Table:
    return Table(
        ("name", "value_mm", "res_mm", "inside", "count"),
        (("pl_1", 48.699999999999996, 6.0149e-3, True, 3), ("a|b & 50%", -0.004, np.nan, False, 12)),
    )


def test_csv_keeps_full_precision(tiny):
    assert format_table(tiny, TableFormat.CSV) == (
        "name,value_mm,res_mm,inside,count\n"
        "pl_1,48.699999999999996,0.0060149,true,3\n"
        "a|b & 50%,-0.004,,false,12\n"
    )


def test_latex_is_booktabs_escaped_and_rounded(tiny):
    assert format_table(tiny, TableFormat.LATEX, decimals=2, scientific=("res_mm",)) == (
        "\\begin{tabular}{lrrcr}\n"
        "\\toprule\n"
        "name & value\\_mm & res\\_mm & inside & count \\\\\n"
        "\\midrule\n"
        "pl\\_1 & 48.70 & $6.01 \\times 10^{-3}$ & yes & 3 \\\\\n"
        "a|b \\& 50\\% & 0.00 & n/a & no & 12 \\\\\n"
        "\\bottomrule\n"
        "\\end{tabular}\n"
    )


def test_markdown_is_a_pipe_table(tiny):
    assert format_table(tiny, TableFormat.MARKDOWN, decimals=3, scientific=("res_mm",)) == (
        "| name | value_mm | res_mm | inside | count |\n"
        "| :--- | ---: | ---: | :---: | ---: |\n"
        "| pl_1 | 48.700 | 6.015e-03 | yes | 3 |\n"
        "| a\\|b & 50% | -0.004 | n/a | no | 12 |\n"
    )


@SETTINGS
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=1, max_size=20))
def test_csv_round_trips_every_float_exactly(values):
    table = Table(("v",), tuple((v,) for v in values))
    back = pd.read_csv(io.StringIO(format_table(table, TableFormat.CSV)), float_precision="round_trip")
    np.testing.assert_array_equal(back["v"].to_numpy(dtype=float), np.asarray(values, dtype=float))


@SETTINGS
@given(st.text(max_size=30))
def test_latex_escape_leaves_no_active_character(text):
    escaped = latex_escape(text)
    # remove the escapes we emit; nothing special may remain
    stripped = escaped
    for token in (r"\textbackslash{}", r"\textasciitilde{}", r"\textasciicircum{}"):
        stripped = stripped.replace(token, "")
    for char in "&%$#_{}":
        stripped = stripped.replace("\\" + char, "")
    assert not any(char in stripped for char in "\\&%$#_{}~^\n\r")


@SETTINGS
@given(st.text(max_size=30))
def test_markdown_escape_keeps_one_cell(text):
    escaped = markdown_escape(text)
    assert "\n" not in escaped and "\r" not in escaped
    unescaped, rest = [], escaped
    while rest:  # read it back as Markdown does: a backslash makes the next character literal
        if rest[0] == "|":
            pytest.fail(f"unescaped pipe in {escaped!r}")
        step = 2 if rest[0] == "\\" else 1
        unescaped.append(rest[step - 1])
        rest = rest[step:]
    assert "".join(unescaped) == text.replace("\r", " ").replace("\n", " ")


@pytest.mark.parametrize(
    ("value", "decimals", "text"),
    [(48.7, 2, "48.70"), (48.705000001, 2, "48.71"), (-0.001, 2, "0.00"), (-1.5, 1, "-1.5"), (np.nan, 2, "n/a"),
     (None, 2, "n/a")],
)
def test_format_fixed(value, decimals, text):
    assert format_fixed(value, decimals) == text


@pytest.mark.parametrize(
    ("value", "mantissa", "exponent"),
    [(6.01e-3, "6.01", -3), (9.8349e-3, "9.83", -3), (9.996e-3, "1.00", -2), (0.0, "0.00", 0), (-1.5e4, "-1.50", 4)],
)
def test_scientific_parts_give_three_significant_digits(value, mantissa, exponent):
    parts = scientific_parts(value, 2)
    assert (parts.mantissa, parts.exponent) == (mantissa, exponent)
    assert format_scientific(value, 2) == f"{value:.2e}"


@pytest.mark.parametrize(
    ("name", "labels", "shown"),
    [("manipulator", None, "manipulator"), ("pl_left", None, "pl_left"), ("PL1", {}, "PL1"), ("mle", None, "MLE"),
     ("pl1", {"pl1": "PL 1 (left)"}, "PL 1 (left)"), ("pl2", {"pl1": "PL 1"}, "pl2"), ("mle", {"mle": "Fused"}, "Fused"),
     ("pl1", {"pl1": ""}, "pl1")],
)
def test_display_names_are_the_label_or_the_name_as_written(name, labels, shown):
    assert display_name(name, labels) == shown


def test_series_get_the_paper_colours_and_others_distinct_ones():
    colours = series_colours(["manipulator", "pl1", "pl2", "pl3", "arm2", "mle"])
    assert colours["manipulator"] == "black" and colours["pl1"] == "tab:red"
    assert colours["pl2"] == "tab:blue" and colours["mle"] == "tab:purple"
    assert len(set(colours.values())) == 6


@SETTINGS
@given(
    st.lists(
        st.tuples(st.text(max_size=12), st.floats(allow_nan=True, allow_infinity=False, width=64), st.booleans()),
        max_size=8,
    ),
    st.integers(0, 6),
)
def test_every_format_keeps_one_line_per_row_and_one_cell_per_column(rows, decimals):
    table = Table(("name", "value", "flag"), tuple(rows))
    markdown = format_table(table, TableFormat.MARKDOWN, decimals).removesuffix("\n").split("\n")
    assert len(markdown) == len(rows) + 2
    for line in markdown:  # 4 unescaped pipes around 3 cells
        assert line.replace("\\\\", "").replace("\\|", "").count("|") == 4
    latex = format_table(table, TableFormat.LATEX, decimals).removesuffix("\n").split("\n")
    assert len(latex) == len(rows) + 6 and latex[1] == "\\toprule" and latex[-2] == "\\bottomrule"
    for line in latex[2:3] + latex[4:-2]:  # 2 unescaped ampersands between 3 cells
        assert line.replace("\\&", "").count("&") == 2 and line.endswith(" \\\\")
    value_cells = [line.rsplit(" & ", 2)[1] for line in latex[4:-2]]
    value_cells += [line.removesuffix(" |").rsplit(" | ", 2)[1] for line in markdown[2:]]
    for cell in value_cells:  # every float rounded to the asked decimals (or n/a)
        assert cell == "n/a" or (len(cell.split(".")[-1]) == decimals if decimals else "." not in cell)


@pytest.mark.parametrize(
    ("cells", "alignment"),
    [([True, np.bool_(False)], "c"), ([1.5, np.nan, 3], "r"), ([np.float32(2.0)], "r"), (["a", 1.0], "l"),
     ([True, 1.0], "l"), ([], "l")],
)
def test_column_alignment_follows_the_cells(cells, alignment):
    """Yes/no columns centred, numbers (NaN included) right, text and mixed columns left, as pandas' dtypes did."""
    rule = {"c": "| :---: |", "r": "| ---: |", "l": "| :--- |"}[alignment]
    assert format_table(Table(("c",), tuple((cell,) for cell in cells)), TableFormat.MARKDOWN).split("\n")[1] == rule


def test_table_records_and_columns():
    table = Table.from_records(("a", "b"), [{"b": 2, "a": 1}, {"a": 3, "b": 4}])
    assert table.rows == ((1, 2), (3, 4))
    assert table.records() == [{"a": 1, "b": 2}, {"a": 3, "b": 4}]
    assert table.column("b") == [2, 4]
