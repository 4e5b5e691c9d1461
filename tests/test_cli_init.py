"""``plpipe init``: the template for a folder of logs, refused until filled in, then it runs like a hand-written config."""

import json
import shutil
import tomllib

import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.io.placeholders import PLACEHOLDER
from plpipe.simulate.writer import simulate_experiment

from tests.helpers.builders import fill_in, to_toml


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=4, duration_s=3.0, rate_hz=100.0)


@pytest.fixture()
def logs(tmp_path, simulated):
    """The simulated folder's logs without its experiment.toml, and that file's settings."""
    folder = tmp_path / "raw" / "exp"
    shutil.copytree(simulated, folder)
    settings = tomllib.loads((folder / "experiment.toml").read_text())
    (folder / "experiment.toml").unlink()
    return folder, settings


def test_init_filled_in_runs_like_the_original(tmp_path, simulated, logs):
    folder, settings = logs
    result = invoke("init", folder)
    assert result.exit_code == 0, result.output
    assert result.output == f"wrote {folder / 'experiment.toml'}: 4 log file(s) listed, 17 value(s) to fill in (marked {PLACEHOLDER})\n"
    template = (folder / "experiment.toml").read_text()
    assert "#   pl.csv: t, pl1_1, pl1_2, pl1_3, pl2_1, pl2_2, pl2_3" in template
    (folder / "experiment.toml").write_text(to_toml(fill_in(tomllib.loads(template), settings)))
    filled = invoke("check", folder, "--processed", tmp_path / "p")  # every stage up to the check
    assert filled.exit_code == 0, filled.output
    original = invoke("check", simulated, "--processed", tmp_path / "p0")
    assert original.exit_code == 0, original.output
    mine, theirs = (json.loads((root / "exp" / "check.json").read_text()) for root in (tmp_path / "p", tmp_path / "p0"))
    assert mine["systems"] == theirs["systems"] and mine["true_range_m"] == theirs["true_range_m"] and mine["passed"] is True


def test_unedited_template_fails_naming_what_to_fill_in(tmp_path, logs):
    folder, _ = logs
    assert invoke("init", folder).exit_code == 0
    result = invoke("run", folder, "--processed", tmp_path / "p", "--reports", tmp_path / "r")
    assert result.exit_code == 2
    (line,) = result.output.splitlines()
    assert line.startswith(f"error: {(folder / 'experiment.toml').resolve()}:system[0].name: still to fill in (17 value(s) marked ")
    assert line.endswith("laser.sensor[1].column, laser.sensor[1].y_at_zero_m")
    assert not (tmp_path / "p").exists()


def test_init_never_overwrites_unless_forced(simulated, tmp_path):
    folder = tmp_path / "exp"
    shutil.copytree(simulated, folder)
    before = (folder / "experiment.toml").read_bytes()
    refused = invoke("init", folder)
    assert refused.exit_code == 2
    assert refused.output == f"error: {folder / 'experiment.toml'}: exists already: plpipe init does not overwrite it (--force replaces it)\n"
    assert (folder / "experiment.toml").read_bytes() == before
    forced = invoke("init", folder, "--force")
    assert forced.exit_code == 0 and PLACEHOLDER in (folder / "experiment.toml").read_text()


def test_init_needs_an_existing_folder(tmp_path):
    result = invoke("init", tmp_path / "missing")
    assert result.exit_code == 2 and "does not exist" in result.output
    assert not (tmp_path / "missing").exists()
