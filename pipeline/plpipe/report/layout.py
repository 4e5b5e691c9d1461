"""The files of one experiment's report folder, by name (no drawing code: the runner lists them cheaply).

Layout of ``reports/<experiment>/``::

    report.html
    figures/<figure name>.svg, .pdf
    tables/<table name>.csv, .tex, .md
"""

from __future__ import annotations

from pathlib import Path

REPORT_FILE = "report.html"
FIGURES_DIR = "figures"
TABLES_DIR = "tables"
FIGURE_NAMES = (
    "fig9_y_before", "fig10_y_after", "bias_convergence", "rls_diagnostics", "xy_path_ellipses", "truth_errors"
)
TABLE_NAMES = ("table3_means", "table2_resolution", "truth_errors")
FIGURE_SUFFIXES = (".svg", ".pdf")
TABLE_SUFFIXES = (".csv", ".tex", ".md")  # CSV, LaTeX, Markdown


def known_files(out_dir: Path) -> list[Path]:
    """Every file a report may write under ``out_dir``, present or not, report.html first."""
    figures = [out_dir / FIGURES_DIR / f"{n}{s}" for n in FIGURE_NAMES for s in FIGURE_SUFFIXES]
    tables = [out_dir / TABLES_DIR / f"{n}{s}" for n in TABLE_NAMES for s in TABLE_SUFFIXES]
    return [out_dir / REPORT_FILE, *figures, *tables]


def written_files(out_dir: Path) -> list[Path]:
    """The report's files present under ``out_dir``: report.html (even when missing) and every figure and table file found."""
    return [path for path in known_files(out_dir) if path.name == REPORT_FILE or path.is_file()]
