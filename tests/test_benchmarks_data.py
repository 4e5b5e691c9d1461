"""The opt-in 100M input (benchmarks.data): a Parquet experiment repeated, streamed, cached; tried on tiny pieces."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from plpipe.simulate.writer import CONFIG_FILE, TRUTH_FILE

from benchmarks import data
from tests.helpers.bench import TINY_DURATION_S, processed_run, tiny_parquet_experiment

TIMES = 3
ROW_GROUP_ROWS = 700  # [rows] small, so that every log spans several row groups
SEAM_SAMPLES = 5  # reference samples after a seam whose PL values interpolate across it


@pytest.fixture(scope="module")
def repeated(tmp_path_factory):
    """A tiny Parquet experiment and its repetition TIMES times, in row groups of ROW_GROUP_ROWS."""
    root = tmp_path_factory.mktemp("repeat")
    source = tiny_parquet_experiment(root)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(data, "ROW_GROUP_ROWS", ROW_GROUP_ROWS)
        target = data.repeated_experiment(source, root / "tiny-x3", TIMES, TINY_DURATION_S)
    return source, target


def expected_repetition(path, times, shift_s):
    """The log repeated the plain way: whole frames, shifted, rows not later than the previous piece's last dropped."""
    frame = pd.read_parquet(path)
    pieces, last = [], -np.inf
    for k in range(times):
        piece = frame.assign(t=frame["t"] + k * shift_s)
        pieces.append(piece[piece["t"] > last])
        last = piece["t"].iloc[-1]
    return pd.concat(pieces, ignore_index=True)


@pytest.mark.parametrize("log", ["encoders.parquet", "pl.parquet", "laser.parquet", TRUTH_FILE])
def test_each_log_is_its_shifted_repetitions_without_overlap(repeated, log):
    source, target = repeated
    result = pd.read_parquet(target / log)
    pd.testing.assert_frame_equal(result, expected_repetition(source / log, TIMES, TINY_DURATION_S), check_exact=True)
    assert np.all(np.diff(result["t"].to_numpy()) > 0)
    handle = pq.ParquetFile(target / log)
    sizes = [handle.metadata.row_group(i).num_rows for i in range(handle.metadata.num_row_groups)]
    assert max(sizes) <= ROW_GROUP_ROWS and len(sizes) >= TIMES
    assert handle.schema_arrow.equals(pq.ParquetFile(source / log).schema_arrow, check_metadata=True)


def test_a_seam_drops_only_the_rows_of_a_clock_started_early(repeated):
    source, target = repeated
    reference = pq.read_table(source / "encoders.parquet").num_rows
    assert pq.read_table(target / "encoders.parquet").num_rows == TIMES * reference  # one reference row per 1/rate
    pl_rows = pq.read_table(source / "pl.parquet").num_rows
    assert TIMES * pl_rows - 40 < pq.read_table(target / "pl.parquet").num_rows < TIMES * pl_rows  # a few rows per seam


def test_config_is_renamed_with_the_window_over_every_repetition(repeated):
    source, target = repeated
    text = (target / CONFIG_FILE).read_text(encoding="utf-8")
    start = float(re.search(r"^t_start = ([0-9.e+-]+)", text, re.M).group(1))
    assert re.search(r"^t_end = ([0-9.e+-]+)", text, re.M).group(1) == repr(round(start + TIMES * TINY_DURATION_S, 6))
    assert 'id = "tiny-x3"' in text and f"from {TIMES} repetitions of tiny of 2 s" in text
    assert text.replace('"tiny-x3"', '"tiny"').count("\n") == (source / CONFIG_FILE).read_text(encoding="utf-8").count("\n")


def test_every_repetition_ingests_to_the_same_angles(repeated, tmp_path):
    # the PL counters hold 16 bits: a wrong unwrap across a seam would shift the later repetitions by 2 pi 65536 / 1.2e6 rad
    source, target = repeated
    once, _ = processed_run(source, tmp_path / "once", until="ingest")
    thrice, _ = processed_run(target, tmp_path / "thrice", until="ingest")
    first, all_of_them = pd.read_parquet(once / "ingest.parquet"), pd.read_parquet(thrice / "ingest.parquet")
    samples = len(first)
    assert len(all_of_them) == TIMES * samples
    angles = [c for c in first.columns if "_theta" in c]
    for k in range(TIMES):
        piece = all_of_them.iloc[k * samples : (k + 1) * samples].reset_index(drop=True)
        np.testing.assert_allclose(piece["t"], first["t"] + k * TINY_DURATION_S, rtol=0, atol=1e-9)
        kept = slice(SEAM_SAMPLES, None)
        np.testing.assert_allclose(piece[angles].iloc[kept], first[angles].iloc[kept], rtol=0, atol=1e-12)


def test_repeat_refuses_csv_logs(tmp_path):
    source = tiny_parquet_experiment(tmp_path)
    with pytest.raises(ValueError, match="only Parquet"):
        data.repeated_experiment(source.with_name("tiny-csv"), tmp_path / "bad", 2, TINY_DURATION_S)


def test_large_sizes_are_assembled_once_and_cached(tmp_path, monkeypatch):
    monkeypatch.setattr(data, "REPEAT_SAMPLES", 2000)  # pieces of 2 s at 1 kHz stand in for the 10M experiment
    assert not data.is_assembled(6000, "parquet", root=tmp_path)
    folder = data.experiment(6000, "parquet", root=tmp_path)
    assert data.is_assembled(6000, "parquet", root=tmp_path)
    assert folder.name == "sim-6k-parquet"
    assert pq.read_table(folder / "encoders.parquet").num_rows == 6000
    marker = json.loads((folder / data.MARKER).read_text())
    assert marker["samples"] == 6000 and marker["repeats"] == json.loads((tmp_path / "sim-2k-parquet" / data.MARKER).read_text())
    written = (folder / "pl.parquet").stat().st_mtime_ns
    assert data.experiment(6000, "parquet", root=tmp_path) == folder
    assert (folder / "pl.parquet").stat().st_mtime_ns == written  # reused, not rebuilt
    with pytest.raises(ValueError, match="only Parquet"):
        data.experiment(6000, "csv", root=tmp_path)
    with pytest.raises(ValueError, match="multiple"):
        data.experiment(5000, "parquet", root=tmp_path)
