"""Stage ``ingest``: raw logs -> ``processed/<experiment>/ingest.parquet``.

Joint angles of every system on the reference system's timeline, and the
laser interval of Eq. 31 (``yr_lo``, ``yr_hi``).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from plpipe.core.signals import counts_to_angles, laser_interval, resample, span_of, unwrap_counts
from plpipe.errors import InputError
from plpipe.io.config import SystemConfig
from plpipe.io.logs import check_increasing, check_integral, read_columns
from plpipe.io.parquet import write_table
from plpipe.io.provenance import input_record, provenance
from plpipe.stages.context import StageContext

NAME = "ingest"
OUTPUT = "ingest.parquet"


INGEST_KEYS = ("name", "file", "time_column", "columns", "home_rad", "pulses_per_rev", "quadrature", "gear_ratio", "direction", "counter_bits")


def inputs(ctx: StageContext) -> list[Path]:
    """The raw files this stage reads, each once, in config order."""
    files = [s.file for s in ctx.config.systems] + [ctx.config.laser.file]
    return list(dict.fromkeys(files))


def outputs(ctx: StageContext) -> list[Path]:
    """The files this stage writes."""
    return [ctx.processed / OUTPUT]


def params(ctx: StageContext) -> dict[str, Any]:
    """The settings of experiment.toml this stage uses."""
    systems = [{key: getattr(s, key) for key in INGEST_KEYS} for s in ctx.config.systems]
    return {"systems": systems, "laser": asdict(ctx.config.laser)}


def _read_logs(systems: tuple[SystemConfig, ...]) -> dict[tuple[Path, str], dict[str, np.ndarray]]:
    """Each log file read once, with every column its systems use, its time checked."""
    wanted: dict[tuple[Path, str], list[str]] = {}
    for system in systems:
        wanted.setdefault((system.file, system.time_column), []).extend(system.columns)
    logs = {}
    for (file, time_column), columns in wanted.items():
        logs[file, time_column] = read_columns(file, [time_column, *dict.fromkeys(columns)])
        check_increasing(file, time_column, logs[file, time_column][time_column])
    return logs


def _system_counts(system: SystemConfig, log: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Unwrapped counts of one system from its log, one array (n,) per joint."""
    counts = []
    for column in system.columns:
        check_integral(system.file, column, log[column])
        counts.append(unwrap_counts(log[column], system.counter_bits))
    return counts


def _angles(system: SystemConfig, counts: list[np.ndarray]) -> list[np.ndarray]:
    """Joint angles from absolute (possibly interpolated) counts, one array per joint."""
    r = system.resolution_rad
    return [counts_to_angles(c, home, direction, r) for c, home, direction in zip(counts, system.home_rad, system.direction)]


def _laser(ctx: StageContext, timeline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Laser interval (Eq. 31) on the timeline; NaN outside the laser's span."""
    laser = ctx.config.laser
    data = read_columns(laser.file, [laser.time_column, *[s.column for s in laser.sensors]])
    t = data[laser.time_column]
    check_increasing(laser.file, laser.time_column, t)
    readings = np.stack(
        [resample(timeline, t, s.y_at_zero_m + s.sign * data[s.column] * laser.metres_per_unit) for s in laser.sensors]
    )
    return laser_interval(readings)


def _common_span(ctx: StageContext, logs: dict[tuple[Path, str], dict[str, np.ndarray]], timeline: np.ndarray) -> slice:
    """The reference samples inside the time span of every other log (a contiguous run of the timeline)."""
    reference = ctx.config.reference
    start, stop = 0, timeline.size
    for system in ctx.config.systems:
        if (system.file, system.time_column) != (reference.file, reference.time_column):
            span = span_of(timeline, logs[system.file, system.time_column][system.time_column])
            start, stop = max(start, span.start), min(stop, span.stop)
    if start >= stop:
        offender = next(s for s in ctx.config.systems[1:] if s.file != reference.file)
        raise InputError(f"no overlap in time with the reference log {reference.file.name}", offender.file)
    return slice(start, stop)


def compute(ctx: StageContext) -> dict[str, np.ndarray]:
    """All columns of ingest.parquet, in order."""
    reference = ctx.config.reference
    logs = _read_logs(ctx.config.systems)
    reference_log = logs[reference.file, reference.time_column]
    all_counts = [_system_counts(system, logs[system.file, system.time_column]) for system in ctx.config.systems]
    span = _common_span(ctx, logs, reference_log[reference.time_column])
    columns = {"t": reference_log[reference.time_column][span]}
    for system, counts in zip(ctx.config.systems, all_counts):
        log = logs[system.file, system.time_column]
        if log is reference_log:
            counts = [c[span] for c in counts]
        else:  # onto the timeline, inside the log's span by construction
            counts = [resample(columns["t"], log[system.time_column], c) for c in counts]
        columns.update(zip(system.theta_columns(), _angles(system, counts)))
    columns["yr_lo"], columns["yr_hi"] = _laser(ctx, columns["t"])
    return columns


def run(ctx: StageContext) -> Path:
    """Ingest the raw logs and write ingest.parquet; return its path."""
    columns = compute(ctx)
    records = [input_record(f, ctx.config.folder) for f in [ctx.config.path, *inputs(ctx)]]
    meta = {"provenance": provenance(ctx.config.config_hash, records), "samples": int(columns["t"].size)}
    target = ctx.processed / OUTPUT
    write_table(target, columns, NAME, meta)
    return target
