"""Stage ``ingest``: raw logs -> ``processed/<experiment>/ingest.parquet``.

Joint angles of every system on the reference system's timeline, and the
laser interval of Eq. 31 (``yr_lo``, ``yr_hi``).

Every log's time is put on the reference clock in seconds first
(``time_unit``, ``time_offset_s``). What the readers tolerated (a CSV's
cut-off last line) is stored as plain sentences under ``warnings`` in the
file metadata. The file metadata also holds, under
``coverage``, how much of every log the timeline keeps (:mod:`plpipe.core.coverage`).

The logs stream: the reference log's blocks are the timeline's blocks, and
every other log (a PL log on its own clock, the laser log) is read forward
in step (:class:`~plpipe.io.log_window.LogWindow`), holding only the samples
that interpolate the current block. Counters are unwrapped and times checked
across block boundaries, and each log's times go to a spill file for the
coverage, so memory does not grow with the log. An input error found late
(a bad value in a log's last block) leaves no ingest.parquet: the write is
atomic, and an older one stays as it was.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack, closing
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.coverage import GAP_PERIODS, LISTED_GAPS, Blocks, coverage_document, log_coverage
from plpipe.core.signals import counts_to_angles, laser_interval, resample, span_of, to_seconds, unwrap_counts
from plpipe.errors import InputError
from plpipe.io.columns import CHUNK_ROWS
from plpipe.io.config import LaserConfig, SystemConfig
from plpipe.io.experiment import StageContext
from plpipe.io.log_window import TIME, LogWindow
from plpipe.io.logs import LogBlock, check_increasing, check_integral, open_log, row_bound
from plpipe.io.overlap import read_ahead
from plpipe.io.parquet import write_chunks
from plpipe.io.provenance import input_record, provenance
from plpipe.io.spill import SpilledColumn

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


@dataclass(frozen=True)
class _Log:
    """One raw log as ingest reads it.

    Attributes
    ----------
    file : Path
        The log.
    clock : SystemConfig or LaserConfig
        Whose time settings apply (systems sharing a log share its clock).
    systems : tuple of SystemConfig
        The systems whose counts it holds (none for the laser log).
    laser : LaserConfig or None
        The laser, for the laser log.
    """

    file: Path
    clock: SystemConfig | LaserConfig
    systems: tuple[SystemConfig, ...] = ()
    laser: LaserConfig | None = None

    @property
    def key(self) -> tuple[Path, str]:
        """(file, time column): what identifies a chain log."""
        return self.file, self.clock.time_column

    @property
    def columns(self) -> list[str]:
        """The columns read: time first, then every system's counts (each once) or the laser readings."""
        values = [c for s in self.systems for c in s.columns] if self.laser is None else [s.column for s in self.laser.sensors]
        return [self.clock.time_column, *dict.fromkeys(values)]


def _chain_logs(systems: tuple[SystemConfig, ...]) -> list[_Log]:
    """Each chain log once, in config order, with the systems it holds."""
    held: dict[tuple[Path, str], list[SystemConfig]] = {}
    for system in systems:
        held.setdefault((system.file, system.time_column), []).append(system)
    return [_Log(file, group[0], tuple(group)) for (file, _), group in held.items()]


def _sensor_key(index: int) -> str:
    """Key of laser sensor ``index``'s y in a converted block."""
    return f"laser{index}"


def _converted(log: _Log, blocks: Iterator[LogBlock], spill: SpilledColumn) -> Iterator[dict[str, np.ndarray]]:
    """A log's blocks checked and converted: time in seconds on the reference clock, absolute counts or laser y.

    Time must increase and counts be whole across block boundaries; each
    block's times are also appended to ``spill``.
    """
    before: float | None = None
    carries: dict[str, tuple[float, int]] = {}
    for block in blocks:
        logged = block.values[log.clock.time_column]
        check_increasing(log.file, log.clock.time_column, logged, block.start, before)
        before = logged[-1]
        converted = {TIME: to_seconds(logged, log.clock.time_unit.per_second, log.clock.time_offset_s)}
        spill.append(converted[TIME])
        for system in log.systems:
            converted.update(_system_counts(system, block, carries))
        if log.laser is not None:  # y = y_at_zero_m + sign * reading * metres_per_unit
            for index, sensor in enumerate(log.laser.sensors):
                converted[_sensor_key(index)] = sensor.y_at_zero_m + sensor.sign * block.values[sensor.column] * log.laser.metres_per_unit
        yield converted


def _system_counts(system: SystemConfig, block: LogBlock, carries: dict[str, tuple[float, int]]) -> dict[str, np.ndarray]:
    """Unwrapped counts of one system in a block, keyed by its theta columns; ``carries`` holds each counter's last sample."""
    counts = {}
    for column, key in zip(system.columns, system.theta_columns()):
        logged = block.values[column]
        check_integral(system.file, column, logged, block.start)
        counts[key] = unwrap_counts(logged, system.counter_bits, carries.get(key))
        carries[key] = (logged[-1], int(counts[key][-1]))
    return counts


def _angles(system: SystemConfig, counts: list[np.ndarray]) -> list[np.ndarray]:
    """Joint angles from absolute (possibly interpolated) counts, one array per joint, each with its own r_j."""
    joints = zip(counts, system.home_rad, system.direction, system.resolution_rad)
    return [counts_to_angles(c, home, direction, r) for c, home, direction, r in joints]


@dataclass
class _Kept:
    """What the stream has kept of the timeline so far (it grows as blocks pass).

    Attributes
    ----------
    samples : int
        Rows written [1].
    first, last : float
        First and last time written [s].
    laser_seen : bool
        Some row lies in the laser's span and the check window.
    """

    samples: int = 0
    first: float = np.nan
    last: float = np.nan
    laser_seen: bool = False


@dataclass(frozen=True)
class _Sources:
    """The streams of every log, and what they leave for the metadata.

    Attributes
    ----------
    reference : iterator of dict
        The reference log's converted blocks.
    windows : dict
        Per other chain log (file, time column): its window.
    laser : LogWindow
        The laser log's window.
    clocks : dict of Path to Blocks
        Each log's spilled times (chain logs, then the laser), for the coverage.
    reference_t : Blocks
        The reference log's spilled times.
    warnings : list of str
        What the log readers tolerated, one plain sentence each.
    kept : _Kept
        Filled in as the timeline streams.
    stack : ExitStack
        Closes the readers and spill files: use the sources as a context manager.
    """

    reference: Iterator[dict[str, np.ndarray]]
    windows: dict[tuple[Path, str], LogWindow]
    laser: LogWindow
    clocks: dict[Path, Blocks]
    reference_t: Blocks
    warnings: list[str]
    stack: ExitStack
    kept: _Kept = field(default_factory=_Kept)

    def __enter__(self) -> _Sources:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stack.close()


def _sources(ctx: StageContext) -> _Sources:
    """Open every log in config order: its file, header and columns are checked now, its values as it streams."""
    with ExitStack() as stack:
        warnings: list[str] = []  # plain sentences, kept in the metadata for the later stages and the check
        streams, clocks = {}, {}
        for log in [*_chain_logs(ctx.config.systems), _Log(ctx.config.laser.file, ctx.config.laser, laser=ctx.config.laser)]:
            spill = stack.enter_context(SpilledColumn())
            blocks = open_log(log.file, log.columns, warnings)
            streams[log] = stack.enter_context(closing(read_ahead(_converted(log, blocks, spill))))  # read and converted in the background
            clocks[log] = spill.blocks
        chains, laser = list(streams)[:-1], list(streams)[-1]
        log_clocks = {log.file: clocks[log] for log in chains}
        log_clocks.setdefault(laser.file, clocks[laser])
        reference = next(log for log in chains if log.key == (ctx.config.reference.file, ctx.config.reference.time_column))
        windows = {log.key: LogWindow(streams[log]) for log in chains if log is not reference}
        return _Sources(streams[reference], windows, LogWindow(streams[laser]), log_clocks, clocks[reference], warnings, stack.pop_all())


def _coverage(ctx: StageContext, sources: _Sources) -> dict[str, Any]:
    """Span, share of the reference, dropped samples and gaps of every log (chain logs, then the laser)."""
    kept = (sources.kept.first, sources.kept.last)
    folder = ctx.config.folder.resolve()
    logs = [log_coverage(file.relative_to(folder).as_posix(), t, sources.reference_t, kept) for file, t in sources.clocks.items()]
    return coverage_document(kept, logs)


def _rows(ctx: StageContext, sources: _Sources, block: dict[str, np.ndarray], part: slice) -> dict[str, np.ndarray]:
    """Every column of ingest.parquet for the timeline rows ``part`` of a reference block."""
    t = block[TIME][part]
    columns = {"t": t}
    for system in ctx.config.systems:
        window = sources.windows.get((system.file, system.time_column))
        if window is None:  # on the reference log
            counts = [block[key][part] for key in system.theta_columns()]
        else:  # onto the timeline, inside the log's span by construction
            counts = [resample(t, window[TIME], window[key]) for key in system.theta_columns()]
        columns.update(zip(system.theta_columns(), _angles(system, counts)))
    # the laser interval, Eq. 31; NaN outside the laser's span
    laser = sources.laser
    y = [resample(t, laser[TIME], laser[_sensor_key(index)]) for index in range(len(ctx.config.laser.sensors))]
    columns["yr_lo"], columns["yr_hi"] = laser_interval(np.stack(y))
    return columns


def _check_window(ctx: StageContext) -> tuple[float, float]:
    """The check window [t_start, t_end] (unbounded where not set) [s]."""
    window = ctx.config.check
    return (-np.inf if window.t_start is None else window.t_start), (np.inf if window.t_end is None else window.t_end)


def _note_kept(ctx: StageContext, sources: _Sources, t: np.ndarray) -> None:
    """Count rows written, and whether one lies in the laser's span inside the check window."""
    kept, laser = sources.kept, sources.laser
    kept.first = kept.first if kept.samples else float(t[0])
    kept.last, kept.samples = float(t[-1]), kept.samples + t.size
    start, stop = _check_window(ctx)
    seen = (t >= laser.first) & (t <= laser.last) & (t >= start) & (t <= stop)
    kept.laser_seen = kept.laser_seen or bool(seen.any())


def _timeline(ctx: StageContext, sources: _Sources) -> Iterator[dict[str, np.ndarray]]:
    """The rows of ingest.parquet, a reference block at a time: its samples inside the span of every other chain log."""
    windows = [*sources.windows.values(), sources.laser]
    for block in sources.reference:
        t = block[TIME]
        for window in windows:
            window.reach(t[-1])
        start = max((window.first for window in sources.windows.values()), default=-np.inf)
        stop = min((window.last for window in sources.windows.values()), default=np.inf)
        part = span_of(t, np.array([start, stop]))
        if part.start < part.stop:
            rows = _rows(ctx, sources, block, part)
            _note_kept(ctx, sources, rows["t"])
            yield rows
        for window in windows:
            window.forget_before(t[-1])
    for window in windows:
        window.drain()  # every value checked, every time spilled for the coverage
    _check_overlaps(ctx, sources)


def _check_overlaps(ctx: StageContext, sources: _Sources) -> None:
    """Refuse a timeline that is empty, or that has no laser sample inside the check window.

    The check of Table III needs such samples; without them it would fail
    only after positions, fusion and bias removal had been computed. (Its
    readings and ``y_at_zero_m`` are finite and bounded by the reader and
    the config, so every such sample has a finite laser interval.)
    """
    reference = ctx.config.reference
    if sources.kept.samples == 0:
        offender = next(s for s in ctx.config.systems[1:] if s.file != reference.file)
        raise InputError(f"no overlap in time with the reference log {reference.file.name}", offender.file)
    if not sources.kept.laser_seen:
        laser, (start, stop), kept = ctx.config.laser, _check_window(ctx), sources.kept
        raise InputError(
            f"no time in common with the reference log {reference.file.name} inside the check window"
            f" [{start:g}, {stop:g}] s (laser {sources.laser.first:g} to {sources.laser.last:g} s, reference {kept.first:g} to {kept.last:g} s)",
            laser.file,
            laser.time_column,
        )


def _chunks(blocks: Iterator[dict[str, np.ndarray]], rows: int) -> Iterator[dict[str, np.ndarray]]:
    """The same rows in chunks of exactly ``rows`` (the last one shorter): one row group each, whatever the log's blocks.

    A block that is a chunk already (a Parquet log's blocks are as long) is
    passed on as it is, not copied.
    """
    held: list[dict[str, np.ndarray]] = []
    count = 0
    for block in blocks:
        held.append(block)
        count += len(block["t"])
        if count < rows:
            continue
        joined = held[0] if len(held) == 1 else {key: np.concatenate([part[key] for part in held]) for key in block}
        ends = range(rows, count + 1, rows)
        for end in ends:
            yield {key: values[end - rows : end] for key, values in joined.items()}
        rest = [{key: values[ends[-1] :] for key, values in joined.items()}] if count > ends[-1] else []
        held, count = rest, count - ends[-1]
    if count:
        yield {key: np.concatenate([part[key] for part in held]) for key in held[0]}


def run(ctx: StageContext) -> Path:
    """Ingest the raw logs and write ingest.parquet; return its path."""
    target = ctx.processed / OUTPUT
    with _sources(ctx) as sources:
        def meta() -> dict[str, Any]:  # once every log has streamed past
            # the inputs' hashes: computed meanwhile by the runner's stamps (plpipe.io.provenance remembers them)
            records = [ctx.config.input_record(), *(input_record(f, ctx.config.folder) for f in inputs(ctx))]
            document = {"provenance": provenance(ctx.config.config_hash, records), "samples": sources.kept.samples}
            return {**document, WARNINGS_KEY: sources.warnings, "coverage": _coverage(ctx, sources)}

        rows = row_bound(ctx.config.reference.file)  # ingest keeps at most the reference's samples
        write_chunks(target, _chunks(_timeline(ctx, sources), CHUNK_ROWS), NAME, meta, rows)
    return target
