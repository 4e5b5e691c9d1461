"""Stage bias on simulated logs: injected biases are removed, engines and modes agree."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from plpipe.core.rls_kernel import KERNEL_VARIABLE
from plpipe.core.rls_settings import RlsEngine, RlsKernel, RlsMode
from plpipe.io.experiment import RunOptions
from plpipe.io.parquet import read_table
from plpipe.runner.pipeline import run_experiment
from plpipe.simulate.model import MANIPULATOR, GravityDeflection
from plpipe.simulate.writer import simulate_experiment

from tests.helpers.rls_kernels import forced_kernel

MANIPULATOR_BIAS_RAD = (4e-4, -3e-4, 2e-4)  # a homing error of the manipulator's encoders [rad]


@pytest.fixture(scope="module")
def constant_bias_experiment(tmp_path_factory):
    """The paper's set-up with constant joint biases only: no deflection."""
    setup = {
        "reference": dataclasses.replace(MANIPULATOR, homing_bias_rad=MANIPULATOR_BIAS_RAD),
        "deflection": GravityDeflection(link_end_masses_kg=(0.0, 0.0, 0.0)),
    }
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=1, duration_s=8.0, rate_hz=200.0, **setup)


def run_bias(folder, root, **options):
    result = run_experiment(folder, RunOptions(processed_root=root / "p", reports_root=root / "r", **options), until="check")
    return result.context.processed


TRUTH_TOL_M = 10e-6  # corrected mean y against the true mean (the laser interval is 600 um wide) [m]


def test_constant_biases_are_removed_and_systems_agree(constant_bias_experiment, tmp_path):
    processed = run_bias(constant_bias_experiment, tmp_path)
    corrected = read_table(processed / "bias.parquet")
    positions = read_table(processed / "positions.parquet")
    late = slice(len(corrected) // 2, None)  # after the estimate has settled
    for system in ("pl1", "pl2"):
        for axis, cov in (("x", "sxx"), ("y", "syy")):
            # the two chains' resolutions along the axis (Fig. 6 projections), added [m]
            resolution = (np.sqrt(positions[f"manipulator_{cov}"]) + np.sqrt(positions[f"{system}_{cov}"]))[late].mean()
            before = (positions[f"{system}_{axis}"] - positions[f"manipulator_{axis}"])[late]
            after = (corrected[f"{system}_{axis}_corr"] - corrected[f"manipulator_{axis}_corr"])[late]
            assert before.abs().mean() > 2 * resolution  # the biases were visible
            assert np.sqrt((after**2).mean()) <= resolution  # and the corrected chains agree within resolution
    check = json.loads((processed / "check.json").read_text())
    assert check["passed"] is True


def test_corrected_positions_meet_the_truth(constant_bias_experiment, tmp_path):
    processed = run_bias(constant_bias_experiment, tmp_path)
    corrected = read_table(processed / "bias.parquet")
    positions = read_table(processed / "positions.parquet")
    truth = pq.read_table(constant_bias_experiment / "truth.parquet", columns=["y"]).column("y").to_numpy()
    late = slice(len(corrected) // 2, None)
    for name in ("manipulator", "pl1", "pl2", "mle"):
        assert abs((corrected[f"{name}_y_corr"] - truth)[late].mean()) < TRUTH_TOL_M
    before = abs((positions["manipulator_y"] - truth)[late].mean())
    assert before > 4 * TRUTH_TOL_M  # the injected biases moved the manipulator's y by more


def test_fast_engine_agrees_with_filterpy_through_the_stage(constant_bias_experiment, tmp_path):
    fast = read_table(run_bias(constant_bias_experiment, tmp_path / "fast", engine=RlsEngine.FAST) / "bias.parquet")
    slow = read_table(run_bias(constant_bias_experiment, tmp_path / "filterpy", engine=RlsEngine.FILTERPY) / "bias.parquet")
    columns = [c for c in fast.columns if "_bias" in c]
    np.testing.assert_allclose(fast[columns].to_numpy(), slow[columns].to_numpy(), rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast["mle_y_corr"], slow["mle_y_corr"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("forgetting_factor", [1.0, 0.9999])
def test_offline_mode_corrects_every_sample_with_the_final_estimate(constant_bias_experiment, tmp_path, forgetting_factor):
    online = read_table(run_bias(constant_bias_experiment, tmp_path / "on", mode=RlsMode.ONLINE, forgetting_factor=forgetting_factor) / "bias.parquet")
    offline = read_table(run_bias(constant_bias_experiment, tmp_path / "off", mode=RlsMode.OFFLINE, forgetting_factor=forgetting_factor) / "bias.parquet")
    columns = [c for c in online.columns if "_bias" in c]
    np.testing.assert_allclose(offline[columns].to_numpy(), np.tile(online[columns].to_numpy()[-1], (len(online), 1)), rtol=0, atol=1e-15)
    assert not np.allclose(online[columns].to_numpy()[0], online[columns].to_numpy()[-1])


def test_diagnostics_are_stored_in_the_metadata(constant_bias_experiment, tmp_path):
    processed = run_bias(constant_bias_experiment, tmp_path)
    meta = json.loads(pq.read_metadata(processed / "bias.parquet").metadata[b"plpipe"])
    diagnostics = meta["diagnostics"]
    assert diagnostics["samples"] == 1600 and len(diagnostics["labels"]) == 9
    assert diagnostics["labels"][0] == "manipulator_bias1"
    assert np.isfinite(diagnostics["condition_number"]) and diagnostics["windup"] is False
    assert meta["rls"]["lambda"] == 0.999999 and meta["rls"]["mode"] == "online"
    assert meta["provenance"]["config_hash"]


@pytest.mark.parametrize(("engine", "kernel"), [(RlsEngine.FAST, RlsKernel.COMPILED), (RlsEngine.FAST, RlsKernel.NUMPY), (RlsEngine.FILTERPY, None)])
def test_the_kernel_that_ran_is_recorded(constant_bias_experiment, tmp_path, engine, kernel):
    with forced_kernel(kernel or RlsKernel.NUMPY):  # the filterpy engine runs no kernel, whichever is chosen
        processed = run_bias(constant_bias_experiment, tmp_path, engine=engine)
    meta = json.loads(pq.read_metadata(processed / "bias.parquet").metadata[b"plpipe"])
    recorded = {"lambda": 0.999999, "mode": "online", "engine": str(engine), "kernel": kernel and str(kernel)}
    assert {key: meta["rls"][key] for key in recorded} == recorded
    assert json.loads((processed / "check.json").read_text())["rls"] == recorded


def test_the_numpy_kernel_through_the_command_line(constant_bias_experiment, tmp_path):
    # the fallback as a machine without the compiled kernel runs it: forced by the variable, in a real process
    compiled = read_table(run_bias(constant_bias_experiment, tmp_path / "compiled") / "bias.parquet")
    command = [sys.executable, "-m", "plpipe", "check", str(constant_bias_experiment), "--processed", str(tmp_path / "numpy")]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=120, env={**os.environ, KERNEL_VARIABLE: "numpy"})
    assert proc.returncode == 0, proc.stderr
    kernel_lines = [line for line in proc.stderr.splitlines() if "kernel" in line]
    assert kernel_lines == ["warning: RLS: the fast engine runs its numpy kernel (PLPIPE_RLS_KERNEL=numpy): slower, the same numbers"]
    processed = tmp_path / "numpy" / constant_bias_experiment.name
    fallback = read_table(processed / "bias.parquet")
    assert list(fallback.columns) == list(compiled.columns)
    np.testing.assert_allclose(fallback.to_numpy(), compiled.to_numpy(), rtol=1e-12, atol=1e-15)
    assert json.loads((processed / "check.json").read_text())["rls"]["kernel"] == "numpy"


@pytest.mark.parametrize("mode", list(RlsMode))
def test_blocking_does_not_change_the_table(constant_bias_experiment, tmp_path, monkeypatch, mode):
    from plpipe.stages import bias

    whole = read_table(run_bias(constant_bias_experiment, tmp_path / "whole", mode=mode) / "bias.parquet")
    monkeypatch.setattr(bias, "BLOCK_ROWS", 301)  # blocks of the read_ahead RLS pass
    monkeypatch.setattr(bias, "REGRESSOR_ROWS", 77)  # and regressor pieces within them
    blocked = read_table(run_bias(constant_bias_experiment, tmp_path / "blocked", mode=mode) / "bias.parquet")
    assert list(blocked.columns) == list(whole.columns)
    biases = [c for c in whole.columns if "_bias" in c]
    np.testing.assert_allclose(blocked[biases], whole[biases], rtol=0, atol=1e-12)  # [rad]
    positions = [c for c in whole.columns if c.endswith(("_x_corr", "_y_corr"))]
    np.testing.assert_allclose(blocked[positions], whole[positions], rtol=0, atol=1e-12)  # [m]
