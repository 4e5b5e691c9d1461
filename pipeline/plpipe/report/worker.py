"""Part of a report's work in a forked child process, redone here if the child fails.

The report stage is single-threaded Python (matplotlib), and a machine has a
second core. Once the report's digest is built (:mod:`plpipe.report.digest`:
envelopes and sums, a few hundred kilobytes whatever the log's length),
:func:`start` forks a child that runs one share of the work on the same data
(copy-on-write: nothing is pickled but the child's result) while the parent
runs the other share; :func:`finish` then collects the child's result.

Whatever goes wrong in the child (fork refused, an exception, the child
killed or hung) the parent runs the same work itself, so the output is the
same either way and an error surfaces in the parent, raised by the same code
with its own type and message. A child never outlives its use: it is reaped
(killed first if it is still running) before :func:`finish` returns, even
on KeyboardInterrupt; :func:`stop` kills and reaps it when the parent fails
before it gets there. A parent killed outright (``kill -9``) reaps nothing:
the child then gets SIGKILL from the kernel (``PR_SET_PDEATHSIG``), so it
neither keeps running nor keeps the experiment's lock, whose descriptor it
inherited.

Fork without exec is used on Linux only. The child runs Python and numpy
code only (no Arrow: the tables are digested before the fork) and leaves with
``os._exit``, so no exit handler, buffer or lock of the parent runs twice.
"""

from __future__ import annotations

import ctypes
import os
import pickle
import select
import signal
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NoReturn, TypeVar

T = TypeVar("T")

FORK_AVAILABLE = sys.platform.startswith("linux") and hasattr(os, "fork")
MIN_PATIENCE_S = 30.0  # [s] shortest wait for a child before it is taken for hung
PATIENCE_FACTOR = 10.0  # a child may take this many times the parent's own share of the work [1]
ORPHAN_ALARM_S = 3600  # [s] a child still alive this long ends itself (its parent died without reaping it)
CHUNK_BYTES = 1 << 20  # pipe read size [B]
PR_SET_PDEATHSIG = 1  # prctl option (linux/prctl.h): the signal a process gets when its parent dies


@dataclass(frozen=True)
class Worker:
    """A forked child computing one result.

    Attributes
    ----------
    pid : int
        Process id of the child.
    pipe : int
        Read end of the pipe the child writes its pickled result to.
    """

    pid: int
    pipe: int


def _die_with_parent(parent: int) -> None:
    """Have the kernel kill this process when its parent dies; leave now if the parent is already gone."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0 or os.getppid() != parent:
        os._exit(1)  # no safety net, or the parent died before it was set: the parent (if any) redoes the work


def _child(work: Callable[[], Any], pipe: int, parent: int) -> NoReturn:
    """Run ``work`` in the child, send its pickled result, leave without running the parent's exit handlers."""
    status = 1
    try:
        _die_with_parent(parent)
        signal.alarm(ORPHAN_ALARM_S)  # default action of SIGALRM: terminate
        payload = pickle.dumps(work(), protocol=pickle.HIGHEST_PROTOCOL)
        with os.fdopen(pipe, "wb") as stream:
            stream.write(payload)
        status = 0
    except BaseException:  # anything, KeyboardInterrupt included: the parent redoes the work and raises the error
        pass
    finally:
        os._exit(status)


def start(work: Callable[[], Any]) -> Worker | None:
    """Fork a child that runs ``work()``; None where forking is not possible (then run it with :func:`finish`)."""
    if not FORK_AVAILABLE:
        return None
    read_end, write_end = os.pipe()
    parent = os.getpid()
    try:
        with warnings.catch_warnings():
            # Python >= 3.12 warns when a process with native threads forks; the only ones here are
            # Arrow's idle readers, which the child never uses (Arrow resets its pools in a child anyway)
            warnings.filterwarnings("ignore", message=r".*multi-threaded.*fork", category=DeprecationWarning)
            pid = os.fork()
    except OSError:  # e.g. not enough memory for the child's page tables
        os.close(read_end)
        os.close(write_end)
        return None
    if pid == 0:
        os.close(read_end)
        _child(work, write_end, parent)
    os.close(write_end)
    return Worker(pid, read_end)


def _read_to_end(pipe: int, patience_s: float) -> bytes | None:
    """Everything written to ``pipe`` until the writer closes it, or None if that takes longer than ``patience_s``."""
    deadline = time.monotonic() + patience_s
    chunks = []
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not select.select([pipe], [], [], remaining)[0]:
            return None
        chunk = os.read(pipe, CHUNK_BYTES)
        if not chunk:  # end of file: the child closed the pipe or died
            return b"".join(chunks)
        chunks.append(chunk)


def _reap(pid: int, kill: bool) -> int:
    """Wait for the child (killing it first if asked); its exit code (negative: killed by that signal)."""
    if kill:
        os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


def stop(worker: Worker | None) -> None:
    """Kill and reap a child whose result is no longer wanted (the parent failed in its own share)."""
    if worker is not None:
        os.close(worker.pipe)
        _reap(worker.pid, kill=True)


def finish(worker: Worker | None, work: Callable[[], T], own_seconds: float) -> T:
    """The child's result of ``work``, or ``work()`` run here if there is no child or it failed.

    Parameters
    ----------
    worker : Worker or None
        What :func:`start` returned for ``work``.
    work : callable
        The same work, to run here when the child did not deliver.
    own_seconds : float
        Time the parent took for its own share [s]: the child gets
        ``max(MIN_PATIENCE_S, PATIENCE_FACTOR * own_seconds)`` from now before it
        is taken for hung, killed, and its work redone here.
    """
    if worker is None:
        return work()
    payload = None
    try:
        payload = _read_to_end(worker.pipe, max(MIN_PATIENCE_S, PATIENCE_FACTOR * own_seconds))
    finally:
        os.close(worker.pipe)
        exit_code = _reap(worker.pid, kill=payload is None)
    if exit_code != 0 or not payload:
        return work()
    return pickle.loads(payload)  # written by our own child
