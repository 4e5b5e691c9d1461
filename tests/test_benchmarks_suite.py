"""The suite's new steps of issue 16: the bias rerun, start-up, the 100M guard, sizes and formats, their table rows."""

from __future__ import annotations

import itertools
from pathlib import Path
from collections import namedtuple

import pytest

from benchmarks import suite
from benchmarks.__main__ import options_from
from benchmarks.measure import environment
from benchmarks.output import run_rows, startup_rows
from benchmarks.startup import HEAVY, measure_startup
from tests.helpers.bench import processed_run, tiny_parquet_experiment

EXPERIMENT_LAMBDA = 1.0 - 1e-6  # [rls] lambda of every simulated experiment


def test_rerun_lambdas_are_new_every_time():
    values = list(itertools.islice(suite.rerun_lambdas(), 10))
    assert len(set(values)) == 10 and EXPERIMENT_LAMBDA not in values
    assert all(0.0 < value < 1.0 for value in values)


def test_bias_rerun_recomputes_and_refuses_a_no_op(tmp_path):
    folder = tiny_parquet_experiment(tmp_path)
    work = tmp_path / "work"
    processed, _ = processed_run(folder, work, until="bias")
    before = (processed / "ingest.parquet").stat().st_mtime_ns
    result = suite.bias_rerun(folder, work, 0.99999)
    assert result["returncode"] == 0 and result["lambda"] == 0.99999 and result["seconds"] > 0 and result["peak_rss_mb"] > 0
    assert (processed / "ingest.parquet").stat().st_mtime_ns == before  # only the bias stage ran
    with pytest.raises(RuntimeError, match="did not recompute"):
        suite.bias_rerun(folder, work, 0.99999)  # the same value again: nothing to do


def test_after_the_reruns_the_outputs_of_the_run_are_back(tmp_path):
    """A bias rerun removes check.json (and the report's record); the suite brings them back for the baseline's comparison."""
    folder = tiny_parquet_experiment(tmp_path)
    work = tmp_path / "work"
    processed, reports = processed_run(folder, work)
    drawn = (reports / "report.html").stat().st_mtime_ns
    suite.bias_rerun(folder, work, 0.99999)
    assert not (processed / "check.json").exists()
    suite.restore_run(folder, work)
    assert (processed / "check.json").is_file() and (reports / "report.html").stat().st_mtime_ns > drawn
    assert suite.read_metadata(processed / "bias.parquet")["rls"]["lambda"] == EXPERIMENT_LAMBDA


def test_startup_stops_at_the_first_stage(tmp_path):
    folder = tiny_parquet_experiment(tmp_path)
    arguments = ["run", str(folder), "--processed", str(tmp_path / "processed"), "--reports", str(tmp_path / "reports"), "--force"]
    result = measure_startup(arguments, environment(), repeats=2)
    assert result["stage"] == "ingest" and len(result["all_seconds"]) == 2
    assert 0.0 < result["seconds"] == min(result["all_seconds"]) < 30.0
    assert set(result["heavy"]) <= set(HEAVY) and result["modules"] > 50  # click and plpipe at least
    assert not (tmp_path / "processed" / folder.name / "ingest.parquet").exists()  # the stage never ran


def test_startup_of_a_command_that_stops_early_is_an_error(tmp_path):
    with pytest.raises(RuntimeError, match="did not reach a stage"):
        measure_startup(["run", str(tmp_path / "missing")], environment(), repeats=1)


Usage = namedtuple("Usage", "total used free")


@pytest.mark.parametrize(("free", "fails"), [(39.9e9, True), (40e9, False)])
def test_huge_runs_need_40_gb_free(tmp_path, monkeypatch, free, fails):
    monkeypatch.setattr(suite.shutil, "disk_usage", lambda path: Usage(100e9, 100e9 - free, free))
    if fails:
        with pytest.raises(SystemExit, match="39.9 GB free, plpipe run of 100M samples needs 40 GB"):
            suite.require_free_space(tmp_path, suite.HUGE_FREE_BYTES, "plpipe run of 100M samples")
    else:
        suite.require_free_space(tmp_path, suite.HUGE_FREE_BYTES, "plpipe run of 100M samples")


def test_100m_is_opt_in_and_parquet_only():
    assert 100_000_000 not in options_from([]).sizes
    options = options_from(["--sizes", "1M,100M", "--skip-floor", "--skip-startup"])
    assert options.sizes == (1_000_000, 100_000_000) and not options.floor and not options.startup
    assert suite._sizes_and_formats(options) == [(1_000_000, "csv"), (1_000_000, "parquet"), (100_000_000, "parquet")]


def test_rows_of_the_rerun_the_table3_check_and_startup():
    run = {
        "samples": 1_000_000, "label": "1M", "format": "parquet",
        "plpipe_run": {"seconds": 2.0, "peak_rss_mb": 500.0, "returncode": 0},
        "bias_rerun": {"seconds": 0.8, "peak_rss_mb": 300.0, "returncode": 0, "lambda": 0.99999},
        "baseline": {"seconds": {"rls": 24.0}, "total_seconds": 30.0, "rls_samples": 1_000_000, "agreement": {"ok": True}, "peak_rss_mb": 1700.0},
        "table3": {"ok": False, "max_abs_difference_m": 3e-9, "tolerance_m": 1e-12, "flags_equal": True, "samples": 999},
    }
    rows = {row[2]: row for row in run_rows(run)}
    assert rows["bias rerun (plpipe bias --lambda)"][3:7] == ("0.80", "300", "24.00", "30.0x")
    assert rows["Table III streamed vs whole columns"][-1].startswith("DIFFERENT: max |difference| 3.0e-09 m")
    (row,) = startup_rows({"seconds": 0.41234, "all_seconds": [0.5, 0.41234], "modules": 300, "stage": "ingest", "heavy": []})
    assert row[3] == "0.412" and "best of 2" in row[-1] and "heavy: none" in row[-1]


def test_a_table3_check_that_cannot_run_is_recorded_not_raised(tmp_path):
    result = suite.table3_check(tmp_path / "never-run", tmp_path / "work")
    assert result["ok"] is False and "check.json" in result["error"] and result["max_abs_difference_m"] is None


def test_a_failed_measurement_keeps_its_error_output():
    from benchmarks.measure import Measurement

    failed = suite._outcome(Measurement(("plpipe",), 1.0, None, 137, "", "Killed\n"))
    assert failed == {"seconds": 1.0, "peak_rss_mb": None, "returncode": 137, "error": "Killed\n"}
    assert "error" not in suite._outcome(Measurement(("plpipe",), 1.0, 10.0, 0, "", "warning\n"))


@pytest.mark.parametrize(("assembled", "free", "fails"), [(False, 50e9, True), (True, 50e9, False), (False, 56e9, False)])
def test_a_100m_suite_checks_the_disk_before_any_work(tmp_path, monkeypatch, assembled, free, fails):
    class Started(Exception):
        pass

    def started(formats):
        raise Started

    monkeypatch.setattr(suite, "WORK", tmp_path)
    monkeypatch.setattr(suite.data, "is_assembled", lambda samples, fmt: assembled)
    monkeypatch.setattr(suite.shutil, "disk_usage", lambda path: Usage(100e9, 100e9 - free, free))
    monkeypatch.setattr(suite, "verify", started)
    with pytest.raises(SystemExit if fails else Started, match="needs 55 GB" if fails else None):
        suite.run_suite(options_from(["--sizes", "100M", "--formats", "parquet"]), say_table=lambda text: None)


@pytest.mark.slow
def test_a_size_above_the_stages_limit_runs_plpipe_and_the_table3_check_only(tmp_path, monkeypatch):
    # the 100M path on a tiny experiment: plpipe run once, Table III from whole columns, no stage, rerun or baseline
    folder = tiny_parquet_experiment(tmp_path)
    monkeypatch.setattr(suite, "WORK", tmp_path / "work")
    monkeypatch.setattr(suite, "BASELINE_LIMIT", 1000)
    monkeypatch.setattr(suite, "STAGES_LIMIT", 1000)
    monkeypatch.setattr(suite, "TABLE3_FROM", 1000)
    monkeypatch.setattr(suite.data, "experiment", lambda samples, fmt: folder)
    monkeypatch.setattr(suite.shutil, "disk_usage", lambda path: Usage(100e9, 0.0, 100e9))
    run = suite.measure_size(2000, "parquet", options_from(["--repeats", "3"]), [])
    assert run["repeats"] == 1 and run["plpipe_run"]["returncode"] == 0 and len(run["plpipe_run"]["all_seconds"]) == 1
    assert run["table3"]["ok"] is True and run["table3"]["samples"] > 0
    assert "stages" not in run and "bias_rerun" not in run and run["baseline"] is None  # no shorter run to scale
    assert not (tmp_path / "work" / "2k-parquet").exists()  # outputs deleted


def test_the_suite_times_bytecode_even_where_python_writes_none(tmp_path, monkeypatch):
    # PYTHONDONTWRITEBYTECODE on this machine: without the step every timed process compiled the edited modules again
    import importlib.util
    import sys

    from benchmarks.measure import compile_bytecode

    package = tmp_path / "package"
    package.mkdir()
    module = package / "module.py"
    module.write_text("VALUE = 1\n")
    cached = Path(importlib.util.cache_from_source(str(module)))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    compile_bytecode(package)
    first = cached.read_bytes()
    module.write_text("VALUE = 22\n")  # edited: the old .pyc no longer matches its size
    compile_bytecode(package)
    assert cached.read_bytes() != first
    module.write_text("VALUE = (\n")
    with pytest.raises(RuntimeError, match="could not compile"):
        compile_bytecode(package)
