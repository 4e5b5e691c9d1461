"""The runner warms up the next stage (the report's imports) while a stage runs, and only then."""

import shutil

import pytest
from plpipe.io.experiment import RunOptions
from plpipe.runner import pipeline
from plpipe.runner.pipeline import run_experiment
from plpipe.simulate.writer import simulate_experiment
from plpipe.stages import report


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=5, duration_s=2.0, rate_hz=100.0)


@pytest.fixture
def experiment(simulated, tmp_path):
    folder = tmp_path / "raw" / "exp"
    shutil.copytree(simulated, folder)
    return folder


@pytest.fixture
def warm_ups(monkeypatch):
    """Record which stage was running when report.warm_up was called."""
    calls = []
    running = []
    original_stage = pipeline._stage

    def tracking_stage(ctx, stage, *args):
        running.append(stage.NAME)
        try:
            return original_stage(ctx, stage, *args)
        finally:
            running.pop()

    monkeypatch.setattr(pipeline, "_stage", tracking_stage)
    monkeypatch.setattr(report, "warm_up", lambda: calls.append(list(running)))
    return calls


def options(tmp_path, **kwargs):
    return RunOptions(processed_root=tmp_path / "processed", reports_root=tmp_path / "reports", report_worker=False, **kwargs)


def test_report_is_warmed_up_while_check_runs_and_not_on_a_no_op_rerun(experiment, tmp_path, warm_ups):
    assert run_experiment(experiment, options(tmp_path)).ran[-2:] == ["check", "report"]
    assert warm_ups == [["check"]]
    assert run_experiment(experiment, options(tmp_path)).ran == []
    assert warm_ups == [["check"]]  # nothing ran: nothing imported


def test_no_warm_up_of_a_stage_that_is_not_asked_for(experiment, tmp_path, warm_ups):
    run_experiment(experiment, options(tmp_path), until="check")
    assert warm_ups == []


def test_a_failing_warm_up_does_not_fail_the_run(experiment, tmp_path, monkeypatch):
    def broken():
        raise ImportError("no such module")

    monkeypatch.setattr(report, "warm_up", broken)
    assert run_experiment(experiment, options(tmp_path)).ran[-1] == "report"
    assert (tmp_path / "reports" / "exp" / "report.html").is_file()


def test_the_warm_up_thread_has_ended_before_the_next_stage(experiment, tmp_path, monkeypatch):
    import threading

    alive = []
    original_run = report.run

    def checking_run(ctx):
        alive.append([t.name for t in threading.enumerate() if t.name.startswith("background-warm_up")])
        return original_run(ctx)

    monkeypatch.setattr(report, "run", checking_run)
    run_experiment(experiment, options(tmp_path))
    assert alive == [[]]


def test_warm_up_imports_what_the_report_draws_with():
    report.warm_up()
    import sys

    assert {*report.DRAWING_MODULES, *report.READING_MODULES} <= set(sys.modules)
