"""Tables as CSV, LaTeX (booktabs) or Markdown text.

CSV keeps full precision (shortest round-trip float text); LaTeX and
Markdown round floats to a number of decimals, fixed-point by default or in
scientific notation for the columns named in ``scientific`` (the mantissa
then gets the decimals: 2 decimals = 3 significant digits, as Table II).
"""

from __future__ import annotations

import csv
import io
import numbers
from collections.abc import Collection
from enum import Enum

import numpy as np
from plpipe.report.numbers import MISSING, format_fixed, is_missing, scientific_parts
from plpipe.report.tables import Table

LATEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "\n": " ",  # a blank line would end the tabular's paragraph
    "\r": " ",
}


class TableFormat(Enum):
    """Output format of a table."""

    CSV = "csv"
    LATEX = "latex"
    MARKDOWN = "markdown"


def latex_escape(text: str) -> str:
    """Escape the characters LaTeX treats specially (``pl_1`` -> ``pl\\_1``); line breaks become spaces."""
    return "".join(LATEX_SPECIAL.get(char, char) for char in text)


def markdown_escape(text: str) -> str:
    """Keep a cell on one line and its pipes (and backslashes) literal."""
    return text.replace("\\", "\\\\").replace("|", r"\|").replace("\r", " ").replace("\n", " ")


def _is_bool(value: object) -> bool:
    return isinstance(value, (bool, np.bool_))


def _csv_cell(value: object) -> str:
    """Full-precision text of one cell for CSV (empty for missing)."""
    if is_missing(value):
        return ""
    if _is_bool(value):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    return str(value)


def _typeset_cell(value: object, fmt: TableFormat, decimals: int, scientific: bool) -> str:
    """Rounded, escaped text of one cell for LaTeX or Markdown."""
    if is_missing(value):
        return MISSING
    if _is_bool(value):
        return "yes" if value else "no"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        if not scientific:
            return format_fixed(float(value), decimals)
        parts = scientific_parts(float(value), decimals)
        if fmt is TableFormat.LATEX:
            return rf"${parts.mantissa} \times 10^{{{parts.exponent}}}$"
        return f"{parts.mantissa}e{parts.exponent:+03d}"
    text = str(value)
    return latex_escape(text) if fmt is TableFormat.LATEX else markdown_escape(text)


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not _is_bool(value)


def _alignment(cells: list[object]) -> str:
    """'c' for a yes/no column, 'r' for numbers (NaN included), 'l' for text or an empty column."""
    if cells and all(map(_is_bool, cells)):
        return "c"
    if cells and all(map(_is_number, cells)):
        return "r"
    return "l"


def _alignments(table: Table) -> list[str]:
    return [_alignment(table.column(name)) for name in table.columns]


def _csv(table: Table) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(table.columns)
    writer.writerows([_csv_cell(v) for v in row] for row in table.rows)
    return buffer.getvalue()


def _cells(table: Table, fmt: TableFormat, decimals: int, scientific: Collection[str]) -> list[list[str]]:
    flags = [name in scientific for name in table.columns]
    return [[_typeset_cell(v, fmt, decimals, flag) for v, flag in zip(row, flags)] for row in table.rows]


def _latex(table: Table, cells: list[list[str]]) -> str:
    spec = "".join(_alignments(table))
    lines = [rf"\begin{{tabular}}{{{spec}}}", r"\toprule"]
    lines.append(" & ".join(latex_escape(str(name)) for name in table.columns) + r" \\")
    lines.append(r"\midrule")
    lines.extend(" & ".join(row) + r" \\" for row in cells)
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def _markdown(table: Table, cells: list[list[str]]) -> str:
    rule = {"l": ":---", "r": "---:", "c": ":---:"}
    lines = ["| " + " | ".join(markdown_escape(str(name)) for name in table.columns) + " |"]
    lines.append("| " + " | ".join(rule[a] for a in _alignments(table)) + " |")
    lines.extend("| " + " | ".join(row) + " |" for row in cells)
    return "\n".join(lines) + "\n"


def format_table(table: Table, fmt: TableFormat, decimals: int = 2, scientific: Collection[str] = ()) -> str:
    """Text of a table in one format.

    Parameters
    ----------
    table : Table
        The table; its column names become the header.
    fmt : TableFormat
        CSV (full precision), LaTeX (booktabs tabular) or Markdown (pipe table).
    decimals : int
        Digits after the point of every float in LaTeX and Markdown
        (mantissa digits for ``scientific`` columns). Ignored for CSV.
    scientific : collection of str
        Float columns printed in scientific notation in LaTeX and Markdown.

    Returns
    -------
    str
        The table, ending with a newline. Booleans print as ``true``/``false``
        in CSV and ``yes``/``no`` otherwise; missing values as an empty CSV
        field and ``n/a`` otherwise.
    """
    if fmt is TableFormat.CSV:
        return _csv(table)
    cells = _cells(table, fmt, decimals, scientific)
    return _latex(table, cells) if fmt is TableFormat.LATEX else _markdown(table, cells)
