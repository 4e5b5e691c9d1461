"""`--raw-root`: one experiment of a lab's tree gets the outputs a batch would give it; Dask stays unimported."""

import json
import shutil
import subprocess
import sys

import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.simulate.writer import simulate_experiment


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=2, duration_s=2.0, rate_hz=100.0)


def roots(tmp_path, reports=True):
    return ["--processed", str(tmp_path / "processed")] + (["--reports", str(tmp_path / "reports")] if reports else [])


def test_check_with_the_raw_root_mirrors_the_tree_and_without_it_keeps_the_name(tmp_path, simulated):
    folder = tmp_path / "raw" / "2026-01" / "run1"
    shutil.copytree(simulated, folder)
    inside = CliRunner().invoke(main, ["check", str(folder), "--raw-root", str(tmp_path / "raw"), *roots(tmp_path, reports=False)])
    assert inside.exit_code == 0, inside.output
    check = json.loads((tmp_path / "processed" / "2026-01" / "run1" / "check.json").read_text())
    assert check["experiment"] == "2026-01/run1"
    alone = CliRunner().invoke(main, ["check", str(folder), *roots(tmp_path, reports=False)])
    assert alone.exit_code == 0, alone.output
    assert json.loads((tmp_path / "processed" / "run1" / "check.json").read_text())["experiment"] == "run1"


def test_a_folder_outside_the_raw_root_is_one_line_and_exit_2(tmp_path, simulated):
    folder = tmp_path / "elsewhere" / "run1"
    shutil.copytree(simulated, folder)
    (tmp_path / "raw").mkdir()
    result = CliRunner().invoke(main, ["run", str(folder), "--raw-root", str(tmp_path / "raw"), *roots(tmp_path)])
    assert result.exit_code == 2
    assert result.output.strip() == f"error: {folder}:--raw-root: the experiment folder is not inside the raw root {tmp_path / 'raw'}"
    assert not (tmp_path / "processed").exists()


def test_batch_help_does_not_import_dask():
    code = "import sys; from click.testing import CliRunner; from plpipe.cli import main; " \
           "r = CliRunner().invoke(main, ['batch', '--help']); print(r.exit_code, 'PLPIPE_SCHEDULER' in r.output, 'distributed' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True).stdout.split()
    assert out == ["0", "True", "False"]
