"""Table III and Table II laid out as the paper prints them, as LaTeX (booktabs).

The long tables of :mod:`plpipe.report.tables` (one row per experiment and
system) are the data; this module only arranges them:

* Table III (``means``): one row per system (the MLE last), the columns
  "Before removal [mm]" and "After removal [mm]", and the "True value range"
  row last.
* Table II (``resolution``): the rows "x direction [mm]" and "y direction
  [mm]" (scientific notation, as the paper) then the ratios R_x and R_y to
  the reference system (Eq. 27-28), one column per system.

Several experiments become column groups of one tabular, each headed by the
experiment's name over a ``\\cmidrule``; with a single experiment the table
has no group row and reads exactly as the paper's. A system an experiment
does not have gets ``--``. The first line is a comment naming the packages
the table needs (booktabs only: ``\\multicolumn`` is plain LaTeX).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from enum import Enum
from typing import Any

from plpipe.report.formatting import latex_escape
from plpipe.report.numbers import format_fixed, is_missing, scientific_parts
from plpipe.report.style import MLE, display_name
from plpipe.report.tables import Table

PACKAGES = ("booktabs",)
ABSENT = "--"  # a system this experiment does not have
MISSING_LATEX = "n/a"
RANGE_SEPARATOR = r" $\sim$ "  # the paper prints 48.35 ~ 48.95
RATIO_EXTRA_DECIMALS = 1  # ratios one decimal more than the resolutions' mantissas: 0.571 as Eq. 27


class Layout(Enum):
    """How a table is arranged: the paper's layout (LaTeX) or one row per experiment and system."""

    PAPER = "paper"
    LONG = "long"


Row = dict[str, Any]


def _by_experiment(table: Table) -> dict[str, dict[str, Row]]:
    """Rows of a long table grouped by experiment then system, both in table order."""
    groups: dict[str, dict[str, Row]] = {}
    for row in table.records():
        groups.setdefault(row["experiment"], {})[row["system"]] = row
    return groups


def _system_text(name: str, labels: Mapping[str, str]) -> str:
    return latex_escape(display_name(name, labels))


def _preamble(what: str, experiments: Sequence[str], column_spec: str) -> list[str]:
    """The package comment, the tabular's opening and its top rule."""
    names = ", ".join(experiments)
    return [
        f"% plpipe: {what} ({names}).",
        f"% Needs \\usepackage{{{','.join(PACKAGES)}}} in the preamble.",
        rf"\begin{{tabular}}{{{column_spec}}}",
        r"\toprule",
    ]


def _group_header(experiments: Sequence[str], widths: Sequence[int]) -> list[str]:
    """The experiment names over their columns with a ``\\cmidrule`` each; nothing for one experiment."""
    if len(experiments) < 2:
        return []
    cells, rules, first = [""], [], 2
    for name, width in zip(experiments, widths):
        cells.append(rf"\multicolumn{{{width}}}{{c}}{{{latex_escape(name)}}}")
        rules.append(rf"\cmidrule(lr){{{first}-{first + width - 1}}}")
        first += width
    return [" & ".join(cells) + r" \\", " ".join(rules)]


def _line(cells: Sequence[str]) -> str:
    return " & ".join(cells) + r" \\"


def _closing(lines: list[str]) -> str:
    return "\n".join([*lines, r"\bottomrule", r"\end{tabular}"]) + "\n"


def _union_of_systems(groups: dict[str, dict[str, Row]]) -> list[str]:
    """Every system of any experiment, in order of first appearance, the MLE last."""
    names = list(dict.fromkeys(name for rows in groups.values() for name in rows))
    return [n for n in names if n != MLE] + [n for n in names if n == MLE]


def means_latex(table: Table, decimals: int, labels: Mapping[str, str] | None = None) -> str:
    """Table III in the paper's layout.

    Parameters
    ----------
    table : Table
        :func:`plpipe.report.tables.means_table` (lengths in [mm]).
    decimals : int
        Digits after the point of every mean [mm] (2 as the paper).
    labels : dict of str to str, optional
        Display label of a system name; default the name as written
        (``mle`` as ``MLE``).

    Returns
    -------
    str
        The commented ``tabular``, ending with a newline.
    """
    labels = labels or {}
    groups = _by_experiment(table)
    experiments = list(groups)
    lines = _preamble("Table III, mean y before and after bias removal", experiments, "l" + "rr" * len(groups))
    lines += _group_header(experiments, [2] * len(groups))
    lines.append(_line(["", *["Before removal [mm]", "After removal [mm]"] * len(groups)]))
    lines.append(r"\midrule")
    for name in _union_of_systems(groups):
        cells = [_system_text(name, labels)]
        for rows in groups.values():
            row = rows.get(name)
            when = ("mean_y_before_mm", "mean_y_after_mm")
            cells += [ABSENT] * 2 if row is None else [format_fixed(row[key], decimals) for key in when]
        lines.append(_line(cells))
    lines.append(r"\midrule")
    ranges = []
    for rows in groups.values():
        first = next(iter(rows.values()))
        text = format_fixed(first["true_lo_mm"], decimals) + RANGE_SEPARATOR + format_fixed(first["true_hi_mm"], decimals)
        ranges += [text, text]
    lines.append(_line(["True value range", *ranges]))
    return _closing(lines)


def _scientific(value: float, decimals: int) -> str:
    if is_missing(value):
        return MISSING_LATEX
    parts = scientific_parts(float(value), decimals)
    return rf"${parts.mantissa} \times 10^{{{parts.exponent}}}$"


def _fixed(value: float, decimals: int) -> str:
    return MISSING_LATEX if is_missing(value) else format_fixed(float(value), decimals)


ResolutionRow = tuple[str, str, Callable[[float, int], str], int]  # heading, long-table column, cell format, extra decimals
RESOLUTION_BLOCKS: tuple[tuple[ResolutionRow, ...], ...] = (  # a \midrule between blocks
    ((r"$x$ direction [mm]", "res_x_mm", _scientific, 0), (r"$y$ direction [mm]", "res_y_mm", _scientific, 0)),
    ((r"$R_x$", "ratio_x", _fixed, RATIO_EXTRA_DECIMALS), (r"$R_y$", "ratio_y", _fixed, RATIO_EXTRA_DECIMALS)),
)


def resolution_latex(table: Table, decimals: int, labels: Mapping[str, str] | None = None) -> str:
    """Table II in the paper's layout: directions as rows, systems as columns.

    Parameters
    ----------
    table : Table
        :func:`plpipe.report.tables.resolution_table` (resolutions in [mm]).
    decimals : int
        Mantissa decimals of the resolutions (2 = three significant digits,
        as the paper); the ratios R_x, R_y get one more (0.571, Eq. 27).
    labels : dict of str to str, optional
        Display label of a system name; default the name as written.

    Returns
    -------
    str
        The commented ``tabular``, ending with a newline; the ratio rows are
        set off by a ``\\midrule``. Values of an experiment without a
        resolution analysis print as ``n/a``.
    """
    labels = labels or {}
    groups = _by_experiment(table)
    experiments = list(groups)
    widths = [len(rows) for rows in groups.values()]
    lines = _preamble("Table II, end-effector resolution at the mean pose", experiments, "l" + "r" * sum(widths))
    lines += _group_header(experiments, widths)
    lines.append(_line(["Resolution", *[_system_text(n, labels) for rows in groups.values() for n in rows]]))
    for block in RESOLUTION_BLOCKS:
        lines.append(r"\midrule")
        for heading, column, cell, extra in block:
            values = [cell(row[column], decimals + extra) for rows in groups.values() for row in rows.values()]
            lines.append(_line([heading, *values]))
    return _closing(lines)
