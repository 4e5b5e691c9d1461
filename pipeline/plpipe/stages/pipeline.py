"""Run the stages of one experiment in order: raw -> ingest -> ... -> report."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from plpipe.io.config import load_config
from plpipe.stages import fuse, ingest, positions
from plpipe.stages.context import RunOptions, StageContext

STAGES: tuple[ModuleType, ...] = (ingest, positions, fuse)


def stage_names() -> list[str]:
    """Names of all stages, in order."""
    return [stage.NAME for stage in STAGES]


def stage_by_name(name: str) -> ModuleType:
    """The stage module called ``name``."""
    return next(stage for stage in STAGES if stage.NAME == name)


@dataclass(frozen=True)
class StageReport:
    """What happened to one stage."""

    name: str
    ran: bool
    reason: str
    output: Path


@dataclass(frozen=True)
class ExperimentRun:
    """Result of running stages on one experiment."""

    context: StageContext
    stages: list[StageReport] = field(default_factory=list)


def run_experiment(
    folder: str | Path,
    options: RunOptions,
    only: Sequence[str] | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> ExperimentRun:
    """Run the stages of one experiment (all, or ``only`` those named), in order.

    This is the unit of work of a batch: a plain function of (folder, options).
    """
    ctx = StageContext(load_config(folder), options)
    result = ExperimentRun(ctx)
    for stage in STAGES:
        if only is not None and stage.NAME not in only:
            continue
        if on_stage is not None:
            on_stage(stage.NAME)
        output = stage.run(ctx)
        result.stages.append(StageReport(stage.NAME, True, "run", output))
    return result
