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


def _system_counts(system: SystemConfig) -> tuple[np.ndarray, np.ndarray]:
    """Times and unwrapped counts (n, k) of one system, checked."""
    data = read_columns(system.file, [system.time_column, *system.columns])
    t = data[system.time_column]
    check_increasing(system.file, system.time_column, t)
    counts = []
    for column in system.columns:
        check_integral(system.file, column, data[column])
        counts.append(unwrap_counts(data[column], system.counter_bits))
    return t, np.stack(counts, axis=1)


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
    timeline, reference_counts = _system_counts(reference)
    keep = np.ones(timeline.size, dtype=bool)
    counts = {reference.name: reference_counts}
    for system in ctx.config.systems[1:]:
        if system.file == reference.file and system.time_column == reference.time_column:
            counts[system.name] = _system_counts(system)[1]
            continue
        t, own = _system_counts(system)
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
