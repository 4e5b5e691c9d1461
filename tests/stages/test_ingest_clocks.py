"""Logs on other clocks and in other time units (``time_offset_s``, ``time_unit``), and the warnings ingest stores."""

import copy

import numpy as np
import pandas as pd
import pytest
from plpipe.errors import ConfigError, InputError
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext
from plpipe.io.parquet import read_metadata, read_table
from plpipe.runner.pipeline import run_experiment
from plpipe.stages import ingest

from tests.helpers.builders import base_config, write_experiment

N = 60  # reference samples
PL_OFFSET_S = 3.25  # [s] the PL logger's clock runs this far behind the reference
LASER_OFFSET_S = -1.5  # [s] and the laser's this far ahead
TOL_ANGLE = 1e-12  # [rad] interpolation at times that differ by an ulp
TOL_Y = 1e-15  # [m]


def three_log_config():
    """The manipulator in enc.csv (the reference clock), pl1 in pl.csv, the laser in laser.csv."""
    config = base_config()
    config["system"][1]["file"] = "pl.csv"
    return config


def aligned_logs():
    """Every log in seconds on the reference clock; the PL and laser sampled between the reference samples."""
    i = np.arange(N)
    t = i / 100  # [s], each the double nearest to i/100
    pl_t = (np.arange(N - 1) + 0.5) / 100
    laser_t = (np.arange(N // 2) * 2 + 0.3) / 100
    return {
        "enc.csv": pd.DataFrame({"t": t, "m1": i, "m2": -2 * i}),
        "pl.csv": pd.DataFrame({"t": pl_t, "p1": 3 * np.arange(N - 1), "p2": (np.arange(N - 1) % 5) * 11}),
        "laser.csv": pd.DataFrame({"t": laser_t, "L1": np.linspace(1.0, 1.5, N // 2), "L2": np.linspace(2.0, 2.2, N // 2)}),
    }


def shifted_logs():
    """The same samples as the loggers wrote them: reference in ns, PL in ms behind by 3.25 s, laser in us ahead by 1.5 s."""
    logs = copy.deepcopy(aligned_logs())
    logs["enc.csv"]["t"] = np.arange(N) * 10_000_000  # [ns], whole numbers
    logs["pl.csv"]["t"] = (np.arange(N - 1) + 0.5) * 10 - PL_OFFSET_S * 1e3  # [ms]
    logs["laser.csv"]["t"] = (np.arange(N // 2) * 2 + 0.3) * 1e4 - LASER_OFFSET_S * 1e6  # [us]
    return logs


def shifted_config():
    config = three_log_config()
    config["system"][0]["time_unit"] = "ns"
    config["system"][1].update(time_unit="ms", time_offset_s=PL_OFFSET_S)
    config["laser"].update(time_unit="us", time_offset_s=LASER_OFFSET_S)
    return config


def ingest_table(folder, root):
    ctx = StageContext(load_config(folder), RunOptions(processed_root=root))
    return read_table(ingest.run(ctx))


def test_shifted_logs_in_other_units_give_the_aligned_table(tmp_path):
    aligned = ingest_table(write_experiment(tmp_path / "aligned", three_log_config(), logs=aligned_logs()), tmp_path / "a")
    shifted = ingest_table(write_experiment(tmp_path / "shifted", shifted_config(), logs=shifted_logs()), tmp_path / "b")
    assert list(shifted.columns) == list(aligned.columns) and len(shifted) == len(aligned) == N - 2  # inside the PL's span
    np.testing.assert_array_equal(shifted["t"], aligned["t"])  # ns / 1e9 rounds once, as parsing the decimal seconds
    for column in ("manipulator_theta1", "manipulator_theta2"):
        np.testing.assert_array_equal(shifted[column], aligned[column])
    for column in ("pl1_theta1", "pl1_theta2"):
        np.testing.assert_allclose(shifted[column], aligned[column], rtol=0, atol=TOL_ANGLE)
    for column in ("yr_lo", "yr_hi"):
        np.testing.assert_array_equal(np.isnan(shifted[column]), np.isnan(aligned[column]))
        np.testing.assert_allclose(shifted[column], aligned[column], rtol=0, atol=TOL_Y)
    assert np.isfinite(aligned["yr_lo"]).sum() > N // 2  # the laser interval is compared where it exists


def test_the_pl_sits_between_reference_samples(tmp_path):
    """The hand-aligned PL counts are interpolated halfway: theta1 = home + 3 (i - 0.5) r at reference sample i."""
    frame = ingest_table(write_experiment(tmp_path / "shifted", shifted_config(), logs=shifted_logs()), tmp_path / "b")
    r = 2 * np.pi / (1000 * 4 * 10)
    i = np.round(frame["t"].to_numpy() * 100)
    np.testing.assert_allclose(frame["pl1_theta1"], 0.5 + 3 * (i - 0.5) * r, rtol=0, atol=TOL_ANGLE)


@pytest.mark.parametrize(
    ("change", "words"),
    [({"time_offset_s": 0.0}, "no overlap in time"), ({"time_unit": "s"}, "no overlap in time")],
    ids=["offset forgotten", "unit forgotten"],
)
def test_without_the_clock_settings_the_logs_do_not_line_up(tmp_path, change, words):
    config = shifted_config()
    config["system"][1].update(change)
    with pytest.raises(InputError, match=words):
        ingest_table(write_experiment(tmp_path / "exp", config, logs=shifted_logs()), tmp_path / "p")


def test_time_settings_are_per_log(tmp_path):
    config = base_config()  # both systems read enc.csv's time column
    config["system"][1]["time_offset_s"] = 0.5
    with pytest.raises(ConfigError) as caught:
        load_config(write_experiment(tmp_path / "exp", config))
    assert caught.value.where == "system[1].time_offset_s" and "reads the same log's time column" in caught.value.message


@pytest.mark.parametrize(("key", "value", "where"), [("time_unit", "min", "system[0].time_unit"), ("time_offset_s", "1 s", "system[0].time_offset_s")])
def test_bad_clock_settings_name_the_key(tmp_path, key, value, where):
    config = base_config()
    config["system"][0][key] = value
    with pytest.raises(ConfigError) as caught:
        load_config(write_experiment(tmp_path / "exp", config))
    assert caught.value.where == where


def test_defaults_are_seconds_without_offset(tmp_path):
    config = load_config(write_experiment(tmp_path / "exp"))
    assert [(s.time_unit, s.time_offset_s) for s in config.systems] == [("s", 0.0), ("s", 0.0)]
    assert (config.laser.time_unit, config.laser.time_offset_s) == ("s", 0.0)


def test_partial_last_line_is_a_stored_warning_that_lasts(tmp_path):
    folder = write_experiment(tmp_path / "exp", three_log_config(), logs=aligned_logs())
    pl = folder / "pl.csv"
    pl.write_text(pl.read_text() + "0.595,177")  # the PL logger stopped while writing line N + 1
    options = RunOptions(processed_root=tmp_path / "p", reports_root=tmp_path / "r")
    expected = [f"{pl.resolve()}: line {N + 1} is incomplete (the log ends in the middle of a line, as when the logger is stopped while writing) and was dropped"]
    for run in range(2):  # the second run is cached: the stored warning stays
        result = run_experiment(folder, options, until="ingest")
        assert [stage.ran for stage in result.stages] == [run == 0]
        assert read_metadata(tmp_path / "p" / "exp" / ingest.OUTPUT)[ingest.WARNINGS_KEY] == expected


def test_clean_logs_store_no_warning(tmp_path):
    folder = write_experiment(tmp_path / "exp", three_log_config(), logs=aligned_logs())
    ctx = StageContext(load_config(folder), RunOptions(processed_root=tmp_path / "p"))
    assert read_metadata(ingest.run(ctx))[ingest.WARNINGS_KEY] == []
