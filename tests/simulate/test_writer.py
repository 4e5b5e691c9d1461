"""``plpipe simulate``: the folder it writes, the shipped demo, and the Table III pattern on it."""

import dataclasses
import re
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.core.kinematics import encoder_resolution, forward_kinematics, position_jacobian
from plpipe.errors import ConfigError, OutOfReachError
from plpipe.io.config import load_config
from plpipe.io.schemas import validate
from plpipe.simulate import model as sim
from plpipe.simulate.writer import simulate_experiment

DEMO = Path(__file__).resolve().parents[2] / "raw" / "demo-weaving"
DEMO_OPTIONS = {"seed": 0, "duration_s": 20.0, "rate_hz": 250.0}
DEMO_COMMAND = "plpipe simulate raw/demo-weaving --seed 0 --duration 20 --rate 250"
TEXT_FILES = ("experiment.toml", "encoders.csv", "pl.csv", "laser.csv")
GENERATED = (*TEXT_FILES, "truth.parquet")
SMALL = {"duration_s": 2.0, "rate_hz": 100.0}  # a quick run
MAX_DEMO_BYTES = 1_200_000  # "well under 2 MB"
TRUTH_VALUE_TOL = 1e-12  # [m, rad, s] last-digit freedom of numpy's sin/cos across CPUs
MEAN_TOL = 20e-6  # [m] corrected means against the true mean


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("regen") / "demo-weaving", **DEMO_OPTIONS)


def test_shipped_demo_is_what_the_command_writes(regenerated):
    assert sorted(p.name for p in DEMO.iterdir()) == sorted([*GENERATED, "README.md"])
    for name in TEXT_FILES:
        assert (DEMO / name).read_bytes() == (regenerated / name).read_bytes(), name


def test_shipped_truth_is_what_the_command_writes(regenerated):
    # the Parquet bytes embed the pyarrow version, so compare schema, metadata and values
    shipped, fresh = pq.read_table(DEMO / "truth.parquet"), pq.read_table(regenerated / "truth.parquet")
    assert shipped.schema.equals(fresh.schema, check_metadata=True)
    for name in shipped.column_names:
        np.testing.assert_allclose(shipped[name].to_numpy(), fresh[name].to_numpy(), rtol=0, atol=TRUTH_VALUE_TOL)


def test_demo_documents_its_command_and_stays_small():
    config = load_config(DEMO)
    assert "--seed 0 --duration 20 --rate 250" in config.metadata["description"]
    assert DEMO_COMMAND in (DEMO / "README.md").read_text()
    assert sum(p.stat().st_size for p in DEMO.iterdir()) < MAX_DEMO_BYTES


def test_same_seed_same_bytes_other_seed_differs(tmp_path):
    first = simulate_experiment(tmp_path / "a" / "exp", seed=5, **SMALL)
    second = simulate_experiment(tmp_path / "b" / "exp", seed=5, **SMALL)
    other = simulate_experiment(tmp_path / "c" / "exp", seed=6, **SMALL)
    for name in GENERATED:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name
    for name in ("encoders.csv", "pl.csv", "laser.csv"):
        assert (first / name).read_bytes() != (other / name).read_bytes(), name
    differing = [
        (a, b)
        for a, b in zip((first / "experiment.toml").read_text().splitlines(), (other / "experiment.toml").read_text().splitlines())
        if a != b
    ]
    assert len(differing) == 2 and all("--seed 5" in a and "--seed 6" in b for a, b in differing)


def test_cli_writes_the_same_folder(tmp_path):
    result = CliRunner().invoke(main, ["simulate", str(tmp_path / "cli" / "exp"), "--seed", "3", "--duration", "2", "--rate", "100"])
    assert result.exit_code == 0, result.output
    direct = simulate_experiment(tmp_path / "direct" / "exp", seed=3, biases=sim.Biases.DRAWN, **SMALL)
    for name in TEXT_FILES:
        assert (tmp_path / "cli" / "exp" / name).read_bytes() == (direct / name).read_bytes(), name


def test_config_is_valid_and_matches_the_setup():
    document = tomllib.loads((DEMO / "experiment.toml").read_text())
    validate(document, "experiment", DEMO / "experiment.toml")
    config = load_config(DEMO)
    setup = sim.SimulationSetup()
    assert [s.name for s in config.systems] == ["manipulator", "pl1", "pl2"]
    for system, expected in zip(config.systems, setup.systems):
        assert system.links_m == expected.links_m and system.base_m == expected.base_m
        assert system.home_rad == expected.home_rad and system.direction == expected.direction
        assert system.weight == expected.weight and system.elbow == expected.elbow
        assert system.tool_angle_offset_rad == expected.tool_angle_offset_rad
        assert system.counter_bits == expected.encoder.counter_bits and system.rls_p0 == expected.rls_p0
        assert system.resolution_rad == pytest.approx((expected.encoder.resolution_rad,) * system.n_joints, rel=1e-15)
    assert [s.file.name for s in config.systems] == ["encoders.csv", "pl.csv", "pl.csv"]
    assert [(s.column, s.y_at_zero_m, s.sign) for s in config.laser.sensors] == [("L1", 0.048, 1), ("L2", 0.0495, -1)]
    assert config.laser.unit == "mm"
    assert (config.rls.forgetting_factor, config.rls.p0, config.rls.mode) == (0.999999, 0.15, "online")
    assert (config.check.t_start, config.check.t_end) == (0.01, 20.01)


@pytest.mark.parametrize(
    "name, header, row",
    [
        ("encoders.csv", "t,m1,m2,m3", r"\d+\.\d{6}(,-?\d+){3}"),
        ("pl.csv", "t,pl1_1,pl1_2,pl1_3,pl2_1,pl2_2,pl2_3", r"\d+\.\d{6}(,\d+){6}"),
        ("laser.csv", "t,L1,L2", r"\d+\.\d{6}(,-?\d+\.\d{4}){2}"),
    ],
)
def test_log_format(name, header, row):
    lines = (DEMO / name).read_text().splitlines()
    assert lines[0] == header
    pattern = re.compile(row)
    assert all(pattern.fullmatch(line) for line in lines[1:])
    t = np.array([float(line.split(",", 1)[0]) for line in lines[1:]])
    assert np.all(np.diff(t) > 0)


def test_pl_log_holds_16_bit_register_values():
    frame = pd.read_csv(DEMO / "pl.csv")
    values = frame.drop(columns="t").to_numpy()
    assert values.min() >= 0 and values.max() < 1 << 16
    assert np.abs(np.diff(values, axis=0)).max() > 1 << 15  # some counter wraps


def test_truth_columns_and_units():
    schema = pq.read_schema(DEMO / "truth.parquet")
    systems = ("manipulator", "pl1", "pl2")
    expected = ["t"] + [f"{s}_theta{j}" for s in systems for j in (1, 2, 3)] + ["x", "y", "phi"]
    expected += [f"{s}_{kind}{j}" for s in systems for kind in ("deflection", "homing_bias") for j in (1, 2, 3)]
    assert schema.names == expected
    units = {f.name: f.metadata[b"unit"].decode() for f in schema}
    assert units["t"] == "s" and units["x"] == "m" and units["y"] == "m" and units["phi"] == "rad"
    assert all(units[name] == "rad" for name in expected if "_" in name)


def test_truth_errors_are_the_injected_ones():
    truth = pq.read_table(DEMO / "truth.parquet").to_pandas()
    np.testing.assert_array_equal(truth[[f"pl1_homing_bias{j}" for j in (1, 2, 3)]].iloc[0], sim.PL1_HOMING_BIAS_RAD)
    assert np.all(truth[[f"pl2_deflection{j}" for j in (1, 2, 3)]].to_numpy() == 0.0)
    x, y, _ = forward_kinematics(truth[[f"manipulator_theta{j}" for j in (1, 2, 3)]].to_numpy(), sim.MANIPULATOR_LINKS_M)
    np.testing.assert_allclose(x, truth["x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(y, truth["y"], rtol=0, atol=1e-12)


# --- a reader of the raw contract written here, independent of plpipe's ingest ----------------------


def read_counts(frame, columns, bits):
    """Absolute counts: numpy's unwrap with period 2**B, the first value as two's complement."""
    values = frame[columns].to_numpy(dtype=float)
    if bits == 0:
        return values
    first = np.where(values[0] >= 2 ** (bits - 1), values[0] - 2**bits, values[0])
    return np.unwrap(values, period=2**bits, axis=0) - values[0] + first


def demo_measurements():
    """Joint angles on the timeline (the contract's ingest), the laser interval and the truth."""
    config = load_config(DEMO)
    encoders = pd.read_csv(DEMO / "encoders.csv")
    timeline = encoders["t"].to_numpy()
    angles = {}
    for system in config.systems:
        frame = pd.read_csv(system.file)
        counts = read_counts(frame, list(system.columns), system.counter_bits)
        counts = np.stack([np.interp(timeline, frame["t"], counts[:, j]) for j in range(counts.shape[1])], axis=1)
        r = encoder_resolution(system.pulses_per_rev, system.quadrature, system.gear_ratio)
        angles[system.name] = np.asarray(system.home_rad) + np.asarray(system.direction) * counts * r
    laser = pd.read_csv(DEMO / "laser.csv")
    seen = [np.interp(timeline, laser["t"], s.y_at_zero_m + s.sign * laser[s.column] / 1000.0) for s in config.laser.sensors]
    truth = pq.read_table(DEMO / "truth.parquet").to_pandas()
    return config, timeline, angles, np.min(seen, axis=0), np.max(seen, axis=0), truth


def mle_y(config, angles):
    """Mean y of the MLE of Eq. 11-12 (resolution covariances of Eq. 5, weights of Eq. 6)."""
    information, weighted = 0.0, 0.0
    for system in config.systems:
        theta = angles[system.name]
        jacobian = position_jacobian(theta, system.links_m)
        r = encoder_resolution(system.pulses_per_rev, system.quadrature, system.gear_ratio)  # r_j per joint
        inverse = system.weight * np.linalg.inv((jacobian * r**2) @ np.swapaxes(jacobian, 1, 2))  # n Sigma^-1, Sigma = J R^2 J^T
        x, y, _ = forward_kinematics(theta, system.links_m, system.base_m)
        information = information + inverse
        weighted = weighted + inverse @ np.stack([x, y], axis=1)[:, :, None]
    return np.mean(np.linalg.solve(information, weighted)[:, 1, 0])


def batch_bias(config, angles):
    """Minimise sum ||z - H Theta||^2 + Theta^T P0^-1 Theta over the log (Eq. 32-34 with lambda = 1)."""
    reference, *others = config.systems
    j0 = position_jacobian(angles[reference.name], reference.links_m)
    x0 = np.stack(forward_kinematics(angles[reference.name], reference.links_m, reference.base_m)[:2], axis=1)
    k = len(reference.links_m)
    rows, targets = [], []
    for i, system in enumerate(others):
        block = np.zeros((j0.shape[0], 2, k * len(config.systems)))
        block[:, :, :k] = j0  # [J_0, ..., -J_i, ...]
        block[:, :, k * (i + 1) : k * (i + 2)] = -position_jacobian(angles[system.name], system.links_m)
        rows.append(block)
        targets.append(np.stack(forward_kinematics(angles[system.name], system.links_m, system.base_m)[:2], axis=1) - x0)
    h, z = np.concatenate(rows, axis=1), np.concatenate(targets, axis=1)
    p0 = np.repeat([config.rls.p0 if s.rls_p0 is None else s.rls_p0 for s in config.systems], k)
    information = np.einsum("nij,nik->jk", h, h) + np.diag(1.0 / p0)
    bias = np.linalg.solve(information, np.einsum("nij,ni->j", h, z))
    return {s.name: angles[s.name] + bias[k * i : k * (i + 1)] for i, s in enumerate(config.systems)}  # Eq. 35


def mean_y(config, angles, name):
    system = next(s for s in config.systems if s.name == name)
    return np.mean(forward_kinematics(angles[name], system.links_m, system.base_m)[1])


def test_reader_sees_the_truth_within_quantisation():
    config, timeline, angles, _, _, truth = demo_measurements()
    np.testing.assert_array_equal(timeline, truth["t"])
    for system in config.systems:
        sensed = np.stack(
            [truth[f"{system.name}_theta{j}"] - truth[f"{system.name}_deflection{j}"] - truth[f"{system.name}_homing_bias{j}"] for j in (1, 2, 3)],
            axis=1,
        )
        # counts round to r/2; interpolating the PL clock adds a few counts at most
        assert np.all(np.max(np.abs(angles[system.name] - sensed), axis=0) < 5 * np.asarray(system.resolution_rad))


def test_laser_interval_contains_the_truth():
    _, _, _, low, high, truth = demo_measurements()
    assert np.all(np.isfinite(low))
    assert np.mean((truth["y"] >= low) & (truth["y"] <= high)) >= 0.999


def test_table3_pattern_with_batch_least_squares():
    config, _, angles, low, high, truth = demo_measurements()
    interval = (np.mean(low), np.mean(high))
    true_mean = np.mean(truth["y"])
    assert interval[0] < true_mean < interval[1]
    assert interval[1] - interval[0] == pytest.approx(0.6e-3, abs=0.05e-3)  # Table III: 48.35 .. 48.95 mm
    before = {name: mean_y(config, angles, name) for name in angles}
    assert before["manipulator"] > interval[1]  # the deflected manipulator reads high, outside
    assert before["manipulator"] == pytest.approx(0.050, abs=10e-6)
    assert before["pl1"] == pytest.approx(true_mean - 0.25e-3, abs=0.03e-3)
    corrected = batch_bias(config, angles)
    after = {name: mean_y(config, corrected, name) for name in corrected} | {"mle": mle_y(config, corrected)}
    for name, value in after.items():
        assert interval[0] < value < interval[1], name
        assert value == pytest.approx(true_mean, abs=MEAN_TOL), name


def test_refuses_a_real_experiment_folder_or_a_file(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "encoders.csv").write_text("t,m1\n")
    with pytest.raises(ConfigError, match="refusing to overwrite"):
        simulate_experiment(real, **SMALL)
    assert (real / "encoders.csv").read_text() == "t,m1\n"
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="not a folder"):
        simulate_experiment(tmp_path / "file", **SMALL)


def test_rewrites_a_simulated_folder_only_with_overwrite_and_keeps_other_files(tmp_path):
    folder = simulate_experiment(tmp_path / "exp", seed=1, **SMALL)
    (folder / "README.md").write_text("notes")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(ConfigError, match="already holds a simulated experiment: --overwrite replaces its logs"):
        simulate_experiment(folder, seed=2, **SMALL)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    simulate_experiment(folder, seed=2, overwrite=True, **SMALL)
    assert (folder / "README.md").read_text() == "notes"
    assert "--seed 2" in (folder / "experiment.toml").read_text()


def test_failed_simulation_writes_nothing(tmp_path):
    unreachable = dataclasses.replace(sim.SimulationSetup().weaving, centre_x_m=1.2)
    with pytest.raises(OutOfReachError, match="manipulator"):
        simulate_experiment(tmp_path / "exp", weaving=unreachable, **SMALL)
    assert not (tmp_path / "exp").exists()


def test_options_replace_setup_fields(tmp_path):
    still = dataclasses.replace(sim.SimulationSetup().weaving, excitation_y_m=0.0, excitation_phi_rad=0.0)
    folder = simulate_experiment(tmp_path / "exp", weaving=still, **SMALL)
    assert "set-up options weaving" in load_config(folder).metadata["description"]
    with pytest.raises(ConfigError, match="unknown simulation option 'wobble'"):
        simulate_experiment(tmp_path / "other", wobble=1, **SMALL)
