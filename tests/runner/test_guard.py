"""Output roots never overlap raw data; experiment folders never take the batch's own file names."""

from __future__ import annotations

import json
import shutil

import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.errors import OutputError
from plpipe.io.experiment import RunOptions
from plpipe.runner.guard import overlaps, refuse_overlaps
from plpipe.simulate.writer import simulate_experiment

from tests.helpers.files import changed, snapshot


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=4, duration_s=2.0, rate_hz=50.0)


@pytest.fixture
def lab(tmp_path, simulated):
    shutil.copytree(simulated, tmp_path / "raw" / "exp")
    (tmp_path / "raw" / "exp" / ".notes.tmp").write_text("a user's file that looks like a temporary")
    return tmp_path


@pytest.mark.parametrize(
    ("first", "second", "expected"),
    [("raw/exp", "raw/exp", True), ("raw/exp/out", "raw/exp", True), ("raw", "raw/exp", True), (".", "raw/exp", True),
     ("processed", "raw/exp", False), ("raw/exp2", "raw/exp", False), ("raw/ex", "raw/exp", False)],
)
def test_overlaps(tmp_path, first, second, expected):
    assert overlaps(tmp_path / first, tmp_path / second) is expected
    assert overlaps(tmp_path / second, tmp_path / first) is expected


def test_a_symlinked_root_into_raw_data_is_refused(lab):
    (lab / "link").symlink_to(lab / "raw" / "exp")
    with pytest.raises(OutputError, match="link:--processed: overlaps the raw folder"):
        refuse_overlaps([lab / "raw" / "exp"], RunOptions(processed_root=lab / "link", reports_root=lab / "reports"))


ROOTS = [("raw", "raw"), ("raw/exp", "reports"), ("processed", "raw/exp"), ("raw/exp/out", "reports"), ("processed", "raw/exp/r"), (".", "reports"), ("processed", ".")]


@pytest.mark.parametrize("command", ["run", "batch"])
@pytest.mark.parametrize(("processed", "reports"), ROOTS)
def test_roots_overlapping_raw_data_are_refused_before_anything_is_written(lab, command, processed, reports):
    before = snapshot(lab)
    target = lab / "raw" / ("exp" if command == "run" else "")
    result = CliRunner().invoke(main, [command, str(target), "--processed", str(lab / processed), "--reports", str(lab / reports)])
    assert result.exit_code == 2, result.output
    option = "--processed" if processed != "processed" else "--reports"
    assert result.output.startswith("error: ") and result.output.count("\n") == 1
    assert f":{option}: overlaps the raw folder" in result.output
    assert changed(before, snapshot(lab)) == set()
    assert not (lab / "processed").exists() and not (lab / "reports").exists()


def test_batch_refuses_a_root_inside_its_raw_root(lab):
    before = snapshot(lab)
    result = CliRunner().invoke(main, ["batch", str(lab / "raw"), "--processed", str(lab / "raw" / "processed")])
    assert result.exit_code == 2 and "overlaps the raw folder" in result.output
    assert changed(before, snapshot(lab)) == set()


@pytest.mark.parametrize("command", ["run", "batch"])
def test_an_output_root_that_is_not_a_folder_is_refused(lab, command):
    target = lab / "raw" / ("exp" if command == "run" else "")
    result = CliRunner().invoke(main, [command, str(target), "--processed", "/dev/null", "--reports", str(lab / "reports")])
    assert result.exit_code == 2
    assert result.output == "error: /dev/null:--processed: is not a folder\n"


def test_a_root_below_a_file_names_the_folder_and_the_refusal(lab):
    (lab / "file").write_text("x")
    result = CliRunner().invoke(main, ["run", str(lab / "raw" / "exp"), "--processed", str(lab / "file" / "p"), "--reports", str(lab / "r")])
    assert result.exit_code == 2
    assert result.output == f"error: {lab / 'file' / 'p' / 'exp'}: cannot create folder: Not a directory\n"


@pytest.mark.parametrize("reserved", ["index.html", "batch-summary.json"])
def test_reserved_experiment_names(lab, simulated, reserved):
    shutil.copytree(simulated, lab / "raw" / "nested" / reserved)
    args = ["--processed", str(lab / "processed"), "--reports", str(lab / "reports")]
    run = CliRunner().invoke(main, ["run", str(lab / "raw" / "nested" / reserved), *args])
    assert run.exit_code == 2 and run.output.count("\n") == 1
    assert f"{reserved}: the experiment folder's name is reserved for the batch's batch-summary.json, index.html" in run.output
    assert not (lab / "processed").exists()
    batch = CliRunner().invoke(main, ["batch", str(lab / "raw"), "--jobs", "1", *args])
    assert batch.exit_code == 1, batch.output  # the bad folder failed, the other one was processed
    summary = json.loads((lab / "processed" / "batch-summary.json").read_text())
    assert [(r["experiment"], r["status"]) for r in summary["results"]] == [("exp", "ok"), (f"nested/{reserved}", "failed")]  # named by its path below the raw root
    assert "reserved" in summary["results"][1]["error"]
    assert (lab / "reports" / "index.html").is_file() and (lab / "processed" / "batch-summary.json").is_file()
