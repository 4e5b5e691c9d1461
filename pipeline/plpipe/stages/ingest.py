"""Stage ``ingest``: raw logs -> ``processed/<experiment>/ingest.parquet``.

Joint angles of every system on the reference system's timeline, and the
laser interval of Eq. 31 (``yr_lo``, ``yr_hi``).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from plpipe.core.signals import counts_to_angles, laser_interval, resample, unwrap_counts, within_span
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


def _system_counts(system: SystemConfig, log: dict[str, np.ndarray]) -> np.ndarray:
    """Unwrapped counts (n, k) of one system from its log."""
    counts = []
    for column in system.columns:
        check_integral(system.file, column, log[column])
        counts.append(unwrap_counts(log[column], system.counter_bits))
    return np.stack(counts, axis=1)


def _angles(system: SystemConfig, counts: np.ndarray) -> np.ndarray:
    """Joint angles (n, k) from absolute (possibly interpolated) counts."""
    r = system.resolution_rad
    return np.stack(
        [counts_to_angles(counts[:, j], system.home_rad[j], system.direction[j], r) for j in range(system.n_joints)],
        axis=1,
    )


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


def compute(ctx: StageContext) -> dict[str, np.ndarray]:
    """All columns of ingest.parquet, in order."""
    reference = ctx.config.reference
    logs = _read_logs(ctx.config.systems)
    reference_log = logs[reference.file, reference.time_column]
    timeline = reference_log[reference.time_column]
    keep = np.ones(timeline.size, dtype=bool)
    counts = {}
    for system in ctx.config.systems:
        log = logs[system.file, system.time_column]
        own = _system_counts(system, log)
        if log is reference_log:
            counts[system.name] = own
            continue
        t = log[system.time_column]
        keep &= within_span(timeline, t)
        counts[system.name] = np.stack([resample(timeline, t, own[:, j]) for j in range(system.n_joints)], axis=1)
    if not keep.any():
        offender = next(s for s in ctx.config.systems[1:] if s.file != reference.file)
        raise InputError(f"no overlap in time with the reference log {reference.file.name}", offender.file)
    columns = {"t": timeline[keep]}
    for system in ctx.config.systems:
        angles = _angles(system, counts[system.name][keep])
        columns.update(zip(system.theta_columns(), angles.T))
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
