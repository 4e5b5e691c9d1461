"""Run the stages of one experiment in order, skipping those that are up to date.

raw -> ingest -> positions -> fuse -> bias -> check -> report, each stage a
module with ``NAME``, ``inputs(ctx)``, ``outputs(ctx)``, ``params(ctx)`` and
``run(ctx)``.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from plpipe.errors import PlpipeError
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext
from plpipe.runner import cache
from plpipe.runner.lock import experiment_lock
from plpipe.stages import bias, check, fuse, ingest, positions, report

STAGES: tuple[ModuleType, ...] = (ingest, positions, fuse, bias, check, report)


def stage_names() -> list[str]:
    """Names of all stages, in order."""
    return [stage.NAME for stage in STAGES]


@dataclass(frozen=True)
class StageReport:
    """What happened to one stage: ran (or would run, in a dry run), and why."""

    name: str
    ran: bool
    reason: str
    outputs: tuple[Path, ...]


@dataclass(frozen=True)
class ExperimentRun:
    """Result of running the stages of one experiment."""

    context: StageContext
    stages: list[StageReport] = field(default_factory=list)

    @property
    def ran(self) -> list[str]:
        """Names of the stages that ran."""
        return [s.name for s in self.stages if s.ran]


def _stage(ctx: StageContext, stage: ModuleType, upstream_ran: str | None) -> StageReport:
    """Decide and, unless it is a dry run, run one stage.

    The inputs are hashed in a background thread: when the decision does not
    need their hashes (--force, first run, new settings) the stage runs
    meanwhile, and the hashes are only awaited for its record.
    """
    inputs = stage.inputs(ctx)
    record = cache.load_record(ctx.processed, stage.NAME)
    params = cache.params_hash(stage.params(ctx))
    outputs = stage.outputs(ctx)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="input-hashes") as hasher:
        stamps = hasher.submit(cache.input_stamps, inputs, record)
        decision = cache.decide_without_inputs(record, params, ctx.options.force)
        if decision is None:
            decision = cache.decide(record, stamps.result(), inputs, params, outputs, ctx.options.force)
        if ctx.options.dry_run:
            if not decision.run and upstream_ran is not None:
                decision = cache.Decision(True, f"upstream stage {upstream_ran} would run")
        elif decision.run:
            stage.run(ctx)
            cache.write_record(ctx.processed, stage.NAME, stamps.result(), params, outputs)
    return StageReport(stage.NAME, decision.run, decision.reason, tuple(outputs))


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
    ctx = StageContext(load_config(folder), options)
    names = stage_names()
    last = names.index(until) if until is not None else len(names) - 1
    result = ExperimentRun(ctx)
    try:
        if options.dry_run:
            return _run_stages(ctx, STAGES[: last + 1], result, on_stage)
        with experiment_lock(ctx.processed, wait=wait, on_wait=on_wait):
            remove_stale_temporaries(ctx)
            return _run_stages(ctx, STAGES[: last + 1], result, on_stage)
    except PlpipeError as error:  # an error of the core names no file: it is about this experiment
        raise error.located(ctx.config.folder)


def remove_stale_temporaries(ctx: StageContext) -> None:
    """Delete temporary files left by a killed run (safe: the caller holds the experiment's lock)."""
    for folder in (ctx.processed, ctx.processed / cache.RECORD_DIR, ctx.reports):
        for leftover in folder.rglob(".*.tmp") if folder.is_dir() else ():
            leftover.unlink(missing_ok=True)


def _run_stages(ctx, stages, result, on_stage):
    upstream_ran = None
    for stage in stages:
        report_ = _stage(ctx, stage, upstream_ran)
        if report_.ran and upstream_ran is None:
            upstream_ran = stage.NAME
        result.stages.append(report_)
        if on_stage is not None:
            on_stage(report_)
    return result
