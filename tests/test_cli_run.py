"""`plpipe run`, `check --json`, `export` and the end-to-end run of the shipped demo."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from plpipe.cli import main

DEMO = Path(__file__).resolve().parents[1] / "raw" / "demo-weaving"
CHECK_KEYS = {"mean_y_before_m", "mean_y_after_m", "inside_before", "inside_after"}


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The demo run as a user runs it: a real subprocess of the installed command."""
    root = tmp_path_factory.mktemp("demo")
    command = [sys.executable, "-m", "plpipe", "run", str(DEMO), "--processed", str(root / "processed"), "--reports", str(root / "reports")]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=300)
    return root, proc


def test_demo_end_to_end_shows_table_iii_pattern(demo_run):
    root, proc = demo_run
    assert proc.returncode == 0, proc.stderr
    # quiet when not on a terminal: no progress lines, only the RLS diagnostics' warnings
    assert all(line.startswith("warning: demo-weaving: RLS: ") for line in proc.stderr.splitlines())
    lines = {line.split()[0]: line.split() for line in proc.stdout.splitlines()[2:6]}
    assert lines["manipulator"][2] == "out" and lines["manipulator"][4] == "in"  # Table III: outside before, inside after
    assert all(lines[name][4] == "in" for name in ("pl1", "pl2", "mle"))
    assert "PASSED" in proc.stdout and "report.html" in proc.stdout
    check = json.loads((root / "processed" / "demo-weaving" / "check.json").read_text())
    assert check["passed"] is True and check["systems"]["manipulator"]["inside_before"] is False
    # the contract's keys, exactly present
    assert {"experiment", "samples", "window_s", "true_range_m", "systems", "passed"} <= set(check)
    assert set(check["systems"]) == {"manipulator", "pl1", "pl2", "mle"}
    assert all(CHECK_KEYS <= set(entry) for entry in check["systems"].values())
    for name in ("ingest", "positions", "fused", "bias"):
        assert (root / "processed" / "demo-weaving" / f"{name}.parquet").is_file()
    report = root / "reports" / "demo-weaving" / "report.html"
    assert report.is_file() and (root / "reports" / "demo-weaving" / "figures").is_dir()


def test_check_json_prints_check_file(demo_run):
    root, _ = demo_run
    result = CliRunner().invoke(main, ["check", str(DEMO), "--processed", str(root / "processed"), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output) == json.loads((root / "processed" / "demo-weaving" / "check.json").read_text())


def test_strict_exits_1_on_a_failed_check(tmp_path):
    folder = tmp_path / "shifted"
    shutil.copytree(DEMO, folder)
    toml = folder / "experiment.toml"
    toml.write_text(toml.read_text().replace("y_at_zero_m = 0.048", "y_at_zero_m = 0.058"))  # lasers 10 mm off
    args = ["run", str(folder), "--processed", str(tmp_path / "p"), "--reports", str(tmp_path / "r")]
    relaxed = CliRunner().invoke(main, args)
    assert relaxed.exit_code == 0 and "FAILED" in relaxed.output
    strict = CliRunner().invoke(main, [*args, "--strict"])
    assert strict.exit_code == 1


def test_one_bad_experiment_does_not_stop_the_others(tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(DEMO, broken)
    (broken / "laser.csv").unlink()
    args = ["run", str(broken), str(DEMO), "--processed", str(tmp_path / "p"), "--reports", str(tmp_path / "r")]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 1  # some experiment could not be processed: as in batch
    assert "laser.csv: file not found" in result.output and "demo-weaving: PASSED" in result.output


def test_export_means_and_resolution(demo_run, tmp_path):
    root, _ = demo_run
    processed = str(root / "processed")
    csv = CliRunner().invoke(main, ["export", processed, "--table", "means", "--format", "csv"])
    assert csv.exit_code == 0, csv.output
    header, *rows = csv.output.strip().splitlines()
    assert header == "experiment,system,mean_y_before_mm,mean_y_after_mm,true_lo_mm,true_hi_mm,inside_before,inside_after"
    assert [r.split(",")[1] for r in rows] == ["manipulator", "pl1", "pl2", "mle"]
    check = json.loads((root / "processed" / "demo-weaving" / "check.json").read_text())
    assert float(rows[0].split(",")[2]) == pytest.approx(1000 * check["systems"]["manipulator"]["mean_y_before_m"], rel=1e-12)
    target = tmp_path / "table3.tex"
    latex = CliRunner().invoke(main, ["export", processed, "--table", "means", "--format", "latex", "-o", str(target)])
    assert latex.exit_code == 0 and "\\toprule" in target.read_text() and "50.00" in target.read_text()
    markdown = CliRunner().invoke(main, ["export", str(root / "processed" / "demo-weaving"), "--table", "resolution", "--format", "markdown"])
    assert markdown.exit_code == 0 and markdown.output.startswith("|")


def test_export_of_nothing_is_an_error(tmp_path):
    result = CliRunner().invoke(main, ["export", str(tmp_path), "--table", "means"])
    assert result.exit_code == 2 and "check.json" in result.output


@pytest.mark.parametrize("command", ["run", "bias", "check", "report", "export", "batch", "resolution", "design"])
def test_every_command_has_help_with_example(command):
    result = CliRunner().invoke(main, [command, "--help"])
    assert result.exit_code == 0 and "Example:" in result.output
