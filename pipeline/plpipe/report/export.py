"""``plpipe export``: one paper table across many processed experiments.

The CLI resolves its PROCESSED_DIR arguments with :func:`load_checks` and
prints or writes :func:`export_table`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from enum import Enum
from pathlib import Path
from typing import Any

from plpipe.errors import InputError
from plpipe.report.formatting import TableFormat, format_table
from plpipe.report.latex_layout import Layout, means_latex, resolution_latex
from plpipe.report.tables import RESOLUTION_SCIENTIFIC, Table, means_table, resolution_table

CHECK_FILE = "check.json"


class TableKind(Enum):
    """Which paper table to export."""

    MEANS = "means"  # Table III
    RESOLUTION = "resolution"  # Table II


BUILDERS: dict[TableKind, Callable[[Sequence[Mapping[str, Any]]], Table]] = {
    TableKind.MEANS: means_table,
    TableKind.RESOLUTION: resolution_table,
}
SCIENTIFIC: dict[TableKind, tuple[str, ...]] = {TableKind.MEANS: (), TableKind.RESOLUTION: RESOLUTION_SCIENTIFIC}
PAPER_LATEX: dict[TableKind, Callable[[Table, int], str]] = {
    TableKind.MEANS: means_latex,
    TableKind.RESOLUTION: resolution_latex,
}


def default_layout(fmt: TableFormat) -> Layout:
    """The paper's layout for LaTeX, one row per experiment and system for CSV and Markdown."""
    return Layout.PAPER if fmt is TableFormat.LATEX else Layout.LONG


def check_files(processed_dir: Path) -> list[Path]:
    """``check.json`` of one experiment folder, or of every experiment anywhere under a processed root.

    A lab's tree nests experiments in folders (``processed/2026-01/run1``);
    hidden folders (the stage records in ``.stages``) are not searched.

    Raises
    ------
    InputError
        The folder does not exist or holds no check.json at either level.
    """
    processed_dir = Path(processed_dir)
    if not processed_dir.is_dir():
        raise InputError("not a directory", file=processed_dir)
    own = processed_dir / CHECK_FILE
    if own.is_file():
        return [own]
    found = sorted(
        path for path in processed_dir.rglob(CHECK_FILE)
        if not any(part.startswith(".") for part in path.relative_to(processed_dir).parts)
    )
    if not found:
        raise InputError(
            f"no {CHECK_FILE} here nor in any experiment folder below (run `plpipe check` first)", file=processed_dir
        )
    return found


def read_check(path: Path) -> dict[str, Any]:
    """Parse one check.json, naming the file in any error."""
    try:
        check = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(f"cannot read check results: {error}", file=path) from error
    if not isinstance(check, dict):
        raise InputError("check results must be a JSON object", file=path)
    return check


def load_checks(processed_dirs: Sequence[Path]) -> list[dict[str, Any]]:
    """Check dicts of every experiment under the given folders, in argument then path order."""
    return [read_check(path) for directory in processed_dirs for path in check_files(directory)]


def export_table(
    checks: Sequence[Mapping[str, Any]],
    kind: TableKind,
    fmt: TableFormat,
    decimals: int = 2,
    layout: Layout | None = None,
) -> str:
    """Text of ``plpipe export --table KIND --format FMT --decimals N --layout L``.

    Parameters
    ----------
    checks : sequence of dict
        Check dicts, one per experiment (see :func:`load_checks`).
    kind : TableKind
        ``means`` (Table III, fixed-point mm) or ``resolution`` (Table II,
        resolutions in scientific notation, ratios fixed-point).
    fmt : TableFormat
        CSV keeps full precision; LaTeX and Markdown round to ``decimals``.
    decimals : int
        Decimals of LaTeX and Markdown floats (2 as in the paper).
    layout : Layout, optional
        ``paper`` (LaTeX only: Table III / Table II as the paper prints them,
        see :mod:`plpipe.report.latex_layout`) or ``long`` (one row per
        experiment and system, the column names of the contract); default
        :func:`default_layout`.
    """
    if decimals < 0:
        raise InputError(f"decimals must be >= 0, got {decimals}", where="--decimals")
    layout = default_layout(fmt) if layout is None else layout
    table = BUILDERS[kind](checks)
    if layout is Layout.LONG:
        return format_table(table, fmt, decimals, scientific=SCIENTIFIC[kind])
    if fmt is not TableFormat.LATEX:
        raise InputError(f"the paper layout is LaTeX only (use --layout long for {fmt.value})", where="--layout")
    return PAPER_LATEX[kind](table, decimals)
