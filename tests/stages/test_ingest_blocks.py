"""Ingest block by block (issue 7): the table is the same whatever the block size, and equals the closed form."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from plpipe.errors import InputError
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext
from plpipe.io.parquet import read_metadata, read_table
from plpipe.stages import ingest

from tests.helpers.builders import base_config, write_experiment

R = 2 * math.pi / (1000 * 4 * 10)  # resolution of the builder's encoders [rad]
ANGLE_TOL = 1e-12  # [rad]
Y_TOL = 1e-12  # [m]
SAMPLES = 23  # reference samples (t = 0.1 i s)
PL_T = 0.25 + 0.07 * np.arange(40)  # pl1's own clock [s]


def experiment(folder):
    """Reference at t = 0.1 i; pl1 on its own clock from t = 0.25 (a counter ramp of 10 counts/s, 8-bit wrap); laser on a third clock."""
    config = base_config()
    config["system"][1]["file"] = "pl.csv"
    config["system"][1]["counter_bits"] = 8
    i = np.arange(SAMPLES)
    pl_t = PL_T
    logs = {
        "enc.csv": pd.DataFrame({"t": 0.1 * i, "m1": i, "m2": -2 * i, "p1": 0 * i, "p2": 0 * i}),
        "pl.csv": pd.DataFrame({"t": pl_t, "p1": np.mod(np.round(100 * pl_t), 256).astype(int), "p2": np.full(40, 3)}),
        "laser.csv": pd.DataFrame({"t": 0.05 * np.arange(60), "L1": np.linspace(0.0, 1.0, 60), "L2": np.full(60, 2.0)}),
    }
    return write_experiment(folder, config, logs=logs)


def ingest_with_blocks(monkeypatch, tmp_path, rows):
    monkeypatch.setattr(ingest, "CHUNK_ROWS", rows)
    ctx = StageContext(load_config(experiment(tmp_path / "exp")), RunOptions(processed_root=tmp_path / f"processed-{rows}"))
    path = ingest.run(ctx)
    return read_table(path), path


@pytest.mark.parametrize("rows", [1, 4, 5, 1_000], ids=["one row", "four", "five", "one block"])
def test_blocks_give_the_closed_form(monkeypatch, tmp_path, rows):
    frame, path = ingest_with_blocks(monkeypatch, tmp_path, rows)
    reference_t = 0.1 * np.arange(SAMPLES)
    t = reference_t[(reference_t >= PL_T[0]) & (reference_t <= PL_T[-1])]  # inside pl1's span
    np.testing.assert_allclose(frame["t"], t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(frame["manipulator_theta1"], 0.5 + (t / 0.1) * R, rtol=0, atol=ANGLE_TOL)
    np.testing.assert_allclose(frame["pl1_theta1"], 0.5 + 100 * t * R, rtol=0, atol=1e3 * ANGLE_TOL)  # unwrapped ramp, interpolated
    np.testing.assert_allclose(frame["pl1_theta2"], -1.0 + 3 * R, rtol=0, atol=ANGLE_TOL)
    # laser: L1 ramps 0 -> 1 mm over 0 -> 2.95 s (y = 0.1 + L1), L2 = 2 mm (y = 0.1 - L2)
    np.testing.assert_allclose(frame["yr_hi"], 0.1 + 1e-3 * t / 2.95, rtol=0, atol=Y_TOL)
    np.testing.assert_allclose(frame["yr_lo"], 0.098, rtol=0, atol=Y_TOL)
    assert pq.read_metadata(path).num_row_groups == -(-t.size // rows)  # one row group per block
    assert read_metadata(path)["samples"] == t.size


def test_the_table_does_not_depend_on_the_block_size(monkeypatch, tmp_path):
    whole, _ = ingest_with_blocks(monkeypatch, tmp_path, 1_000)
    for rows in (1, 3, 7):
        blocked, _ = ingest_with_blocks(monkeypatch, tmp_path, rows)
        pd.testing.assert_frame_equal(blocked, whole, check_exact=True)


def test_input_errors_come_before_any_output(monkeypatch, tmp_path):
    folder = experiment(tmp_path / "exp")
    (folder / "laser.csv").write_text("t,L1,L2\n0.0,1.0,2.0\n0.0,1.0,2.0\n")  # time does not increase
    ctx = StageContext(load_config(folder), RunOptions(processed_root=tmp_path / "processed"))
    with pytest.raises(InputError, match="not strictly increasing"):
        ingest.run(ctx)
    assert not (ctx.processed / ingest.OUTPUT).exists()


@pytest.mark.parametrize("sizes", [(4, 4, 3), (4, 4, 4), (3, 5, 1, 2), (8, 3), (11,)])
def test_chunks_hold_the_same_rows_and_a_block_that_is_a_chunk_is_not_copied(sizes):
    """Chunks of 4 rows from blocks of any sizes; a block of exactly 4 rows is passed on as it is."""
    t = np.arange(float(sum(sizes)))
    edges = np.cumsum((0, *sizes))
    blocks = [{"t": t[a:b], "x": -t[a:b]} for a, b in zip(edges[:-1], edges[1:])]
    chunks = list(ingest._chunks(iter(blocks), 4))
    assert [len(c["t"]) for c in chunks] == [4] * (t.size // 4) + ([t.size % 4] if t.size % 4 else [])
    np.testing.assert_array_equal(np.concatenate([c["x"] for c in chunks]), -t)
    leading = next((i for i, size in enumerate(sizes) if size != 4), len(sizes))  # blocks that are chunks already
    assert all(np.shares_memory(chunks[i]["t"], blocks[i]["t"]) for i in range(leading))  # views, no copy
