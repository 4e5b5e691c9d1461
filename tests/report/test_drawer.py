"""The drawing child forked early: it renders what the parent would; gone, failing or hung, the parent renders."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time

import pytest
from plpipe.errors import InputError
from plpipe.report import drawer, worker
from plpipe.report.html import render_report

from tests.helpers.outputs import differences, snapshot

pytestmark = pytest.mark.skipif(not worker.FORK_AVAILABLE, reason="fork without exec is used on Linux only")
PARENT = os.getpid()


def no_children_left() -> bool:
    """This process has no child, not even a zombie."""
    with pytest.raises(ChildProcessError):
        os.waitpid(-1, os.WNOHANG)
    return True


@pytest.fixture
def inputs(make_inputs):
    return make_inputs()


def test_the_child_renders_the_report_the_parent_would(inputs, tmp_path):
    ahead = drawer.start()
    assert ahead is not None
    assert drawer.render(ahead, inputs, tmp_path / "child", parallel=True) == tmp_path / "child" / "report.html"
    render_report(inputs, tmp_path / "here", parallel=False)
    assert differences(snapshot(tmp_path / "child"), snapshot(tmp_path / "here")) == []
    assert no_children_left()


@pytest.mark.parametrize("failure", ["exit", "error", "hang"])
def test_a_child_that_fails_or_hangs_means_the_report_is_rendered_here(inputs, tmp_path, monkeypatch, failure):
    def serve(jobs, parents_end):
        if failure == "exit":
            os._exit(3)
        if failure == "error":
            raise InputError("no figure", where="figures")
        time.sleep(60)

    monkeypatch.setattr(drawer, "_serve", serve)
    monkeypatch.setattr(worker, "MIN_PATIENCE_S", 0.3)
    ahead = drawer.start()
    report = drawer.render(ahead, inputs, tmp_path / "out", parallel=False)
    assert report.is_file() and (tmp_path / "out" / "figures").is_dir()
    assert no_children_left()


def test_a_child_that_does_not_take_its_job_is_stopped(inputs, tmp_path, monkeypatch):
    monkeypatch.setattr(drawer, "_serve", lambda jobs, parents_end: time.sleep(60))
    monkeypatch.setattr(drawer, "JOB_PATIENCE_S", 0.3)
    monkeypatch.setattr(drawer, "JOB_PIPE_BYTES", 4096)  # the pipe fills up: the parent waits for a reader that never reads
    ahead = drawer.start()
    started = time.monotonic()
    assert drawer.render(ahead, inputs, tmp_path / "out", parallel=False).is_file()
    assert time.monotonic() - started < worker.MIN_PATIENCE_S  # not the result's patience: the job's
    assert no_children_left()


def test_sending_to_a_dead_child_fails_and_closes_the_pipe():
    read_end, write_end = os.pipe()
    os.close(read_end)
    assert not drawer._send(write_end, b"x" * 10, patience_s=1.0)
    with pytest.raises(OSError):
        os.fstat(write_end)


def test_a_child_without_a_job_is_killed_and_reaped():
    ahead = drawer.start()
    drawer.stop(ahead)
    assert no_children_left()
    drawer.stop(None)


@pytest.mark.parametrize("arrived", [False, True])
def test_the_child_builds_skeletons_only_while_its_job_has_not_arrived(monkeypatch, arrived):
    import threading
    import types

    compiled = []
    page = types.SimpleNamespace(page_template=lambda: compiled.append(threading.current_thread().name))
    monkeypatch.setattr(drawer, "import_drawing", lambda: page)
    event = threading.Event()
    if arrived:
        event.set()
    from plpipe.io.overlap import Background

    built = []

    def prebuilding(style, layouts, stopped):
        built.append((layouts, stopped(), os.sched_getscheduler(threading.get_native_id())))
        return len(layouts)

    monkeypatch.setattr("plpipe.report.skeleton.prebuild", prebuilding)
    layouts = ["fig9", "fig10"]
    assert Background(drawer._import_meekly, event, lambda: layouts).result() is page  # in a thread: it lowers its own priority
    assert built == ([] if arrived else [(layouts, False, os.SCHED_IDLE)])  # skeletons built on idle cores only
    assert compiled == ([] if arrived else ["background-_import_meekly"])


def test_without_fork_the_report_is_rendered_here(inputs, tmp_path, monkeypatch):
    monkeypatch.setattr(worker, "FORK_AVAILABLE", False)
    assert drawer.start() is None
    assert drawer.render(None, inputs, tmp_path, parallel=True).is_file()


RUN = """
import json, sys
from pathlib import Path
from plpipe.io.experiment import RunOptions
from plpipe.runner.pipeline import run_experiment
from plpipe.stages import bias, report

root, folder, failing = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
if failing == "bias":
    bias.run = lambda ctx: (_ for _ in ()).throw(RuntimeError("bias failed"))
if failing == "digest":
    report._digest = lambda ctx: (_ for _ in ()).throw(RuntimeError("digest failed"))
options = RunOptions(processed_root=root / "processed", reports_root=root / "reports", report_worker=failing != "no worker")
try:
    ran, error = run_experiment(folder, options).ran, None
except RuntimeError as exc:
    ran, error = None, str(exc)
import os
try:
    os.waitpid(-1, os.WNOHANG)
    children = True
except ChildProcessError:
    children = False
print(json.dumps({"ran": ran, "error": error, "matplotlib": "matplotlib" in sys.modules, "children": children,
                  "pending": len(report._ahead)}))
"""


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    from plpipe.simulate.writer import simulate_experiment

    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=4, duration_s=2.0, rate_hz=100.0)


def _run(simulated, root, failing=""):
    script = textwrap.dedent(RUN)
    completed = subprocess.run([sys.executable, "-c", script, str(root), str(simulated), failing],
                               capture_output=True, text=True, check=True, timeout=120)
    return json.loads(completed.stdout.splitlines()[-1])


@pytest.mark.parametrize("worker_on", [True, False])
def test_a_run_draws_its_report_in_the_child_and_never_imports_matplotlib(simulated, tmp_path, worker_on):
    """Unless its processes fill the cores (a batch: report_worker off): then it draws the report itself."""
    outcome = _run(simulated, tmp_path, "" if worker_on else "no worker")
    assert outcome["ran"][-1] == "report" and outcome["error"] is None
    assert outcome["matplotlib"] is not worker_on  # with the worker on, the child drew every figure
    assert not outcome["children"] and outcome["pending"] == 0
    assert (tmp_path / "reports" / "exp" / "figures" / "fig9_y_before.pdf").is_file()


@pytest.mark.parametrize("failing", ["bias", "digest"])
def test_a_run_that_fails_before_drawing_leaves_no_child(simulated, tmp_path, failing):
    outcome = _run(simulated, tmp_path, failing)
    assert outcome["error"] == f"{failing} failed"
    assert not outcome["children"] and outcome["pending"] == 0
