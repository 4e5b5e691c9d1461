"""Run the stages of one experiment in order, skipping those that are up to date.

raw -> ingest -> positions -> fuse -> bias -> check -> report, each stage a
module with ``NAME``, ``inputs(ctx)``, ``outputs(ctx)``, ``params(ctx)`` and
``run(ctx)``.

The outputs of an experiment always form one consistent set: as soon as a
stage has replaced its outputs with different content, the outputs and
records of every later stage are removed (they were computed from what it
replaced). A run that fails in a later stage therefore leaves the new
outputs up to the last stage that succeeded and nothing after it; no
check.json or report of the previous run remains to be taken for the
verdict of the new data. A run that fails in its first stage to run changes
nothing.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from plpipe.errors import PlpipeError
from plpipe.io.atomic import TEMP_PATTERN, discard, discards_done
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext
from plpipe.io.held import holding, keeping_writes
from plpipe.io.overlap import Background
from plpipe.report.layout import FIGURES_DIR, TABLES_DIR
from plpipe.runner import cache
from plpipe.runner.guard import refuse_overlaps, refuse_reserved_name
from plpipe.runner.lock import experiment_lock
from plpipe.stages import bias, check, fuse, ingest, positions, report

STAGES: tuple[ModuleType, ...] = (ingest, positions, fuse, bias, check, report)


def stage_names() -> list[str]:
    """Names of all stages, in order."""
    return [stage.NAME for stage in STAGES]


@dataclass(frozen=True)
class StageReport:
    """What happened to one stage: ran (or would run, in a dry run), and why; ``replaced``: its outputs' content changed."""

    name: str
    ran: bool
    reason: str
    outputs: tuple[Path, ...]
    replaced: bool = False


@dataclass(frozen=True)
class ExperimentRun:
    """Result of running the stages of one experiment."""

    context: StageContext
    stages: list[StageReport] = field(default_factory=list)

    @property
    def ran(self) -> list[str]:
        """Names of the stages that ran."""
        return [s.name for s in self.stages if s.ran]


Running = Callable[[ModuleType], contextlib.AbstractContextManager]  # what surrounds a stage that runs


def _stage(ctx: StageContext, stage: ModuleType, upstream_ran: str | None, running: Running) -> StageReport:
    """Decide and, unless it is a dry run, run one stage.

    The inputs are hashed in a background thread (see plpipe.io.overlap):
    when the decision does not need their hashes (--force, first run, new
    settings) the stage runs meanwhile, and the hashes are only awaited for
    its record.
    """
    inputs = stage.inputs(ctx)
    record = cache.load_record(ctx.processed, stage.NAME)
    params = cache.params_hash(stage.params(ctx))
    outputs = stage.outputs(ctx)
    options = ctx.options
    stamps = Background(cache.input_stamps, inputs, record, options.rehash)
    checked = [*outputs, *(p for p in cache.recorded_outputs(record) if _owned(ctx, p))]
    decision = cache.decide(record, params, stamps.result, inputs, checked, options.force, options.rehash)
    if options.dry_run:
        if not decision.run and upstream_ran is not None:
            decision = cache.Decision(True, f"upstream stage {upstream_ran} would run")
    elif decision.run:
        with running(stage):
            stage.run(ctx)
        outputs = stage.outputs(ctx)  # what it wrote (the report's figures and tables)
        written = cache.write_record(ctx.processed, stage.NAME, stamps.result(), params, outputs)
        replaced = cache.output_hashes(record) != {s.path: s.sha256 for s in written}
        return StageReport(stage.NAME, True, decision.reason, tuple(outputs), replaced)
    stamps.result()  # no thread outlives the stage (a hashing error is raised here too)
    return StageReport(stage.NAME, decision.run, decision.reason, tuple(outputs))


def _owned(ctx: StageContext, path: Path) -> bool:
    """Whether ``path`` lies in the experiment's output folders (a record names no other file plpipe would read)."""
    return path.is_relative_to(ctx.processed) or path.is_relative_to(ctx.reports)


def remove_downstream(ctx: StageContext, stage: ModuleType) -> None:
    """Remove the records, then the outputs, of every stage after ``stage`` (they describe what it replaced).

    Large outputs are renamed away at once and set aside: the later
    stages of this run write their new tables over the old blocks
    (:func:`plpipe.io.atomic.discard`), and what no stage writes again is
    let go when the run ends.
    """
    later = STAGES[STAGES.index(stage) + 1 :]
    for each in later:
        cache.remove_record(ctx.processed, each.NAME)
    discard(path for each in later for path in each.outputs(ctx))


def run_experiment(
    folder: str | Path,
    options: RunOptions,
    until: str | None = None,
    on_stage: Callable[[StageReport], None] | None = None,
    on_wait: Callable[[], None] | None = None,
    wait: bool = True,
) -> ExperimentRun:
    """Bring one experiment up to date, stage by stage (up to ``until`` when given).

    This is the unit of work of a batch: a plain function of (folder, options),
    safe to call from several processes (a lock per experiment).
    """
    config = load_config(folder)
    refuse_reserved_name(config.folder)
    refuse_overlaps([config.folder], options)
    ctx = StageContext(config, options)
    names = stage_names()
    last = names.index(until) if until is not None else len(names) - 1
    result = ExperimentRun(ctx)
    try:
        if options.dry_run:
            return _run_stages(ctx, STAGES[: last + 1], result, on_stage)
        with experiment_lock(ctx.processed, wait=wait, on_wait=on_wait), holding():  # tables read from memory within the run
            remove_stale_temporaries(ctx)
            try:
                return _run_stages(ctx, STAGES[: last + 1], result, on_stage)
            finally:
                discards_done()  # replaced tables removed while the lock is held (plpipe.io.atomic)
    except PlpipeError as error:  # an error of the core names no file: it is about this experiment
        raise error.located(ctx.config.folder)


def owned_folders(ctx: StageContext) -> list[Path]:
    """The folders plpipe writes for one experiment (never a raw folder: see :mod:`plpipe.runner.guard`)."""
    return [ctx.processed, ctx.processed / cache.RECORD_DIR, ctx.reports, ctx.reports / FIGURES_DIR, ctx.reports / TABLES_DIR]


def remove_stale_temporaries(ctx: StageContext) -> None:
    """Delete the temporary files a killed run left (safe: the caller holds the experiment's lock).

    Only files named as :func:`plpipe.io.atomic.atomic_path` names its
    temporaries, and only directly in :func:`owned_folders`.
    """
    for folder in owned_folders(ctx):
        for leftover in folder.glob(TEMP_PATTERN) if folder.is_dir() else ():
            if not leftover.is_dir():
                with contextlib.suppress(OSError):  # one left on a read-only disk harms nothing
                    leftover.unlink(missing_ok=True)


def _run_stages(ctx, stages, result, on_stage):
    upstream_ran = None

    def running(stage: ModuleType) -> contextlib.AbstractContextManager:
        """What surrounds a stage that runs."""
        if report in stages:  # a run that ends with the report forks its drawing child now (plpipe.report.drawer)
            report.draw_ahead(ctx)
            if stage is check:  # every table the report reads is final: read them while check.json is computed
                report.digest_ahead(ctx)
        return keeping_writes(stage is not stages[-1])  # held in memory when a later stage reads it

    try:
        for stage in stages:
            report_ = _stage(ctx, stage, upstream_ran, running)
            if report_.replaced:
                remove_downstream(ctx, stage)
            if report_.ran and upstream_ran is None:
                upstream_ran = stage.NAME
            result.stages.append(report_)
            if on_stage is not None:
                on_stage(report_)
    finally:
        report.cancel_ahead(ctx)  # the child of a run that did not reach its report
    return result
