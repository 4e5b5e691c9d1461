"""Ingest streams the logs (issue 16): tiny read blocks give the table and metadata of whole-log reading, bit for bit.

The experiment has three clocks that start and end at different times (the
PL log starts late, pauses and ends early; the laser starts early and ends
before the reference), an 8-bit PL counter that wraps many times, and in
CSV a cut-off last line. Every block size of the readers, of the coverage's
passes and of the written row groups is made small and coprime to the log
lengths, so every block boundary falls somewhere awkward.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext
from plpipe.io.parquet import read_metadata
from plpipe.stages import ingest

from tests.helpers.builders import base_config, write_experiment

N = 300  # reference samples
COUNTER_BITS = 8
METADATA_KEYS = ("samples", "warnings", "coverage")
SUBPROCESS_TIMEOUT_S = 120


def stream_logs(suffix: str, seed: int = 16) -> dict[str, pd.DataFrame]:
    """Reference at 100 Hz with jitter; PL at ~96 Hz from 0.31 s to 2.6 s with a 0.2 s pause; laser at 50 Hz from -0.2 s to 2.2 s."""
    rng = np.random.default_rng(seed)
    t = 0.01 * np.arange(N) + rng.uniform(0.0, 2e-3, N)
    pl_t = 0.31 + np.cumsum(rng.uniform(0.0098, 0.0111, 240))
    pl_t[120:] += 0.2  # a gap
    walk = np.cumsum(rng.integers(-90, 91, pl_t.size))  # steps below half the counter's range: unwrappable
    laser_t = -0.2 + 0.02 * np.arange(121) + rng.uniform(0.0, 1e-3, 121)
    return {
        f"enc.{suffix}": pd.DataFrame({"t": t, "m1": np.arange(N), "m2": -2 * np.arange(N) + rng.integers(-3, 4, N)}),
        f"pl.{suffix}": pd.DataFrame({"t": pl_t, "p1": np.mod(walk, 1 << COUNTER_BITS), "p2": np.mod(-3 * walk, 1 << COUNTER_BITS)}),
        f"laser.{suffix}": pd.DataFrame({"t": laser_t, "L1": rng.uniform(0.5, 1.0, laser_t.size), "L2": rng.uniform(1.5, 2.0, laser_t.size)}),
    }


def stream_experiment(folder: Path, suffix: str) -> Path:
    config = base_config()
    for system in config["system"]:
        system["file"] = f"enc.{suffix}"
    config["system"][1].update(file=f"pl.{suffix}", counter_bits=COUNTER_BITS)
    config["laser"]["file"] = f"laser.{suffix}"
    folder = write_experiment(folder, config, logs=stream_logs(suffix))
    if suffix == "csv":
        with (folder / "pl.csv").open("a") as handle:
            handle.write("2.9,17")  # the logger stopped mid-line: dropped with a warning
    return folder


def small_blocks(monkeypatch, rows: int, csv_bytes: int) -> None:
    """Every block of the stream small: reads, spill read-back, median selection, row groups."""
    monkeypatch.setattr("plpipe.io.logs.LOG_BLOCK_ROWS", rows)
    monkeypatch.setattr("plpipe.io.logs.CSV_BLOCK_BYTES", csv_bytes)
    monkeypatch.setattr("plpipe.io.spill.SPILL_BLOCK_VALUES", rows)
    monkeypatch.setattr("plpipe.core.coverage.SELECT_BUFFER", rows)
    monkeypatch.setattr(ingest, "CHUNK_ROWS", 2 * rows + 1)


def ingest_run(folder: Path, processed: Path) -> tuple[pd.DataFrame, dict]:
    ctx = StageContext(load_config(folder), RunOptions(processed_root=processed))
    path = ingest.run(ctx)
    return pq.read_table(path).to_pandas(), read_metadata(path)


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
@pytest.mark.parametrize(("rows", "csv_bytes"), [(1, 1), (7, 97), (37, 611)], ids=["one row", "7 rows / 97 bytes", "37 rows / 611 bytes"])
def test_streamed_ingest_is_the_whole_log_ingest_bit_for_bit(tmp_path, monkeypatch, suffix, rows, csv_bytes):
    folder = stream_experiment(tmp_path / "exp", suffix)
    whole, whole_meta = ingest_run(folder, tmp_path / "whole")  # every log one block (they are far below the defaults)
    small_blocks(monkeypatch, rows, csv_bytes)
    streamed, streamed_meta = ingest_run(folder, tmp_path / "streamed")
    pd.testing.assert_frame_equal(streamed, whole, check_exact=True)
    for key in METADATA_KEYS:
        assert streamed_meta[key] == whole_meta[key], key
    coverage = {log["file"]: log for log in whole_meta["coverage"]["logs"]}
    assert 0 < whole_meta["samples"] < N and coverage[f"pl.{suffix}"]["gap_count"] == 1  # the cuts and the pause are there
    assert np.isnan(whole["yr_lo"].to_numpy()[-1]) and not np.isnan(whole["yr_lo"].to_numpy()[0])  # the laser ends before the timeline
    assert len(whole_meta["warnings"]) == (suffix == "csv")
    assert pq.read_metadata(tmp_path / "streamed" / "exp" / ingest.OUTPUT).num_row_groups == -(-len(whole) // (2 * rows + 1))


def test_wrapped_counter_is_unwrapped_across_blocks(tmp_path, monkeypatch):
    # the PL's counts, interpolated at its own sample times, are the unwrapped walk
    folder = stream_experiment(tmp_path / "exp", "parquet")
    small_blocks(monkeypatch, 7, 97)
    table, _ = ingest_run(folder, tmp_path / "p")
    pl = stream_logs("parquet")["pl.parquet"]
    logged = pl["p1"].to_numpy()
    half = 1 << (COUNTER_BITS - 1)
    absolute = np.cumsum(np.mod(np.diff(logged, prepend=0) + half, 2 * half) - half)  # the first value in two's complement, then each step
    r = 2 * np.pi / (1000 * 4 * 10)
    expected = 0.5 + np.interp(table["t"], pl["t"], absolute) * r
    np.testing.assert_allclose(table["pl1_theta1"], expected, rtol=0, atol=1e-12)
    assert np.ptp(absolute) > 1 << COUNTER_BITS  # the counter wrapped: the walk spans more than its range


def good_then_bad(tmp_path: Path, edit) -> tuple[Path, Path, dict[str, bytes]]:
    """A good ingest of the CSV experiment, then ``edit`` applied to its logs; the folder, the processed root and its files' bytes."""
    folder = stream_experiment(tmp_path / "raw" / "exp", "csv")
    processed = tmp_path / "processed"
    result = CliRunner().invoke(main, ["ingest", str(folder), "--processed", str(processed)])
    assert result.exit_code == 0, result.output
    edit(folder)
    return folder, processed, files(processed)


def files(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` (hidden ones too) with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def last_pl_line_not_an_integer(folder: Path) -> None:
    lines = (folder / "pl.csv").read_text().splitlines()
    t, _, p2 = lines[-2].split(",")  # the last complete line (the last is the cut-off one)
    lines[-2] = f"{t},1.5,{p2}"
    (folder / "pl.csv").write_text("\n".join(lines))  # still ends in the cut-off line


def last_laser_time_repeated(folder: Path) -> None:
    frame = pd.read_csv(folder / "laser.csv")
    frame.loc[len(frame) - 1, "t"] = frame["t"].iloc[-2]
    frame.to_csv(folder / "laser.csv", index=False)


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (last_pl_line_not_an_integer, "pl.csv:line 241, column p1: encoder count is not an integer (1.5)"),
        (last_laser_time_repeated, "laser.csv:line 122, column t: time is not strictly increasing"),
    ],
    ids=["count in the PL log's last block", "time in the laser log's last block"],
)
def test_error_in_the_last_block_leaves_the_old_output(tmp_path, monkeypatch, edit, expected):
    folder, processed, before = good_then_bad(tmp_path, edit)
    whole = CliRunner().invoke(main, ["ingest", str(folder), "--processed", str(tmp_path / "whole"), "--force"])
    small_blocks(monkeypatch, 7, 97)
    handed = []  # row groups given to the writer before the error
    chunks = ingest._chunks
    monkeypatch.setattr(ingest, "_chunks", lambda blocks, rows: (handed.append(len(chunk["t"])) or chunk for chunk in chunks(blocks, rows)))
    streamed = CliRunner().invoke(main, ["ingest", str(folder), "--processed", str(processed), "--force"])
    assert len(handed) > 1  # the error came after writing had started
    assert (streamed.exit_code, whole.exit_code) == (2, 2)
    assert streamed.stderr == whole.stderr and len(streamed.stderr.splitlines()) == 1
    assert streamed.stderr.startswith("error: ") and expected in streamed.stderr
    assert files(processed) == before  # the old ingest.parquet untouched, no temporary left beside it
    assert not (tmp_path / "whole" / "exp" / ingest.OUTPUT).exists()


def test_error_in_the_last_block_is_the_same_line_through_a_subprocess(tmp_path):
    # the real command, block sizes at their defaults: exit 2, one line, no file written
    folder, processed, before = good_then_bad(tmp_path, last_pl_line_not_an_integer)
    command = [str(Path(sys.executable).parent / "plpipe"), "ingest", str(folder), "--processed", str(processed), "--force"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "pl.csv:line 241, column p1" in done.stderr
    assert files(processed) == before
