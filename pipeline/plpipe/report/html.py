"""``render_report``: the self-contained HTML page of one experiment, plus its figure and table files.

Layout under ``out_dir``::

    report.html                       one file, opens offline: inline CSS and SVG, no script
    figures/<name>.svg, <name>.pdf    every figure (fig9_y_before, fig10_y_after, ...)
    tables/<name>.csv, .tex, .md      Table III, Table II, truth errors (simulated data)

Every file is written atomically; report.html is written last. The later
half of the figures is drawn by a forked worker process meanwhile
(:mod:`plpipe.report.worker`), with the same files either way.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jinja2
import plpipe
from markupsafe import Markup
from plpipe.io.atomic import atomic_write_text
from plpipe.report import views, worker
from plpipe.report.assemble import FigureBuilder, TableSpec, figure_builders, report_tables
from plpipe.report.digest import ReportDigest, as_digest
from plpipe.report.figure_files import save_figure
from plpipe.report.formatting import TableFormat, format_table
from plpipe.report.inputs import ReportInputs
from plpipe.report.layout import (
    FIGURE_NAMES,
    FIGURE_SUFFIXES,
    FIGURES_DIR,
    REPORT_FILE,
    TABLE_NAMES,
    TABLE_SUFFIXES,
    TABLES_DIR,
)
from plpipe.report.numbers import format_fixed
from plpipe.report.pages import environment
from plpipe.report.rls_view import rls_view
from plpipe.report.style import display_name
from plpipe.report.tables import Table

TEMPLATE = "report.html"
TABLE_SUFFIX = dict(zip((TableFormat.CSV, TableFormat.LATEX, TableFormat.MARKDOWN), TABLE_SUFFIXES))
TABLE_DECIMALS = 2  # LaTeX/Markdown decimals of the report's tables, as the paper
TRUTH_DECIMALS = 1  # [um] on the page


def draw_figures(builders: Sequence[FigureBuilder], figures_dir: Path) -> list[dict[str, Any]]:
    """Build and save figures one at a time, in order; what the page shows of each.

    Returns
    -------
    list of dict
        ``{"id", "title", "caption", "svg"}`` of every figure drawn (``svg``
        the Markup ``<svg>`` element); builders giving None are left out.
    """
    shown = []
    for build in builders:
        spec = build()
        if spec is not None:
            saved = save_figure(spec.figure, spec.name, figures_dir)
            shown.append({"id": spec.name, "title": spec.title, "caption": spec.caption,
                          "svg": Markup(saved.svg_element)})
    return shown


def write_tables(tables: Sequence[TableSpec], tables_dir: Path) -> list[Path]:
    """Every table in every format (LaTeX in the paper's layout where it has one); returns the written paths."""
    written = []
    for table in tables:
        for fmt, suffix in TABLE_SUFFIX.items():
            path = tables_dir / f"{table.name}{suffix}"
            if fmt is TableFormat.LATEX and table.paper_latex is not None:
                text = table.paper_latex(table.table, TABLE_DECIMALS)
            else:
                text = format_table(table.table, fmt, TABLE_DECIMALS, table.scientific)
            atomic_write_text(path, text)
            written.append(path)
    return written


def remove_stale(directory: Path, names: Sequence[str], kept: set[str], suffixes: Sequence[str]) -> None:
    """Delete the files of known outputs this run did not produce (e.g. truth errors of an earlier run)."""
    for name in set(names) - kept:
        for suffix in suffixes:
            (directory / f"{name}{suffix}").unlink(missing_ok=True)


def _truth_rows(table: Table, labels: Mapping[str, str]) -> list[dict[str, str]]:
    numbers = [c for c in table.columns if c not in ("experiment", "system")]
    return [
        {"system": display_name(row["system"], labels), **{c: format_fixed(row[c], TRUTH_DECIMALS) for c in numbers}}
        for row in table.records()
    ]


def page_template() -> jinja2.Template:
    """The report page's template, compiled on first use (about 0.05 s)."""
    return environment().get_template(TEMPLATE)


def page_html(report: ReportDigest | ReportInputs, figures: Sequence[Mapping[str, Any]], truth: Table | None) -> str:
    """The report page as text.

    Parameters
    ----------
    report : ReportDigest or ReportInputs
        The experiment's digest and documents (whole columns are digested first).
    figures : sequence of dict
        ``{"id", "title", "caption", "svg"}`` of every figure in page order
        (``svg`` a Markup ``<svg>`` element).
    truth : Table or None
        The truth-error table (:func:`plpipe.report.truth.truth_error_table`).
    """
    inputs = as_digest(report)
    labels = inputs.labels
    return page_template().render(
        experiment=views.metadata_view(inputs.metadata, inputs.experiment),
        check=inputs.check,
        verdict=views.verdict(inputs.check, labels),
        means=views.means_rows(inputs.check, labels),
        true_range=views.true_range_text(inputs.check),
        window=[format_fixed(float(v), 2) for v in inputs.check["window_s"]],
        resolution=views.resolution_rows(inputs.check, labels),
        pose=views.resolution_note(inputs.check),
        figures=figures,
        rls=rls_view(inputs.rls_diagnostics, inputs.timeline, inputs.final_biases, labels),
        truth=None if truth is None else _truth_rows(truth, labels),
        provenance=views.provenance_view(inputs.provenance),
        version=plpipe.__version__,
    )


def render_report(report: ReportDigest | ReportInputs, out_dir: Path, parallel: bool = True) -> Path:
    """Write the report of one experiment and return the path of report.html.

    Parameters
    ----------
    report : ReportDigest or ReportInputs
        Digest (or whole columns, digested first), check results, diagnostics,
        provenance and metadata of the experiment.
    out_dir : Path
        ``reports/<experiment>``; created if missing.
    parallel : bool
        Draw the later half of the figures in a forked worker process while
        this one draws the first half and writes the tables (see
        :mod:`plpipe.report.worker`); the files are the same either way.

    Returns
    -------
    Path
        ``out_dir/report.html``.
    """
    out_dir = Path(out_dir)
    inputs = as_digest(report)
    builders = figure_builders(inputs)
    half = len(builders) // 2  # the later figures cost about as much as the earlier ones plus the tables
    later = functools.partial(draw_figures, builders[half:], out_dir / FIGURES_DIR)
    child = worker.start(later) if parallel else None
    started = time.monotonic()
    try:
        shown = draw_figures(builders[:half], out_dir / FIGURES_DIR)
        tables = report_tables(inputs)
        write_tables(tables, out_dir / TABLES_DIR)
        page_template()  # compiled while the worker draws
    except BaseException:
        worker.stop(child)  # no child left writing figures after a failed report
        raise
    shown += worker.finish(child, later, time.monotonic() - started)
    remove_stale(out_dir / FIGURES_DIR, FIGURE_NAMES, {f["id"] for f in shown}, FIGURE_SUFFIXES)
    remove_stale(out_dir / TABLES_DIR, TABLE_NAMES, {t.name for t in tables}, TABLE_SUFFIXES)
    truth = next((t.table for t in tables if t.name == "truth_errors"), None)
    report = out_dir / REPORT_FILE
    atomic_write_text(report, page_html(inputs, shown, truth))
    return report
