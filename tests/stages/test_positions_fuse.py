"""Stages positions and fuse on small experiments with closed-form answers."""

import math

import numpy as np
import pandas as pd
import pytest
from plpipe.errors import NumericalError
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext
from plpipe.io.parquet import column_units, read_table
from plpipe.stages import fuse, ingest, positions

from tests.helpers.builders import base_config, write_experiment

R = 2 * math.pi / (1000 * 4 * 10)  # [rad]
POS_TOL = 1e-12  # [m]
COV_TOL = 1e-24  # [m^2]


def context(folder, tmp_path):
    return StageContext(load_config(folder), RunOptions(processed_root=tmp_path / "processed"))


def zero_counts(n=4):
    return {
        "enc.csv": pd.DataFrame({"t": np.arange(n) * 0.1, **{c: np.zeros(n, int) for c in ("m1", "m2", "p1", "p2")}}),
        "laser.csv": pd.DataFrame({"t": [0.0, 1.0], "L1": [0.0, 0.0], "L2": [0.0, 0.0]}),
    }


def run_stages(ctx, *stages):
    for stage in stages:
        stage.run(ctx)


def test_two_link_arm_at_0_and_90_deg(tmp_path):
    config = base_config()
    config["system"][0]["home_rad"] = [0.0, math.pi / 2]
    config["system"][1]["home_rad"] = [math.pi / 2, -math.pi / 2]
    config["system"][1]["base_m"] = [0.1, -0.4]
    ctx = context(write_experiment(tmp_path / "exp", config, logs=zero_counts()), tmp_path)
    run_stages(ctx, ingest, positions, fuse)
    frame = read_table(ctx.processed / "positions.parquet")
    # manipulator: (0.4, 0) + (0, 0.3); J = [[-0.3, -0.3], [0.4, 0]]
    np.testing.assert_allclose(frame["manipulator_x"], 0.4, atol=POS_TOL)
    np.testing.assert_allclose(frame["manipulator_y"], 0.3, atol=POS_TOL)
    np.testing.assert_allclose(frame["manipulator_phi"], math.pi / 2, atol=1e-15)
    np.testing.assert_allclose(frame["manipulator_sxx"], R**2 * 0.18, rtol=1e-12, atol=COV_TOL)
    np.testing.assert_allclose(frame["manipulator_sxy"], R**2 * -0.12, rtol=1e-12, atol=COV_TOL)
    np.testing.assert_allclose(frame["manipulator_syy"], R**2 * 0.16, rtol=1e-12, atol=COV_TOL)
    # pl1: base (0.1, -0.4), up 0.4 then right 0.3: (0.4, 0.0); J = [[-0.4, 0], [0.3, 0.3]]
    np.testing.assert_allclose(frame["pl1_x"], 0.4, atol=POS_TOL)
    np.testing.assert_allclose(frame["pl1_y"], 0.0, atol=POS_TOL)
    np.testing.assert_allclose(frame["pl1_sxx"], R**2 * 0.16, rtol=1e-12)
    np.testing.assert_allclose(frame["pl1_syy"], R**2 * 0.18, rtol=1e-12)
    assert column_units(ctx.processed / "positions.parquet")["pl1_sxy"] == "m^2"
    fused = read_table(ctx.processed / "fused.parquet")
    # independent MLE: information-weighted mean with n = 0.5 and 1
    s0 = R**2 * np.array([[0.18, -0.12], [-0.12, 0.16]])
    s1 = R**2 * np.array([[0.16, -0.12], [-0.12, 0.18]])
    info = 0.5 * np.linalg.inv(s0) + np.linalg.inv(s1)
    sigma = np.linalg.inv(info)
    xbar = sigma @ (0.5 * np.linalg.inv(s0) @ [0.4, 0.3] + np.linalg.inv(s1) @ [0.4, 0.0])
    np.testing.assert_allclose(fused[["mle_x", "mle_y"]].to_numpy()[0], xbar, atol=POS_TOL)
    np.testing.assert_allclose(fused[["mle_sxx", "mle_sxy", "mle_syy"]].to_numpy()[0], sigma[[0, 0, 1], [0, 1, 1]], rtol=1e-10)


def test_singular_posture_names_system_and_sample(tmp_path):
    config = base_config()
    config["system"][1]["home_rad"] = [0.3, 0.0]  # pl1 stretched out: rank-one Jacobian
    config["system"][0]["home_rad"] = [0.3, 1.0]
    ctx = context(write_experiment(tmp_path / "exp", config, logs=zero_counts()), tmp_path)
    run_stages(ctx, ingest, positions)
    with pytest.raises(NumericalError) as info:
        fuse.run(ctx)
    assert info.value.where == "system pl1" and "sample 0, t = 0 s" in info.value.message
    assert not (ctx.processed / "fused.parquet").exists()


def test_chunked_streaming_equals_whole(tmp_path, monkeypatch):
    from plpipe.io import columns as tables

    folder = write_experiment(tmp_path / "exp", samples=101)
    whole = context(folder, tmp_path / "a")
    run_stages(whole, ingest, positions, fuse)
    monkeypatch.setattr(tables, "CHUNK_ROWS", 7)
    monkeypatch.setattr(positions, "CHUNK_ROWS", 7)
    monkeypatch.setattr(fuse, "CHUNK_ROWS", 7)
    chunked = context(folder, tmp_path / "b")
    run_stages(chunked, ingest, positions, fuse)
    for name in ("positions.parquet", "fused.parquet"):
        pd.testing.assert_frame_equal(read_table(whole.processed / name), read_table(chunked.processed / name))
