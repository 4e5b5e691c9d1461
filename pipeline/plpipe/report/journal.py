"""``plpipe export --figures``: the report's figures redrawn for a journal column.

The same figure functions as the report (:func:`plpipe.report.assemble.figure_builders`)
draw each figure in a :func:`plpipe.report.figure_style.journal_style`: the
printed width (3.5 in single column, 7.16 in double, or any width in
inches), 8 pt type and, in PDF, TrueType (Type 42) fonts only. Each
experiment's figures go to ``DIR/<experiment>/<figure>.<format>``.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import matplotlib
from plpipe.errors import InputError
from plpipe.io.atomic import atomic_path
from plpipe.report.assemble import figure_builders
from plpipe.report.digest import ReportDigest, as_digest
from plpipe.report.figure_style import DOUBLE_COLUMN_IN, SINGLE_COLUMN_IN, FigureStyle, journal_style
from plpipe.report.inputs import ReportInputs

NAMED_WIDTHS_IN = {"single": SINGLE_COLUMN_IN, "double": DOUBLE_COLUMN_IN}  # [in]


class FigureFormat(Enum):
    """File format of an exported figure."""

    PDF = "pdf"
    SVG = "svg"
    PNG = "png"


SAVE_OPTIONS = {  # no date in the files: unchanged data give unchanged files
    FigureFormat.PDF: {"metadata": {"CreationDate": None}},
    FigureFormat.SVG: {"metadata": {"Date": None}},
    FigureFormat.PNG: {},
}
SAVE_RC = {
    FigureFormat.PDF: {},
    FigureFormat.SVG: {"svg.fonttype": "path", "svg.hashsalt": "plpipe"},  # text as outlines: no font needed
    FigureFormat.PNG: {},
}


def parse_width(text: str) -> FigureStyle:
    """The journal style of ``--width single|double|INCHES``.

    Raises
    ------
    InputError
        Neither a column name nor a width in the allowed range (``where`` is ``--width``).
    """
    try:
        width_in = NAMED_WIDTHS_IN[text] if text in NAMED_WIDTHS_IN else float(text)
        return journal_style(width_in)
    except ValueError as error:
        raise InputError(f"expected single, double or a width in inches: {error}", where="--width") from None


def export_figures(report: ReportDigest | ReportInputs, out_dir: Path, style: FigureStyle, fmt: FigureFormat) -> list[Path]:
    """Draw and write every figure of one experiment's report in ``style``.

    Parameters
    ----------
    report : ReportDigest or ReportInputs
        The experiment's digest (see :func:`plpipe.report.load.digest_from_processed`;
        whole columns are digested first).
    out_dir : Path
        Folder of this experiment's figures; created if missing.
    style : FigureStyle
        Width and type (:func:`parse_width`).
    fmt : FigureFormat
        PDF (Type 42 fonts), SVG (text as outlines) or PNG (at ``style.dpi``).

    Returns
    -------
    list of Path
        The written files, in the report's order, each written atomically.
    """
    written = []
    with matplotlib.rc_context({**style.rc(), **SAVE_RC[fmt]}):  # type sizes are read while drawing and saving
        for build in figure_builders(as_digest(report), style):
            spec = build()
            if spec is None:
                continue
            path = Path(out_dir) / f"{spec.name}.{fmt.value}"
            with atomic_path(path) as tmp:
                spec.figure.savefig(tmp, format=fmt.value, dpi=style.dpi, **SAVE_OPTIONS[fmt])
            written.append(path)
    return written
