"""Homing biases of the simulator: drawn from the seed (seed 0: the demo's own), scaled, reproducible."""

import shlex
import tomllib

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.errors import ConfigError
from plpipe.simulate import model as sim
from plpipe.simulate.writer import simulate_experiment

from tests.simulate.test_writer import DEMO, TEXT_FILES

SETUP = sim.SimulationSetup()
SMALL = ["--duration", "2", "--rate", "100"]
REFERENCE = [np.asarray(s.homing_bias_rad) for s in SETUP.systems]
SIZE_RTOL = 0.1  # sample RMS of 600 normal draws against sigma: its standard error is sigma / sqrt(1200) ~ 3 %


def biases_of(setup):
    return [np.asarray(s.homing_bias_rad) for s in setup.systems]


def simulate_cli(folder, *options):
    result = CliRunner().invoke(main, ["simulate", str(folder), *SMALL, *options])
    assert result.exit_code == 0, result.output
    return folder


def truth_biases(folder):
    table = pq.read_table(folder / "truth.parquet")
    return np.array([[table[f"{s.name}_homing_bias{j}"][0].as_py() for j in (1, 2, 3)] for s in SETUP.systems])


@pytest.mark.parametrize("biases", list(sim.Biases))
def test_seed_0_keeps_the_reference_biases(biases):
    assert sim.seeded_biases(SETUP, 0, biases) == SETUP


@pytest.mark.parametrize("seed", [1, 2, 7, 12345])
def test_other_seeds_draw_other_biases_of_each_systems_size(seed):
    drawn = biases_of(sim.seeded_biases(SETUP, seed))
    assert np.array_equal(drawn[0], np.zeros(3))  # the manipulator has no homing bias to size a draw
    for mine, reference in zip(drawn[1:], REFERENCE[1:]):
        assert not np.allclose(mine, reference)
        size = np.sqrt(np.mean(reference**2))
        assert np.all(np.abs(mine) < 5 * size) and np.any(np.abs(mine) > 0.05 * size)
    assert sim.seeded_biases(SETUP, seed) == sim.seeded_biases(SETUP, seed)  # reproducible
    assert sim.seeded_biases(SETUP, seed, sim.Biases.REFERENCE) == SETUP


def test_drawn_biases_have_the_size_of_the_reference_ones():
    pl1 = np.array([biases_of(sim.seeded_biases(SETUP, seed))[1] for seed in range(1, 201)])
    size = np.sqrt(np.mean(REFERENCE[1] ** 2))
    assert np.sqrt(np.mean(pl1**2)) == pytest.approx(size, rel=SIZE_RTOL)
    assert abs(np.mean(pl1)) < 4 * size / np.sqrt(pl1.size)  # zero mean


@pytest.mark.parametrize(("biases", "seed"), [(sim.Biases.DRAWN, 3), (sim.Biases.REFERENCE, 3), (sim.Biases.DRAWN, 0)])
@pytest.mark.parametrize("scale", [0.0, 2.5])
def test_scale_multiplies_every_bias(biases, seed, scale):
    plain = biases_of(sim.seeded_biases(SETUP, seed, biases))
    scaled = biases_of(sim.seeded_biases(SETUP, seed, biases, scale))
    for a, b in zip(scaled, plain):
        np.testing.assert_array_equal(a, scale * b)
        assert not np.any(np.signbit(a) & (a == 0))  # no -0.0 in the truth


@pytest.mark.parametrize("scale", [-1.0, float("nan"), float("inf")])
def test_bad_scale_is_a_config_error(scale):
    with pytest.raises(ConfigError, match="bias scale"):
        sim.seeded_biases(SETUP, 1, scale=scale)


def test_cli_seed_0_writes_the_demo_with_its_default_options(tmp_path):
    result = CliRunner().invoke(main, ["simulate", str(tmp_path / "demo-weaving"), "--seed", "0", "--duration", "20", "--rate", "250"])
    assert result.exit_code == 0, result.output
    for name in TEXT_FILES:
        assert (tmp_path / "demo-weaving" / name).read_bytes() == (DEMO / name).read_bytes(), name


def test_cli_seeds_vary_the_biases_and_only_them_in_the_pl_log(tmp_path):
    one = simulate_cli(tmp_path / "one" / "exp", "--seed", "1")
    fixed = simulate_cli(tmp_path / "fixed" / "exp", "--seed", "1", "--biases", "reference")
    two = simulate_cli(tmp_path / "two" / "exp", "--seed", "2")
    assert not np.allclose(truth_biases(one), truth_biases(two))
    np.testing.assert_array_equal(truth_biases(fixed), np.array(REFERENCE))
    np.testing.assert_array_equal(truth_biases(one), np.array(biases_of(sim.seeded_biases(SETUP, 1))))
    # the manipulator has no bias, so its log is the seed's alone; the PL log carries the drawn biases
    assert (one / "encoders.csv").read_bytes() == (fixed / "encoders.csv").read_bytes()
    assert (one / "laser.csv").read_bytes() == (fixed / "laser.csv").read_bytes()
    assert (one / "pl.csv").read_bytes() != (fixed / "pl.csv").read_bytes()
    assert "PL1 carries a homing bias of about -0.25 mm" in (fixed / "experiment.toml").read_text()
    assert "PL1 carries" not in (one / "experiment.toml").read_text()


@pytest.mark.parametrize("options", [["--seed", "4", "--bias-scale", "2.5"], ["--seed", "4", "--biases", "reference"], ["--seed", "0", "--bias-scale", "0"]])
def test_the_documented_command_regenerates_the_folder(tmp_path, options):
    first = simulate_cli(tmp_path / "first" / "exp", *options)
    description = tomllib.loads((first / "experiment.toml").read_text())["experiment"]["description"]
    recorded = shlex.split(description.split("(", 1)[1].split(")", 1)[0])
    assert recorded[recorded.index("--seed") + 1] == options[1] and options[2] in recorded
    again = CliRunner().invoke(main, ["simulate", str(tmp_path / "again" / "exp"), *recorded])
    assert again.exit_code == 0, again.output
    for name in TEXT_FILES:
        assert (tmp_path / "again" / "exp" / name).read_bytes() == (first / name).read_bytes(), name
    np.testing.assert_array_equal(truth_biases(tmp_path / "again" / "exp"), truth_biases(first))


def test_bias_scale_zero_removes_them(tmp_path):
    folder = simulate_cli(tmp_path / "exp", "--seed", "3", "--bias-scale", "0")
    np.testing.assert_array_equal(truth_biases(folder), np.zeros((3, 3)))


def test_negative_scale_is_a_usage_error(tmp_path):
    result = CliRunner().invoke(main, ["simulate", str(tmp_path / "exp"), "--bias-scale", "-1"])
    assert result.exit_code == 2 and "--bias-scale" in result.output and not (tmp_path / "exp").exists()


@pytest.mark.parametrize("default", ["[default: 0]", "[default: 60.0", "[default: 1000.0", "[default: drawn]", "[default: 1.0"])
def test_help_shows_the_defaults(default):
    result = CliRunner().invoke(main, ["simulate", "--help"], terminal_width=200)
    assert result.exit_code == 0 and default in result.output
