"""Ingest semantics to sub-nanometre precision, and every kind of bad log."""

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.signals import unwrap_counts
from plpipe.errors import InputError
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext
from plpipe.io.parquet import column_units, read_metadata, read_table
from plpipe.stages import ingest

from tests.helpers.builders import base_config, write_experiment

R = 2 * math.pi / (1000 * 4 * 10)  # resolution of the builder's encoders [rad]
ANGLE_TOL = 1e-12  # [rad]
Y_TOL = 1e-12  # [m]


def run_ingest(folder, tmp_path):
    ctx = StageContext(load_config(folder), RunOptions(processed_root=tmp_path / "processed"))
    return read_table(ingest.run(ctx)), ctx


def test_angles_and_laser_exact(tmp_path):
    frame, ctx = run_ingest(write_experiment(tmp_path / "exp"), tmp_path)
    i = np.arange(50)
    assert list(frame.columns) == ["t", "manipulator_theta1", "manipulator_theta2", "pl1_theta1", "pl1_theta2", "yr_lo", "yr_hi"]
    np.testing.assert_allclose(frame["manipulator_theta1"], 0.5 + i * R, rtol=0, atol=ANGLE_TOL)
    np.testing.assert_allclose(frame["manipulator_theta2"], -1.0 - 2 * i * R, rtol=0, atol=ANGLE_TOL)
    np.testing.assert_allclose(frame["pl1_theta1"], 0.5 + 3 * i * R, rtol=0, atol=ANGLE_TOL)
    np.testing.assert_allclose(frame["pl1_theta2"], -1.0 + 7 * R, rtol=0, atol=ANGLE_TOL)
    # sensors: y = 0.1 + 1 mm and y = 0.1 - 2 mm
    np.testing.assert_allclose(frame["yr_lo"], 0.098, rtol=0, atol=Y_TOL)
    np.testing.assert_allclose(frame["yr_hi"], 0.101, rtol=0, atol=Y_TOL)


def test_metadata_units_and_provenance(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    _, ctx = run_ingest(folder, tmp_path)
    path = ctx.processed / "ingest.parquet"
    units = column_units(path)
    assert units["t"] == "s" and units["pl1_theta2"] == "rad" and units["yr_hi"] == "m"
    meta = read_metadata(path)
    prov = meta["provenance"]
    assert prov["config_hash"] == ctx.config.config_hash
    assert [f["path"] for f in prov["inputs"]] == ["experiment.toml", "enc.csv", "laser.csv"]
    import hashlib

    assert prov["inputs"][1]["sha256"] == hashlib.sha256((folder / "enc.csv").read_bytes()).hexdigest()
    assert meta["samples"] == 50


def two_clock_experiment(folder, pl_t, pl_counts, laser_t):
    config = base_config()
    config["system"][1]["file"] = "pl.csv"
    n = 11
    logs = {
        "enc.csv": pd.DataFrame({"t": np.linspace(0, 1, n), "m1": np.arange(n), "m2": np.zeros(n, int)}),
        "pl.csv": pd.DataFrame({"t": pl_t, "p1": pl_counts, "p2": np.zeros(len(pl_t), int)}),
        "laser.csv": pd.DataFrame({"t": laser_t, "L1": 10 * np.asarray(laser_t), "L2": np.zeros(len(laser_t))}),
    }
    return write_experiment(folder, config, logs=logs)


def test_other_clock_interpolated_and_outside_dropped(tmp_path):
    # PL logged from 0.15 s to 0.95 s at its own rate: counts = 1000 t
    pl_t = np.linspace(0.15, 0.95, 17)
    folder = two_clock_experiment(tmp_path / "exp", pl_t, np.round(1000 * pl_t).astype(int), [0.0, 0.5])
    frame, _ = run_ingest(folder, tmp_path)
    np.testing.assert_allclose(frame["t"], [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9], atol=1e-15)
    np.testing.assert_allclose(frame["pl1_theta1"], 0.5 + 1000 * frame["t"] * R, rtol=0, atol=ANGLE_TOL)
    # laser interpolated (L1 = 10 t mm) inside its span, NaN after 0.5 s but rows kept
    inside = frame["t"] <= 0.5
    np.testing.assert_allclose(frame.loc[inside, "yr_hi"], 0.1 + 10 * frame.loc[inside, "t"] * 1e-3, atol=Y_TOL)
    assert frame.loc[~inside, ["yr_lo", "yr_hi"]].isna().all().all()


def test_coverage_of_every_log_is_stored_in_the_metadata(tmp_path):
    # PL from 0.15 s to 0.95 s with a pause 0.45 -> 0.75 s; laser 0 .. 0.5 s; reference 0 .. 1 s every 0.1 s
    pl_t = np.concatenate([np.linspace(0.15, 0.45, 7), np.linspace(0.75, 0.95, 5)])
    folder = two_clock_experiment(tmp_path / "exp", pl_t, np.round(1000 * pl_t).astype(int), [0.0, 0.25, 0.5])
    _, ctx = run_ingest(folder, tmp_path)
    coverage = read_metadata(ctx.processed / "ingest.parquet")["coverage"]
    assert coverage["timeline_s"] == pytest.approx([0.2, 0.9], abs=1e-15)
    assert coverage["share_used"] == pytest.approx(0.7 / 1.0, rel=1e-12)  # of the reference's 1 s, the longest span
    encoders, pl, laser = coverage["logs"]
    assert [log["file"] for log in coverage["logs"]] == ["enc.csv", "pl.csv", "laser.csv"]
    assert (encoders["samples"], encoders["samples_dropped"], encoders["share_of_reference"], encoders["gap_count"]) == (11, 3, 1.0, 0)
    assert (pl["samples"], pl["samples_dropped"], pl["gap_count"]) == (12, 2, 1)  # 0.15 and 0.95 lie outside 0.2 .. 0.9
    assert pl["share_of_reference"] == pytest.approx(8 / 11) and pl["median_period_s"] == pytest.approx(0.05)
    assert pl["gaps"] == [{"t_s": pytest.approx(0.45), "length_s": pytest.approx(0.3)}]
    assert (laser["samples"], laser["samples_dropped"], laser["span_s"]) == (3, 1, 0.5)  # 0.0 is before the timeline
    assert laser["share_of_reference"] == pytest.approx(6 / 11)


def test_no_overlap_in_time(tmp_path):
    folder = two_clock_experiment(tmp_path / "exp", [5.0, 6.0], [0, 1], [0.0, 1.0])
    with pytest.raises(InputError, match="no overlap in time") as info:
        run_ingest(folder, tmp_path)
    assert info.value.file.endswith("pl.csv")


def test_counter_wrap_is_unwrapped(tmp_path):
    config = base_config()
    config["system"][1]["counter_bits"] = 8
    true = np.array([250, 254, 258, 262, -3, -300, -297])  # absolute counts
    logged = np.mod(true, 256)  # the low 8 bits
    # steps must stay within +-128 for the unwrap to be unique
    true = np.array([120, 126, 130, 140, 250, 300, 200])
    logged = np.mod(true, 256)
    n = true.size
    logs = {
        "enc.csv": pd.DataFrame({"t": np.arange(n) * 0.1, "m1": np.zeros(n, int), "m2": np.zeros(n, int), "p1": logged, "p2": np.zeros(n, int)}),
        "laser.csv": pd.DataFrame({"t": [0.0, 1.0], "L1": [0.0, 0.0], "L2": [0.0, 0.0]}),
    }
    frame, _ = run_ingest(write_experiment(tmp_path / "exp", config, logs=logs), tmp_path)
    np.testing.assert_allclose(frame["pl1_theta1"], 0.5 + true * R, rtol=0, atol=ANGLE_TOL)


def test_first_value_is_twos_complement():
    assert unwrap_counts(np.array([255, 254, 1]), 8).tolist() == [-1, -2, 1]
    assert unwrap_counts(np.array([127, 128]), 8).tolist() == [127, 128]


@settings(max_examples=60, deadline=None)
@given(bits=st.integers(4, 32), seed=st.integers(0, 2**31))
def test_unwrap_recovers_any_walk(bits, seed):
    rng = np.random.default_rng(seed)
    half = 2 ** (bits - 1)
    start = int(rng.integers(-half, half))
    steps = rng.integers(-half, half, size=200)
    true = start + np.concatenate([[0], np.cumsum(steps)])
    logged = np.mod(true, 2**bits)
    np.testing.assert_array_equal(unwrap_counts(logged, bits), true)


def test_direction_and_parquet_logs(tmp_path):
    config = base_config()
    for system in config["system"]:
        system["file"] = "enc.parquet"
    config["system"][0]["direction"] = [-1, 1]
    config["laser"]["file"] = "laser.parquet"
    n = 5
    logs = {
        "enc.parquet": pd.DataFrame({"t": np.arange(n) * 0.1, "m1": np.arange(n), "m2": np.arange(n), "p1": np.arange(n), "p2": np.arange(n)}),
        "laser.parquet": pd.DataFrame({"t": np.arange(n) * 0.1, "L1": np.ones(n), "L2": np.ones(n)}),
    }
    frame, _ = run_ingest(write_experiment(tmp_path / "exp", config, logs=logs), tmp_path)
    np.testing.assert_allclose(frame["manipulator_theta1"], 0.5 - np.arange(n) * R, rtol=0, atol=ANGLE_TOL)


def write_bad(folder, enc_text):
    folder = write_experiment(folder)
    (folder / "enc.csv").write_text(enc_text)
    return folder


BAD_LOGS = [
    ("t,m1,m2,p1,p2\n0,1,2,3,4\n0.1,1,x,3,4\n", "enc.csv:line 3, column m2", "not a number: 'x'"),
    ("t,m1,m2,p1,p2\n0,1,2,3,4\n0.1,1,,3,4\n", "enc.csv:line 3, column m2", "missing value"),
    ("t,m1,m2,p1,p2\n0,1,2,3,4\n0,1,2,3,4\n", "enc.csv:line 3, column t", "not strictly increasing"),
    ("t,m1,m2,p1,p2\n0,1,2,3,4\n0.1,1.5,2,3,4\n", "enc.csv:line 3, column m1", "not an integer"),
    ("t,m1,p1,p2\n0,1,3,4\n", "enc.csv:m2", "column not found"),
    ("t,m1,m2,p1,p2\n", "enc.csv", "no data rows"),
    ("", "enc.csv", "empty"),
    ("t,m1,m2,p1,p2\n0,1,2,3,4\n0.1,1,2,3\n", "enc.csv:line 3, column p2", "missing value"),
    ("t,m1,m2,p1,p2\n0,1,2,3,4\n0.2,1,2,3,4,5\n", "enc.csv", "cannot read CSV"),
]


@pytest.mark.parametrize(("text", "where", "words"), BAD_LOGS, ids=[b[2] for b in BAD_LOGS])
def test_bad_logs_name_file_and_place(tmp_path, text, where, words):
    folder = write_bad(tmp_path / "exp", text)
    with pytest.raises(InputError) as info:
        run_ingest(folder, tmp_path)
    message = str(info.value)
    assert where in message and words in message and "\n" not in message


def test_missing_and_corrupt_files(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    (folder / "laser.csv").unlink()
    with pytest.raises(InputError, match="laser.csv: file not found"):
        run_ingest(folder, tmp_path)
    config = base_config()
    config["laser"]["file"] = "laser.parquet"
    folder = write_experiment(tmp_path / "exp2", config)
    (folder / "laser.parquet").write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(InputError, match="laser.parquet: cannot read Parquet"):
        run_ingest(folder, tmp_path)
    config["laser"]["file"] = "laser.xlsx"
    folder = write_experiment(tmp_path / "exp3", config)
    (folder / "laser.xlsx").write_bytes(b"x")
    with pytest.raises(InputError, match="unknown log format"):
        run_ingest(folder, tmp_path)


@settings(max_examples=40, deadline=None)
@given(row=st.integers(0, 9), column=st.sampled_from(["t", "m1", "m2", "p1", "p2"]), junk=st.sampled_from(["", "abc", "1e", "--", "nan", "inf"]))
def test_any_bad_cell_is_named(tmp_path_factory, row, column, junk):
    folder = write_experiment(tmp_path_factory.mktemp("exp"), samples=10)
    frame = pd.read_csv(folder / "enc.csv", dtype=str)
    frame.loc[row, column] = junk
    frame.to_csv(folder / "enc.csv", index=False)
    with pytest.raises(InputError) as info:
        run_ingest(folder, tmp_path_factory.mktemp("out"))
    assert f"enc.csv:line {row + 2}, column {column}" in str(info.value)
