"""`plpipe resolution`: the JSON contract and the paper's Table II through the CLI."""

import json

import pytest
from click.testing import CliRunner
from plpipe.cli import main

from tests.helpers.builders import table_i_config, write_experiment

CENTRE = "0.444,0.050,-1.571"


@pytest.fixture
def paper_folder(tmp_path):
    return write_experiment(tmp_path / "paper", table_i_config(), logs={})


def test_json_contract(paper_folder):
    result = CliRunner().invoke(main, ["resolution", str(paper_folder), "--at", CENTRE, "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert set(doc) == {"pose", "systems", "mle", "ratio"}
    assert doc["pose"] == {"x_m": 0.444, "y_m": 0.05, "phi_rad": -1.571}
    assert list(doc["systems"]) == ["manipulator", "pl1", "pl2"]
    for entry in doc["systems"].values():
        assert set(entry) == {"theta_rad", "sigma_m2", "resolution_m"} and len(entry["theta_rad"]) == 3
        assert set(entry["resolution_m"]) == {"x", "y"}
    assert set(doc["mle"]) == {"sigma_m2", "resolution_m"} and set(doc["ratio"]) == {"x", "y"}
    # Table II, manipulator column and fused y [mm], to three digits
    manipulator = doc["systems"]["manipulator"]["resolution_m"]
    assert manipulator["x"] * 1e3 == pytest.approx(6.01e-3, abs=0.005e-3)
    # Table II prints 9.83e-3 but Eq. 25's own syy = 0.389 r^2 gives 9.80e-3 (see docs/paper-notes.md)
    assert manipulator["y"] * 1e3 == pytest.approx(9.80e-3, abs=0.005e-3)
    assert doc["mle"]["resolution_m"]["y"] * 1e3 == pytest.approx(5.66e-3, abs=0.005e-3)
    assert doc["ratio"]["y"] == pytest.approx(doc["mle"]["resolution_m"]["y"] / manipulator["y"], rel=1e-12)


def test_table_output(paper_folder):
    result = CliRunner().invoke(main, ["resolution", str(paper_folder), "--at", CENTRE])
    assert result.exit_code == 0
    assert "6.01e-03" in result.output and "9.80e-03" in result.output and "5.66e-03" in result.output


@pytest.mark.parametrize(("pose", "words"), [("2.0,0.0,0.0", "experiment.toml:--at 2.0,0.0,0.0"), ("1,2", "expected X,Y,PHI")])
def test_bad_pose(paper_folder, pose, words):
    result = CliRunner().invoke(main, ["resolution", str(paper_folder), "--at", pose])
    assert result.exit_code == 2
    assert words in result.output
