"""A chain whose joints carry different encoders, through ingest, positions, check (Table II) and ``plpipe resolution``."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.io.experiment import RunOptions
from plpipe.io.parquet import read_table
from plpipe.runner.pipeline import run_experiment

from tests.helpers.builders import TWO_LINK, base_config, two_link_by_hand, write_experiment

PL1_R = (2 * math.pi / (1000 * 4 * 100), 2 * math.pi / (300_000 * 2 * 1))  # [rad] joint 1: 9.0e-4 deg, joint 2: 6.0e-4 deg
MANIPULATOR_R = 2 * math.pi / (1000 * 4 * 10)  # [rad] both joints
REL = 1e-12  # [1] the tolerance


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    root = tmp_path_factory.mktemp("per-joint")
    config = base_config()
    config["system"][1].update(pulses_per_rev=[1000, 300_000], quadrature=[4, 2], gear_ratio=[100, 1], direction=[1, -1])
    folder = write_experiment(root / "exp", config)
    options = RunOptions(processed_root=root / "p", reports_root=root / "r")
    run_experiment(folder, options, until="check")
    return folder, root / "p" / "exp"


def test_angles_use_each_joints_resolution(processed):
    _, out = processed
    ingest = read_table(out / "ingest.parquet")
    i = np.round(ingest["t"].to_numpy() / 0.01)  # the builder's counts: p1 = 3 i, p2 = 7
    np.testing.assert_allclose(ingest["pl1_theta1"], 0.5 + 3 * i * PL1_R[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ingest["pl1_theta2"], -1.0 - 7 * PL1_R[1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ingest["manipulator_theta1"], 0.5 + i * MANIPULATOR_R, rtol=0, atol=1e-15)


def test_positions_sigma_is_the_closed_form(processed):
    _, out = processed
    ingest, positions = read_table(out / "ingest.parquet"), read_table(out / "positions.parquet")
    for t1, t2, sxx, sxy, syy in zip(ingest["pl1_theta1"], ingest["pl1_theta2"], positions["pl1_sxx"], positions["pl1_sxy"], positions["pl1_syy"]):
        hand = two_link_by_hand(t1, t2, *TWO_LINK, *PL1_R)
        scale = hand[0] + hand[2]
        assert (sxx, sxy, syy) == pytest.approx(hand, rel=REL, abs=REL * scale)


def test_table_ii_in_check_json_is_the_closed_form(processed):
    _, out = processed
    resolution = json.loads((out / "check.json").read_text())["resolution"]
    t1, t2 = resolution["systems"]["pl1"]["theta_rad"]
    sigma = np.array(resolution["systems"]["pl1"]["sigma_m2"])
    hxx, hxy, hyy = two_link_by_hand(t1, t2, *TWO_LINK, *PL1_R)
    np.testing.assert_allclose(sigma, [[hxx, hxy], [hxy, hyy]], rtol=REL)
    assert resolution["systems"]["pl1"]["resolution_m"]["x"] == pytest.approx(math.sqrt(hxx), rel=REL)


def test_resolution_command_uses_each_joint(processed):
    folder, _ = processed
    t1, t2 = 0.5, -1.0  # pl1 at its home pose: base (0, 0), elbow -1
    x = TWO_LINK[0] * math.cos(t1) + TWO_LINK[1] * math.cos(t1 + t2)
    y = TWO_LINK[0] * math.sin(t1) + TWO_LINK[1] * math.sin(t1 + t2)
    result = CliRunner().invoke(main, ["resolution", str(folder), "--at", f"{x!r},{y!r},{t1 + t2!r}", "--json"])
    assert result.exit_code == 0, result.output
    pl1 = json.loads(result.output)["systems"]["pl1"]
    hxx, hxy, hyy = two_link_by_hand(*pl1["theta_rad"], *TWO_LINK, *PL1_R)
    np.testing.assert_allclose(pl1["theta_rad"], [t1, t2], atol=1e-12)
    np.testing.assert_allclose(pl1["sigma_m2"], [[hxx, hxy], [hxy, hyy]], rtol=REL)
