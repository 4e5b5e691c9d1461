"""Stage ``ingest``: raw logs -> ``processed/<experiment>/ingest.parquet``.

Joint angles of every system on the reference system's timeline, and the
laser interval of Eq. 31 (``yr_lo``, ``yr_hi``).

Every log's time is put on the reference clock in seconds first
(``time_unit``, ``time_offset_s``). What the readers tolerated (a CSV's
cut-off last line) is stored as plain sentences under ``warnings`` in the
file metadata. The file metadata also holds, under
``coverage``, how much of every log the timeline keeps (:mod:`plpipe.core.coverage`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.coverage import GAP_PERIODS, LISTED_GAPS, coverage_document, log_coverage
from plpipe.core.signals import counts_to_angles, laser_interval, resample, span_of, to_seconds, unwrap_counts
from plpipe.core.tiles import tiles
from plpipe.errors import InputError
from plpipe.io.columns import CHUNK_ROWS
from plpipe.io.config import LaserConfig, SystemConfig
from plpipe.io.experiment import StageContext
from plpipe.io.logs import check_increasing, check_integral, read_columns
from plpipe.io.parquet import write_chunks
from plpipe.io.provenance import input_record, provenance

NAME = "ingest"
OUTPUT = "ingest.parquet"
WARNINGS_KEY = "warnings"  # file metadata: what ingest tolerated in the raw logs, one plain sentence each


INGEST_KEYS = ("name", "file", "time_column", "time_unit", "time_offset_s", "columns", "home_rad", "pulses_per_rev", "quadrature", "gear_ratio", "direction", "counter_bits")


def inputs(ctx: StageContext) -> list[Path]:
    """The raw files this stage reads, each once, in config order."""
    files = [s.file for s in ctx.config.systems] + [ctx.config.laser.file]
    return list(dict.fromkeys(files))


def outputs(ctx: StageContext) -> list[Path]:
    """The files this stage writes."""
    return [ctx.processed / OUTPUT]


def params(ctx: StageContext) -> dict[str, Any]:
    """The settings of experiment.toml this stage uses (and the gap rule of its coverage metadata)."""
    systems = [{key: getattr(s, key) for key in INGEST_KEYS} for s in ctx.config.systems]
    return {"systems": systems, "laser": asdict(ctx.config.laser), "coverage": {"gap_periods": GAP_PERIODS, "listed_gaps": LISTED_GAPS}}


def _read_logs(systems: tuple[SystemConfig, ...], warnings: list[str]) -> dict[tuple[Path, str], dict[str, np.ndarray]]:
    """Each log file read once, with every column its systems use, its time checked and put in seconds on the reference clock."""
    wanted: dict[tuple[Path, str], list[str]] = {}
    clocks: dict[tuple[Path, str], SystemConfig] = {}
    for system in systems:
        wanted.setdefault((system.file, system.time_column), []).extend(system.columns)
        clocks.setdefault((system.file, system.time_column), system)  # systems sharing a log share its clock (config)
    logs = {}
    for (file, time_column), columns in wanted.items():
        log = read_columns(file, [time_column, *dict.fromkeys(columns)], warnings)
        log[time_column] = _on_reference_clock(clocks[file, time_column], file, log[time_column])
        logs[file, time_column] = log
    return logs


def _on_reference_clock(clock: SystemConfig | LaserConfig, file: Path, logged: np.ndarray) -> np.ndarray:
    """A log's time column, checked to increase, in seconds with its offset added (``time_unit``, ``time_offset_s``)."""
    check_increasing(file, clock.time_column, logged)
    return to_seconds(logged, clock.time_unit.per_second, clock.time_offset_s)


def _system_counts(system: SystemConfig, log: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Unwrapped counts of one system from its log, one array (n,) per joint."""
    counts = []
    for column in system.columns:
        check_integral(system.file, column, log[column])
        counts.append(unwrap_counts(log[column], system.counter_bits))
    return counts


def _angles(system: SystemConfig, counts: list[np.ndarray]) -> list[np.ndarray]:
    """Joint angles from absolute (possibly interpolated) counts, one array per joint, each with its own r_j."""
    joints = zip(counts, system.home_rad, system.direction, system.resolution_rad)
    return [counts_to_angles(c, home, direction, r) for c, home, direction, r in joints]


@dataclass(frozen=True)
class _Sources:
    """Everything read and checked from the raw logs, before the first row is written.

    Attributes
    ----------
    timeline : ndarray, shape (n,)
        Reference times inside every other log's span [s].
    counts : list of list of ndarray
        Per system, per joint: unwrapped counts of the whole log [count].
    clocks : list of ndarray or None
        Per system: the times of its own log [s], or None on the reference log
        (its counts are then cut to the timeline by ``span``).
    span : slice
        The timeline's samples in the reference log.
    laser_t : ndarray, shape (m,)
        Laser log times [s].
    laser_y : list of ndarray, shape (m,)
        y seen by each laser sensor [m].
    warnings : list of str
        What the log readers tolerated, one plain sentence each.
    coverage : dict
        What the timeline keeps of every log (:func:`plpipe.core.coverage.coverage_document`).
    """

    timeline: np.ndarray
    counts: list[list[np.ndarray]]
    clocks: list[np.ndarray | None]
    span: slice
    laser_t: np.ndarray
    laser_y: list[np.ndarray]
    warnings: list[str]
    coverage: dict[str, Any]


def _laser_readings(ctx: StageContext, warnings: list[str]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Laser times on the reference clock and every sensor's y (``y_at_zero + sign * reading * metres_per_unit``), checked."""
    laser = ctx.config.laser
    data = read_columns(laser.file, [laser.time_column, *[s.column for s in laser.sensors]], warnings)
    t = _on_reference_clock(laser, laser.file, data[laser.time_column])
    return t, [s.y_at_zero_m + s.sign * data[s.column] * laser.metres_per_unit for s in laser.sensors]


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


def _coverage(ctx: StageContext, clocks: dict[Path, np.ndarray], reference_t: np.ndarray, timeline: np.ndarray) -> dict[str, Any]:
    """Span, share of the reference, dropped samples and gaps of every log (chain logs, then the laser)."""
    kept = (float(timeline[0]), float(timeline[-1]))
    folder = ctx.config.folder.resolve()
    logs = [log_coverage(file.relative_to(folder).as_posix(), t, reference_t, kept) for file, t in clocks.items()]
    return coverage_document(kept, logs)


def _sources(ctx: StageContext) -> _Sources:
    """Read and check every raw log (raising any input error before writing starts)."""
    reference = ctx.config.reference
    warnings: list[str] = []  # plain sentences, kept in the metadata for the later stages and the check
    logs = _read_logs(ctx.config.systems, warnings)
    reference_log = logs[reference.file, reference.time_column]
    own_logs = [logs[system.file, system.time_column] for system in ctx.config.systems]
    counts = [_system_counts(system, log) for system, log in zip(ctx.config.systems, own_logs)]
    span = _common_span(ctx, logs, reference_log[reference.time_column])
    clocks = [None if log is reference_log else log[system.time_column] for system, log in zip(ctx.config.systems, own_logs)]
    timeline = reference_log[reference.time_column][span]
    laser_t, laser_y = _laser_readings(ctx, warnings)
    _check_laser_overlap(ctx, timeline, laser_t)
    log_clocks = {file: log[time_column] for (file, time_column), log in logs.items()}
    log_clocks.setdefault(ctx.config.laser.file, laser_t)
    coverage = _coverage(ctx, log_clocks, reference_log[reference.time_column], timeline)
    return _Sources(timeline, counts, clocks, span, laser_t, laser_y, warnings, coverage)


def _check_laser_overlap(ctx: StageContext, timeline: np.ndarray, laser_t: np.ndarray) -> None:
    """Refuse a laser log with no time in common with the timeline inside the check window.

    The check of Table III needs such samples; without them it would fail
    only after positions, fusion and bias removal had been computed. (Its
    readings and ``y_at_zero_m`` are finite and bounded by the reader and
    the config, so every such sample has a finite laser interval.)
    """
    window = ctx.config.check
    start = -np.inf if window.t_start is None else window.t_start
    stop = np.inf if window.t_end is None else window.t_end
    seen = timeline[span_of(timeline, laser_t)]
    if not np.any((seen >= start) & (seen <= stop)):
        laser = ctx.config.laser
        raise InputError(
            f"no time in common with the reference log {ctx.config.reference.file.name} inside the check window"
            f" [{start:g}, {stop:g}] s (laser {laser_t[0]:g} to {laser_t[-1]:g} s, reference {timeline[0]:g} to {timeline[-1]:g} s)",
            laser.file,
            laser.time_column,
        )


def _rows(ctx: StageContext, sources: _Sources, block: slice) -> dict[str, np.ndarray]:
    """Every column of ingest.parquet for one block of the timeline."""
    t = sources.timeline[block]
    columns = {"t": t}
    on_reference = range(sources.span.start, sources.span.stop)[block]  # the block's rows in the reference log
    for system, counts, clock in zip(ctx.config.systems, sources.counts, sources.clocks):
        if clock is None:
            counts = [c[on_reference.start : on_reference.stop] for c in counts]
        else:  # onto the timeline, inside the log's span by construction
            counts = [resample(t, clock, c) for c in counts]
        columns.update(zip(system.theta_columns(), _angles(system, counts)))
    # the laser interval, Eq. 31; NaN outside the laser's span
    columns["yr_lo"], columns["yr_hi"] = laser_interval(np.stack([resample(t, sources.laser_t, y) for y in sources.laser_y]))
    return columns


def _blocks(ctx: StageContext, sources: _Sources) -> Iterator[dict[str, np.ndarray]]:
    """The rows of ingest.parquet, CHUNK_ROWS at a time, every column in order.

    Resampling and conversion run block by block, so each block is computed
    while the one before is being written.
    """
    for block in tiles(sources.timeline.size, CHUNK_ROWS):
        yield _rows(ctx, sources, block)


def run(ctx: StageContext) -> Path:
    """Ingest the raw logs and write ingest.parquet; return its path."""
    sources = _sources(ctx)
    records = [ctx.config.input_record(), *(input_record(f, ctx.config.folder) for f in inputs(ctx))]  # the config as parsed
    meta = {"provenance": provenance(ctx.config.config_hash, records), "samples": int(sources.timeline.size), WARNINGS_KEY: sources.warnings, "coverage": sources.coverage}
    target = ctx.processed / OUTPUT
    write_chunks(target, _blocks(ctx, sources), NAME, meta)
    return target
