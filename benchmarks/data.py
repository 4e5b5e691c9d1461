"""Inputs of the benchmarks: simulated experiments of the paper's set-up, cached under benchmarks/data/.

Every experiment is written by plpipe's simulator (three chains, 1 kHz) in
CSV; :func:`parquet_experiment` converts its logs to Parquet and rewrites the
``file = ...`` keys of experiment.toml. A log longer than PIECE_SAMPLES is
simulated in consecutive pieces of PIECE_SAMPLES samples (each on clocks
started where the previous piece ends, with its own seed) and the pieces'
logs are joined: the simulator keeps the whole truth in memory, about
1.8 GB per million samples. A folder is reused when its marker file says it
was completed with the same recipe.

Above REPEAT_SAMPLES (the opt-in 100M) simulating would take hours, so the
experiment is assembled from the cached REPEAT_SAMPLES Parquet experiment
(:func:`repeated_experiment`): each log, and truth.parquet, is that
experiment's repeated ``samples / REPEAT_SAMPLES`` times, repetition ``k``
with every clock shifted by ``k`` times its duration (REPEAT_SAMPLES /
RATE_HZ), dropping the rows not later than the previous repetition's last (as
:func:`join_logs` does at a seam). It is streamed through ParquetWriter in
row groups of ROW_GROUP_ROWS, so memory stays bounded. The weave ends near
the pose it starts at (the 16-bit PL counters move under a thousand counts
over a seam), so the unwrapped counts of every repetition are those of the first.
The check window spans all repetitions; the recipe names the source's.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from plpipe.io.arrow_numpy import column_values, float_array
from plpipe.io.atomic import atomic_path, atomic_write_text
from plpipe.simulate.model import SimulationSetup
from plpipe.simulate.writer import CONFIG_FILE, LASER_FILE, PASSIVE_FILE, REFERENCE_FILE, TRUTH_FILE, simulate_experiment

DATA_ROOT = Path(__file__).resolve().parent / "data"
RATE_HZ = 1000.0  # [Hz] reference sampling rate of every benchmark experiment
PIECE_SAMPLES = 1_000_000  # samples simulated in one go
SEED = 2024  # seed of the first piece; piece i uses SEED + i
MARKER = "benchmark-input.json"
RECIPE_VERSION = 1  # bump to regenerate every cached input
REPEAT_SAMPLES = 10_000_000  # above it an experiment repeats this one's Parquet logs (see the module docstring)
ROW_GROUP_ROWS = 1_048_576  # rows per row group of a repeated log (pyarrow's default limit, as pandas writes)
TIME_COLUMN = "t"  # of every simulated log and of truth.parquet
LOGS = (REFERENCE_FILE, PASSIVE_FILE, LASER_FILE)
SUFFIXES = {"k": 1_000, "M": 1_000_000}


def size_label(samples: int) -> str:
    """``10000 -> "10k"``, ``1000000 -> "1M"``, other counts as digits."""
    for suffix, scale in sorted(SUFFIXES.items(), key=lambda item: -item[1]):
        if samples % scale == 0:
            return f"{samples // scale}{suffix}"
    return str(samples)


def parse_size(text: str) -> int:
    """``"10k" -> 10000``, ``"1M" -> 1000000``, ``"2500" -> 2500``; ValueError otherwise."""
    text = text.strip()
    scale = SUFFIXES.get(text[-1:], 1)
    digits = text[:-1] if text[-1:] in SUFFIXES else text
    if not digits.isdigit() or int(digits) == 0:
        raise ValueError(f"not a sample count: {text!r} (use e.g. 10k, 1M, 2500)")
    return int(digits) * scale


def _recipe(samples: int, seed: int, fmt: str) -> dict:
    return {"version": RECIPE_VERSION, "samples": samples, "seed": seed, "rate_hz": RATE_HZ, "format": fmt}


def _cached(folder: Path, recipe: dict) -> bool:
    marker = folder / MARKER
    return marker.is_file() and json.loads(marker.read_text(encoding="utf-8")) == recipe


def _fresh(folder: Path) -> None:
    if folder.exists():
        shutil.rmtree(folder)


def _piece_options(offset_s: float) -> dict:
    """Set-up options that start every clock ``offset_s`` later than the paper's set-up."""
    setup = SimulationSetup()
    shift = lambda clock: dataclasses.replace(clock, start_s=clock.start_s + offset_s)  # noqa: E731
    return {
        "reference_clock": shift(setup.reference_clock),
        "passive_clock": shift(setup.passive_clock),
        "laser": dataclasses.replace(setup.laser, clock=shift(setup.laser.clock)),
    }


def _last_time(lines: list[bytes]) -> float:
    return float(lines[-1].split(b",", 1)[0])


def join_logs(pieces: list[Path], target: Path) -> None:
    """Concatenate one CSV log of consecutive pieces, dropping rows not later than the previous piece's last.

    Parameters
    ----------
    pieces : list of Path
        The same log (e.g. pl.csv) of each piece, in time order.
    target : Path
        The joined log, written atomically.
    """
    with atomic_path(target) as tmp, open(tmp, "wb") as out:
        last = None
        for index, piece in enumerate(pieces):
            lines = piece.read_bytes().splitlines()
            header, rows = lines[0], lines[1:]
            if index == 0:
                out.write(header + b"\n")
            first = 0
            while last is not None and float(rows[first].split(b",", 1)[0]) <= last:
                first += 1  # this clock started before the previous piece's ended
            out.write(b"\n".join(rows[first:]) + b"\n")
            last = _last_time(rows)


def _join_truth(pieces: list[Path], target: Path) -> None:
    """Concatenate truth.parquet of the pieces (the reference timelines do not overlap)."""
    schema = pq.read_schema(pieces[0])
    with atomic_path(target) as tmp:
        with pq.ParquetWriter(tmp, schema, compression="zstd") as writer:
            for piece in pieces:
                writer.write_table(pq.read_table(piece))


def _joined_config(first_piece: Path, name: str, pieces: int, duration_s: float, how: str = "simulated pieces") -> str:
    """experiment.toml of the first piece, renamed and with the check window over ``pieces`` of ``duration_s``."""
    text = (first_piece / CONFIG_FILE).read_text(encoding="utf-8")
    start = float(re.search(r"^t_start = ([0-9.e+-]+)", text, re.M).group(1))
    text = re.sub(r"^# (Regenerate it with: |Assembled by ).*$", f"# Assembled by benchmarks/data.py from {pieces} {how} of {duration_s:g} s.", text, flags=re.M)
    text = re.sub(r'^id = "[^"]*"', f'id = "{name}"', text, flags=re.M)
    return re.sub(r"^t_end = [0-9.e+-]+", f"t_end = {round(start + pieces * duration_s, 6)!r}", text, flags=re.M)


def _simulate_in_pieces(folder: Path, samples: int, seed: int) -> None:
    """Simulate ``samples`` samples as pieces of PIECE_SAMPLES and join them into ``folder``."""
    count = -(-samples // PIECE_SAMPLES)
    duration_s = PIECE_SAMPLES / RATE_HZ
    scratch = folder.with_name(folder.name + ".pieces")
    _fresh(scratch)
    pieces = []
    for i in range(count):
        piece = scratch / f"piece-{i}"
        simulate_experiment(piece, seed=seed + i, duration_s=duration_s, rate_hz=RATE_HZ, **_piece_options(i * duration_s))
        pieces.append(piece)
    folder.mkdir(parents=True)
    for log in LOGS:
        join_logs([piece / log for piece in pieces], folder / log)
    _join_truth([piece / TRUTH_FILE for piece in pieces], folder / TRUTH_FILE)
    atomic_write_text(folder / CONFIG_FILE, _joined_config(pieces[0], folder.name, count, duration_s))
    shutil.rmtree(scratch)


def repeat_log(source: Path, target: Path, times: int, shift_s: float) -> None:
    """Write a Parquet log repeated ``times`` times, repetition k on clocks ``k * shift_s`` later, streamed.

    Parameters
    ----------
    source : Path
        A Parquet log (or truth.parquet) whose first column need not be the time
        but whose column TIME_COLUMN is strictly increasing [s].
    target : Path
        The repeated log, written atomically, row groups of at most ROW_GROUP_ROWS.
    times : int
        Repetitions, >= 1.
    shift_s : float
        Shift of each repetition's clock against the previous one [s].

    Rows not later than the previous repetition's last are dropped (a clock
    that started before the previous one ended); the schema (and its metadata)
    is the source's.
    """
    handle = pq.ParquetFile(source)
    schema = handle.schema_arrow
    index = schema.get_field_index(TIME_COLUMN)
    last = -np.inf
    with atomic_path(target) as tmp, pq.ParquetWriter(tmp, schema, compression="zstd") as writer:
        for k in range(times):
            for batch in handle.iter_batches(batch_size=ROW_GROUP_ROWS):
                t = column_values(batch.column(index)) + k * shift_s
                table = pa.Table.from_batches([batch]).set_column(index, schema.field(index), float_array(t))
                writer.write_table(table.filter(pa.array(t > last)), row_group_size=ROW_GROUP_ROWS)
                last = float(t[-1])


def is_assembled(samples: int, fmt: str, root: Path = DATA_ROOT) -> bool:
    """Whether the cached experiment of that size and format was completed (its marker is there)."""
    return (root / f"sim-{size_label(samples)}-{fmt}" / MARKER).is_file()


def _logs_and_truth(folder: Path) -> list[str]:
    """The log files experiment.toml names, and truth.parquet when present."""
    config = (folder / CONFIG_FILE).read_text(encoding="utf-8")
    logs = sorted(set(re.findall(r'^file\s*=\s*"([^"]+)"', config, re.M)))
    return logs + ([TRUTH_FILE] if (folder / TRUTH_FILE).is_file() else [])


def repeated_experiment(source: Path, target: Path, times: int, duration_s: float) -> Path:
    """An experiment whose logs and truth are those of ``source`` repeated ``times`` times (see the module docstring).

    Parameters
    ----------
    source : Path
        An experiment with Parquet logs whose clocks span ``duration_s``.
    target : Path
        The new experiment folder (replaced if it exists).
    times : int
        Repetitions.
    duration_s : float
        Duration of the source's logs, the shift of each repetition [s].

    Returns
    -------
    Path
        The assembled experiment, ``target``.
    """
    _fresh(target)
    target.mkdir(parents=True)
    for log in _logs_and_truth(source):
        if not log.endswith(".parquet"):
            raise ValueError(f"{source / log}: only Parquet logs are repeated")
        repeat_log(source / log, target / log, times, duration_s)
    atomic_write_text(target / CONFIG_FILE, _joined_config(source, target.name, times, duration_s, f"repetitions of {source.name}"))
    return target


def _repeated(samples: int, root: Path) -> Path:
    """The cached Parquet experiment of ``samples`` (a multiple of REPEAT_SAMPLES) assembled by repetition."""
    if samples % REPEAT_SAMPLES:
        raise ValueError(f"{samples} samples: above {REPEAT_SAMPLES} use a multiple of it")
    source = experiment(REPEAT_SAMPLES, "parquet", root)
    folder = root / f"sim-{size_label(samples)}-parquet"
    recipe = {**_recipe(samples, SEED, "parquet"), "repeats": json.loads((source / MARKER).read_text(encoding="utf-8"))}
    if not _cached(folder, recipe):
        repeated_experiment(source, folder, samples // REPEAT_SAMPLES, REPEAT_SAMPLES / RATE_HZ)
        atomic_write_text(folder / MARKER, json.dumps(recipe) + "\n")
    return folder


def csv_experiment(samples: int, root: Path = DATA_ROOT, seed: int = SEED) -> Path:
    """A simulated experiment of ``samples`` reference samples at RATE_HZ, CSV logs (cached).

    Parameters
    ----------
    samples : int
        Samples of the reference log (a multiple of PIECE_SAMPLES above it).
    root : Path
        Where the cached inputs live.
    seed : int
        Seed of the simulation (of its first piece).

    Returns
    -------
    Path
        The experiment folder ``<root>/sim-<size>-csv``.
    """
    if samples > PIECE_SAMPLES and samples % PIECE_SAMPLES:
        raise ValueError(f"{samples} samples: above {PIECE_SAMPLES} use a multiple of it")
    folder = root / f"sim-{size_label(samples)}-csv"
    recipe = _recipe(samples, seed, "csv")
    if _cached(folder, recipe):
        return folder
    _fresh(folder)
    if samples <= PIECE_SAMPLES:
        simulate_experiment(folder, seed=seed, duration_s=samples / RATE_HZ, rate_hz=RATE_HZ)
    else:
        _simulate_in_pieces(folder, samples, seed)
    atomic_write_text(folder / MARKER, json.dumps(recipe) + "\n")
    return folder


def parquet_experiment(csv_folder: Path, target: Path) -> Path:
    """Copy an experiment with its CSV logs converted to Parquet and experiment.toml pointing at them.

    Parameters
    ----------
    csv_folder : Path
        An experiment whose logs are ``*.csv``.
    target : Path
        The new experiment folder (replaced if it exists).

    Returns
    -------
    Path
        ``target``.
    """
    _fresh(target)
    target.mkdir(parents=True)
    config = (csv_folder / CONFIG_FILE).read_text(encoding="utf-8")
    for log in sorted(set(re.findall(r'^file\s*=\s*"([^"]+\.csv)"', config, re.M))):
        frame = pd.read_csv(csv_folder / log)
        parquet = Path(log).with_suffix(".parquet").as_posix()
        with atomic_path(target / parquet) as tmp:
            frame.to_parquet(tmp, index=False, compression="zstd")
        config = re.sub(rf'^(file\s*=\s*"){re.escape(log)}"', rf'\g<1>{parquet}"', config, flags=re.M)
    config = re.sub(r'^id = "[^"]*"', f'id = "{target.name}"', config, flags=re.M)
    atomic_write_text(target / CONFIG_FILE, config)
    if (csv_folder / TRUTH_FILE).is_file():
        shutil.copyfile(csv_folder / TRUTH_FILE, target / TRUTH_FILE)
    return target


def experiment(samples: int, fmt: str, root: Path = DATA_ROOT) -> Path:
    """The cached benchmark experiment of ``samples`` samples in format ``fmt`` ("csv" or "parquet").

    Above REPEAT_SAMPLES only Parquet, assembled by repetition (see the module docstring).
    """
    if samples > REPEAT_SAMPLES:
        if fmt != "parquet":
            raise ValueError(f"above {size_label(REPEAT_SAMPLES)} samples only Parquet experiments are assembled, not {fmt!r}")
        return _repeated(samples, root)
    csv_folder = csv_experiment(samples, root)
    if fmt == "csv":
        return csv_folder
    if fmt != "parquet":
        raise ValueError(f"unknown format {fmt!r} (csv or parquet)")
    folder = root / f"sim-{size_label(samples)}-parquet"
    recipe = _recipe(samples, SEED, "parquet")
    if not _cached(folder, recipe):
        parquet_experiment(csv_folder, folder)
        atomic_write_text(folder / MARKER, json.dumps(recipe) + "\n")
    return folder


def _batch_member(folder: Path, seed: int, duration_s: float) -> None:
    simulate_experiment(folder, seed=seed, duration_s=duration_s, rate_hz=RATE_HZ)


def batch_experiments(count: int, duration_s: float, root: Path = DATA_ROOT, jobs: int = 2) -> Path:
    """A raw root of ``count`` simulated experiments of ``duration_s`` at RATE_HZ (cached); returns it."""
    raw_root = root / f"batch-{count}x{duration_s:g}s"
    recipe = {"version": RECIPE_VERSION, "count": count, "duration_s": duration_s, "rate_hz": RATE_HZ, "seed": SEED}
    if _cached(raw_root, recipe):
        return raw_root
    _fresh(raw_root)
    folders = [raw_root / f"exp-{i:03d}" for i in range(count)]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(_batch_member, folders, [SEED + i for i in range(count)], [duration_s] * count))
    atomic_write_text(raw_root / MARKER, json.dumps(recipe) + "\n")
    return raw_root
