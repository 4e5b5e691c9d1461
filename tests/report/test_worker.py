"""Forked worker: its result comes back; a failed, dead or hung worker's work is redone here and its error raised."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
from plpipe.errors import InputError
from plpipe.report import worker

pytestmark = pytest.mark.skipif(not worker.FORK_AVAILABLE, reason="fork without exec is used on Linux only")
PARENT = os.getpid()


def reaped(pid: int) -> bool:
    """The process no longer exists, not even as a zombie."""
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)
    return True


def where_and_sum(values: np.ndarray) -> tuple[int, float]:
    return os.getpid(), float(np.sum(values))


def test_the_child_computes_on_the_parents_data_and_sends_the_result():
    values = np.random.default_rng(0).normal(size=100_000)
    child = worker.start(lambda: where_and_sum(values))
    assert child is not None and child.pid != PARENT
    pid, total = worker.finish(child, lambda: where_and_sum(values), own_seconds=0.0)
    assert pid == child.pid
    assert total == float(np.sum(values))  # same data, same code: the same number to the last bit
    assert reaped(child.pid)


def test_an_error_in_the_child_is_raised_here_by_the_same_work():
    def work():
        raise InputError("bad figure", where="figures")

    child = worker.start(work)
    with pytest.raises(InputError, match="figures: bad figure"):
        worker.finish(child, work, own_seconds=0.0)
    assert reaped(child.pid)


@pytest.mark.parametrize("death", ["exit", "kill"])
def test_a_dead_child_means_the_work_is_done_here(death):
    def work():
        if os.getpid() != PARENT:  # the child dies before it sends anything
            if death == "exit":
                os._exit(3)
            os.kill(os.getpid(), signal.SIGKILL)
        return os.getpid()

    child = worker.start(work)
    assert worker.finish(child, work, own_seconds=0.0) == PARENT
    assert reaped(child.pid)


def test_a_hung_child_is_killed_and_its_work_done_here(monkeypatch):
    monkeypatch.setattr(worker, "MIN_PATIENCE_S", 0.2)

    def work():
        if os.getpid() != PARENT:
            time.sleep(60)
        return "here"

    child = worker.start(work)
    assert worker.finish(child, work, own_seconds=0.0) == "here"
    assert reaped(child.pid)


def test_an_interrupted_wait_kills_and_reaps_the_child(monkeypatch):
    def interrupted(*args):
        raise KeyboardInterrupt

    child = worker.start(lambda: time.sleep(60))
    monkeypatch.setattr(worker.select, "select", interrupted)
    with pytest.raises(KeyboardInterrupt):
        worker.finish(child, lambda: None, own_seconds=0.0)
    assert reaped(child.pid)


def test_without_fork_the_work_runs_here(monkeypatch):
    monkeypatch.setattr(worker, "FORK_AVAILABLE", False)
    assert worker.start(os.getpid) is None
    assert worker.finish(None, os.getpid, own_seconds=0.0) == PARENT


def test_a_refused_fork_means_no_worker_and_no_leaked_pipe(monkeypatch):
    def refused():
        raise OSError(12, "Cannot allocate memory")

    monkeypatch.setattr(worker.os, "fork", refused)
    before = len(os.listdir("/proc/self/fd"))
    assert worker.start(os.getpid) is None
    assert len(os.listdir("/proc/self/fd")) == before


def test_a_child_no_longer_wanted_is_killed_and_reaped():
    child = worker.start(lambda: time.sleep(60))
    worker.stop(child)
    assert reaped(child.pid)
    worker.stop(None)  # nothing forked: nothing to do


ORPHANED = """
import sys, time
from pathlib import Path
from plpipe.report import worker
from plpipe.runner.lock import experiment_lock

with experiment_lock(Path(sys.argv[1])):  # the report stage runs under the experiment's lock
    child = worker.start(lambda: time.sleep(600))  # a share of the figures that takes long
    print(child.pid, flush=True)
    time.sleep(600)
"""


def gone(pid: int) -> bool:
    """The process has ended (absent, or a zombie its new parent has not reaped yet)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_the_child_dies_with_a_killed_parent_and_frees_the_lock(tmp_path):
    import fcntl
    import subprocess
    import sys

    from plpipe.runner.lock import LOCK_NAME

    parent = subprocess.Popen([sys.executable, "-c", ORPHANED, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    assert not gone(child)
    parent.kill()  # kill -9 of the main process: it reaps nothing
    parent.wait()
    deadline = time.monotonic() + 10.0
    while not gone(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    survived = not gone(child)
    if survived:
        os.kill(child, signal.SIGKILL)  # leave no orphan behind when the test fails
    assert not survived
    with open(tmp_path / LOCK_NAME, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises BlockingIOError if anything still holds it
