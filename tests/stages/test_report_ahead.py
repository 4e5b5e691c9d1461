"""The report's tables are read in a thread while the check stage runs, and taken only while they still hold."""

import os
import threading

import pytest
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext
from plpipe.runner.pipeline import run_experiment
from plpipe.simulate.writer import simulate_experiment
from plpipe.stages import check, positions, report

from tests.helpers.outputs import differences, snapshot


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=6, duration_s=2.0, rate_hz=200.0)


def _background(thread):
    return thread is not threading.main_thread()


def _options(root, worker=True):
    return RunOptions(processed_root=root / "processed", reports_root=root / "reports", report_worker=worker)


@pytest.fixture
def reads(monkeypatch):
    """Every read of the report's tables: the thread it ran in, and whether check.json existed then."""
    seen = []
    original = report._read_tables

    def noting(ctx, *args):
        seen.append((threading.current_thread(), (ctx.processed / check.OUTPUT).exists()))
        return original(ctx, *args)

    monkeypatch.setattr(report, "_read_tables", noting)
    monkeypatch.setattr(report, "draw_ahead", lambda ctx: None)  # no drawing child forked by the test process
    return seen


def test_a_run_reads_the_report_tables_once_while_check_runs_with_the_same_report(simulated, tmp_path, reads, monkeypatch):
    assert run_experiment(simulated, _options(tmp_path / "ahead")).ran[-2:] == ["check", "report"]
    assert [(_background(t), exists) for t, exists in reads] == [(True, False)]  # in the thread, before check.json was written
    assert report._tables_ahead == {} and not reads[0][0].is_alive()
    monkeypatch.setattr(report, "digest_ahead", lambda ctx: None)
    run_experiment(simulated, _options(tmp_path / "after"))
    assert [(_background(t), exists) for t, exists in reads[1:]] == [(False, True)]
    assert differences(snapshot(tmp_path / "ahead"), snapshot(tmp_path / "after")) == []


def test_a_batch_process_reads_them_in_the_report_stage(simulated, tmp_path, reads):
    """report_worker off: the batch's processes fill the cores, no thread is started."""
    run_experiment(simulated, _options(tmp_path, worker=False))
    assert [(_background(t), exists) for t, exists in reads] == [(False, True)]


@pytest.fixture
def done(simulated, tmp_path):
    """A processed experiment and its context, the report's tables about to be read ahead."""
    run_experiment(simulated, _options(tmp_path))
    return StageContext(load_config(simulated), _options(tmp_path))


def _documents(ctx):
    return tuple(s.name for s in ctx.config.systems), report._rls_diagnostics(ctx)


def test_tables_read_ahead_are_taken_while_their_files_are_unchanged(done, reads):
    report.digest_ahead(done)
    tables = report._tables(done, *_documents(done))
    assert len(reads) == 1 and report._tables_ahead == {}
    assert tables.systems == _documents(done)[0]


@pytest.mark.parametrize("change", ["file", "systems"])
def test_tables_read_ahead_for_other_files_or_systems_are_read_again(done, reads, change):
    report.digest_ahead(done)
    systems, diagnostics = _documents(done)
    if change == "file":
        target = done.processed / positions.OUTPUT
        stat = target.stat()
        os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))  # as a stage rewriting it would
    else:
        systems = systems[:-1]
    tables = report._tables(done, systems, diagnostics)
    assert [_background(thread) for thread, _ in reads] == [True, False]
    assert tables.systems == systems and report._tables_ahead == {}


def test_a_run_that_ends_before_its_report_stops_the_reading(done, reads):
    report.digest_ahead(done)
    ahead = report._tables_ahead[done.processed]
    report.cancel_ahead(done)
    assert report._tables_ahead == {} and ahead.stop.is_set()
    assert len(reads) == 1 and not reads[0][0].is_alive()


def test_a_failing_check_stage_leaves_no_reading_behind(simulated, tmp_path, reads, monkeypatch):
    def failing(ctx):
        raise RuntimeError("check failed")

    monkeypatch.setattr(check, "run", failing)
    with pytest.raises(RuntimeError, match="check failed"):
        run_experiment(simulated, _options(tmp_path))
    assert report._tables_ahead == {}
    assert [_background(thread) for thread, _ in reads] == [True] and not reads[0][0].is_alive()
