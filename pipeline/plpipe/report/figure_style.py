"""Sizes and type of the figures: the report's, and journal column widths for a paper.

The report draws 10 in wide figures at matplotlib's default type, legends
outside the axes on the right. A journal figure is drawn at the column
width it is printed at (3.5 in single column, 7.16 in double, IEEE) with
8 pt type, one legend above the panels, and its PDF embeds TrueType
(Type 42) fonts only: IEEE PDF eXpress refuses Type 3 fonts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

POINTS_PER_INCH = 72.0  # [pt/in]
SINGLE_COLUMN_IN = 3.5  # [in] IEEE single column
DOUBLE_COLUMN_IN = 7.16  # [in] IEEE double column (text width)
JOURNAL_FONT_PT = 8.0  # [pt] readable in print, the size of a caption
JOURNAL_DPI = 300.0  # [1/in] raster (PNG) resolution of journal figures
REPORT_DPI = 100.0  # [1/in] matplotlib's default
MIN_WIDTH_IN, MAX_WIDTH_IN = 2.0, 20.0  # [in] widths a figure can be laid out at
LEGEND_CHAR_EM = 0.6  # mean width of a label character [em]
LEGEND_HANDLE_EM = 4.0  # line sample, padding and column gap of one legend entry [em]
LEGEND_ROW_EM = 1.5  # height of one legend row [em]


class LegendPlace(Enum):
    """Where the series are named."""

    RIGHT = "right"  # one legend per axes, outside it on the right (the report)
    TOP = "top"  # one legend for the figure, above the panels, in columns (journals)


@dataclass(frozen=True)
class FigureStyle:
    """Size, type and layout of the figures.

    Attributes
    ----------
    width_in : float
        Figure width [in].
    panel_height_in : float
        Height of a full-size panel [in]; figures scale it per panel.
    font_pt : float or None
        Type size [pt]; None keeps matplotlib's default (10 pt).
    line_width_pt, mean_line_width_pt : float
        Width of the data lines and of the dashed mean lines [pt].
    margin_left_in, margin_right_in, margin_bottom_in, margin_top_in : float
        Fixed margins around the panels [in] (tick labels, axis labels, a
        title; a right-hand legend sits in the right margin).
    gap_rows_in, gap_columns_in : float
        Space between stacked and between side-by-side panels [in].
    legend : LegendPlace
        Where the series are named.
    dpi : float
        Resolution of raster output [1/in].
    """

    width_in: float
    panel_height_in: float
    font_pt: float | None
    line_width_pt: float
    mean_line_width_pt: float
    margin_left_in: float
    margin_right_in: float
    margin_bottom_in: float
    margin_top_in: float
    gap_rows_in: float
    gap_columns_in: float
    legend: LegendPlace
    dpi: float

    def rc(self) -> dict[str, Any]:
        """matplotlib settings to draw and save under (titles at the top of their axes)."""
        # Titles at the top of their axes (no tick labels up there): matplotlib's automatic title placement
        # would lay out every tick label once more at every save to check for a clash.
        settings: dict[str, Any] = {"axes.titley": 1.0}
        if self.font_pt is not None:
            settings.update({"font.size": self.font_pt, "pdf.fonttype": 42, "ps.fonttype": 42,
                             "mathtext.fontset": "dejavusans", "axes.titlesize": self.font_pt,
                             "legend.fontsize": self.font_pt})
        return settings

    def legend_columns(self, labels: Sequence[str]) -> int:
        """Entries per row of a legend above the panels: as many as fit the width."""
        if not labels:
            return 1
        em_in = (self.font_pt or 10.0) / POINTS_PER_INCH
        entry_in = (LEGEND_CHAR_EM * max(len(label) for label in labels) + LEGEND_HANDLE_EM) * em_in
        return max(1, min(len(labels), int(self.width_in // entry_in)))

    def legend_height_in(self, labels: Sequence[str]) -> float:
        """Height a legend above the panels takes [in] (0 for a right-hand legend or no series)."""
        if self.legend is not LegendPlace.TOP or not labels:
            return 0.0
        rows = math.ceil(len(labels) / self.legend_columns(labels))
        return rows * LEGEND_ROW_EM * (self.font_pt or 10.0) / POINTS_PER_INCH


REPORT_STYLE = FigureStyle(
    width_in=10.0, panel_height_in=3.3, font_pt=None, line_width_pt=0.8, mean_line_width_pt=1.2,
    margin_left_in=0.85, margin_right_in=1.55, margin_bottom_in=0.55, margin_top_in=0.35,
    gap_rows_in=0.6, gap_columns_in=0.95, legend=LegendPlace.RIGHT, dpi=REPORT_DPI,
)


def journal_style(width_in: float) -> FigureStyle:
    """Style of a figure printed ``width_in`` wide: 8 pt type, legend above, TrueType fonts.

    Parameters
    ----------
    width_in : float
        Printed width [in], MIN_WIDTH_IN to MAX_WIDTH_IN (SINGLE_COLUMN_IN,
        DOUBLE_COLUMN_IN for IEEE columns).

    Raises
    ------
    ValueError
        A width outside that range (the caller names the option).
    """
    if not MIN_WIDTH_IN <= width_in <= MAX_WIDTH_IN:
        raise ValueError(f"a figure width must be {MIN_WIDTH_IN:g} to {MAX_WIDTH_IN:g} in, got {width_in:g}")
    return FigureStyle(
        width_in=width_in, panel_height_in=min(0.62 * width_in, 2.6), font_pt=JOURNAL_FONT_PT,
        line_width_pt=0.6, mean_line_width_pt=0.8, margin_left_in=0.62, margin_right_in=0.18,
        margin_bottom_in=0.42, margin_top_in=0.2, gap_rows_in=0.42, gap_columns_in=0.62,
        legend=LegendPlace.TOP, dpi=JOURNAL_DPI,
    )
