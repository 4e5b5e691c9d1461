"""Stage ``report``: processed tables -> ``reports/<experiment>/report.html``.

Also the figures (SVG, PDF) and tables (CSV, LaTeX, Markdown) beside it.
``truth.parquet`` in the raw folder (simulated experiments) adds errors
against the truth.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import partial
from importlib import resources
from pathlib import Path
from threading import Event
from typing import TYPE_CHECKING, Any

from plpipe.io import held
from plpipe.io.columns import bias_columns
from plpipe.io.experiment import StageContext
from plpipe.io.overlap import Background
from plpipe.io.parquet import read_metadata
from plpipe.report import drawer
from plpipe.report.layout import written_files
from plpipe.stages import bias, check, fuse, ingest, positions

if TYPE_CHECKING:  # the report's reading code is imported when a report is made, not at the start of every command
    from plpipe.report.digest import ReportDigest, TableDigest
    from plpipe.report.load import ProcessedFiles
    from plpipe.report.skeleton import Layout

NAME = "report"
OUTPUT = "report.html"
TRUTH = "truth.parquet"
_ahead: dict[Path, drawer.Drawer] = {}  # reports folder -> its drawing child, from draw_ahead() until run() or cancel_ahead()


@dataclass(frozen=True)
class _TablesAhead:
    """The report's tables being read in a thread (:func:`digest_ahead`), and the files as they were then."""

    files: tuple[held.Identity | None, ...]
    reading: Background
    stop: Event


_tables_ahead: dict[Path, _TablesAhead] = {}  # processed folder -> its tables read ahead, until run() or cancel_ahead()


def truth_file(ctx: StageContext) -> Path:
    """Where a simulated experiment keeps its truth."""
    return ctx.config.folder / TRUTH


def inputs(ctx: StageContext) -> list[Path]:
    """The files this stage reads (truth.parquet only when present)."""
    files = [ctx.processed / stage.OUTPUT for stage in (ingest, positions, fuse, bias, check)]
    return files + ([truth_file(ctx)] if truth_file(ctx).is_file() else [])


def outputs(ctx: StageContext) -> list[Path]:
    """The report page and every figure and table file of it that is present (report.html first)."""
    return written_files(ctx.reports)


def params(ctx: StageContext) -> dict[str, Any]:
    """The whole config (the report shows its metadata and provenance), the RLS settings and the templates."""
    return {"config": ctx.config.config_hash, "rls": ctx.rls_params(), "templates": templates_hash()}


def templates_hash() -> str:
    """SHA-256 over the report templates, so an edited template redraws the reports."""
    digest = hashlib.sha256()
    folder = resources.files("plpipe.report").joinpath("templates")
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        digest.update(entry.name.encode() + entry.read_bytes())
    return digest.hexdigest()


def processed_files(folder: Path) -> ProcessedFiles:
    """The outputs of the earlier stages in one experiment's processed folder."""
    from plpipe.report.load import ProcessedFiles

    return ProcessedFiles(*(folder / stage.OUTPUT for stage in (ingest, positions, fuse, bias, check)))


def draw_ahead(ctx: StageContext) -> None:
    """Fork the child that will draw this report (:mod:`plpipe.report.drawer`), to import meanwhile.

    The runner calls this when the first stage of a run that ends with the
    report starts, unless the run's processes already fill the cores
    (``RunOptions.report_worker`` off: a batch of several processes).
    """
    if ctx.options.report_worker and ctx.reports not in _ahead:
        started = drawer.start(partial(_figure_layouts, ctx))  # forecast in the child
        if started is not None:
            _ahead[ctx.reports] = started


def _labels(ctx: StageContext) -> dict[str, str]:
    """Display label of every system that has one (``[[system]] label``)."""
    return {s.name: s.label for s in ctx.config.systems if s.label}


def _figure_layouts(ctx: StageContext) -> list[Layout]:
    """The layouts of the report's figures that the config decides (:func:`plpipe.report.skeleton.forecast`)."""
    from plpipe.report.inputs import bias_columns_by_system
    from plpipe.report.skeleton import forecast

    systems = [s.name for s in ctx.config.systems]
    groups = bias_columns_by_system(systems, bias_columns(ctx.config))
    return forecast(systems, _labels(ctx), groups, truth_file(ctx).is_file())


def digest_ahead(ctx: StageContext) -> None:
    """Start reading the report's tables (its digest but check.json) in a thread, while the check stage runs.

    check.json is the one input of the report the check stage writes: the
    runner calls this when the check stage of a run that ends with the
    report starts, unless the run's processes already fill the cores
    (``RunOptions.report_worker`` off). :func:`run` takes what was read if
    the tables are still the files read, for the systems and RLS
    diagnostics the documents name; otherwise it reads them again.
    """
    if ctx.options.report_worker and ctx.processed not in _tables_ahead:
        stop = Event()
        systems = tuple(s.name for s in ctx.config.systems)
        reading = Background(_read_tables, ctx, systems, _rls_diagnostics(ctx), stop)
        _tables_ahead[ctx.processed] = _TablesAhead(_identities(ctx), reading, stop)


def _identities(ctx: StageContext) -> tuple[held.Identity | None, ...]:
    """The files the report's tables are read from, as they are now (check.json left out)."""
    return tuple(held.file_identity(path) for path in inputs(ctx) if path.name != check.OUTPUT)


def _stop(ahead: _TablesAhead | None) -> None:
    """Stop a reading nobody will take and wait for its thread (what it read, or its error, is dropped)."""
    if ahead is not None:
        ahead.stop.set()
        try:
            ahead.reading.result()
        except Exception:  # unused work: Stopped, or an error a read now raises again
            pass


def cancel_ahead(ctx: StageContext) -> None:
    """Stop this report's drawing child and tables' reading if :func:`run` has not taken them (the run ended before it)."""
    drawer.stop(_ahead.pop(ctx.reports, None))
    _stop(_tables_ahead.pop(ctx.processed, None))


def _rls_diagnostics(ctx: StageContext) -> dict[str, Any]:
    return read_metadata(ctx.processed / bias.OUTPUT).get("diagnostics", {})


def _read_tables(ctx: StageContext, systems: tuple[str, ...], rls_diagnostics: dict[str, Any], stop: Event | None = None) -> TableDigest:
    """The report's tables read block by block (:func:`plpipe.report.load.read_tables`)."""
    from plpipe.report.load import logged_samples, read_tables, truth_file as truth_on_disk

    files = processed_files(ctx.processed)
    truth = truth_on_disk(truth_file(ctx), logged_samples(files))
    return read_tables(files, systems, rls_diagnostics, bias_columns(ctx.config), truth, stop)


def _tables(ctx: StageContext, systems: tuple[str, ...], rls_diagnostics: dict[str, Any]) -> TableDigest:
    """The tables read ahead if they hold for the files as they are, these systems and diagnostics; else read now."""
    ahead = _tables_ahead.pop(ctx.processed, None)
    if ahead is None or ahead.files != _identities(ctx):
        _stop(ahead)
        return _read_tables(ctx, systems, rls_diagnostics)
    tables = ahead.reading.result()  # its error is the one a read now would raise: the same files
    if (tables.systems, tables.rls_diagnostics) != (systems, rls_diagnostics):
        return _read_tables(ctx, systems, rls_diagnostics)
    return tables


def _digest(ctx: StageContext) -> ReportDigest:
    """Read everything the report shows, block by block."""
    from plpipe.report.digest import with_documents
    from plpipe.report.inputs import ReportDocuments

    bias_meta = read_metadata(ctx.processed / bias.OUTPUT)
    documents = ReportDocuments(
        check=check.load(ctx),
        provenance={**bias_meta.get("provenance", {}), **bias.recorded_rls(ctx)},
        rls_diagnostics=bias_meta.get("diagnostics", {}),
        metadata=ctx.config.metadata,
        labels=_labels(ctx),
    )
    return with_documents(documents, _tables(ctx, documents.systems, documents.rls_diagnostics))


def run(ctx: StageContext) -> Path:
    """Render the report; return the path of report.html.

    The drawing child of :func:`draw_ahead`, when the runner started one,
    has imported the drawing code meanwhile and renders the digest read
    here; otherwise a thread imports it while this one reads (importing
    holds the interpreter, reading Parquet mostly does not), joined before
    drawing starts (the drawing forks a worker process, see
    :mod:`plpipe.report.worker`).
    """
    ahead = _ahead.pop(ctx.reports, None)
    importing = None if ahead is not None else Background(drawer.import_drawing)
    try:
        digest = _digest(ctx)
    except BaseException:
        drawer.stop(ahead)
        raise
    held.let_go(inputs(ctx))  # no later reader: their memory is freed while the figures are drawn, not at exit
    if importing is not None:
        importing.result()  # an import error is raised here
    return drawer.render(ahead, digest, ctx.reports, parallel=ctx.options.report_worker)
