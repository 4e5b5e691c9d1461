"""The report drawn by a process forked when the run starts, which imports the drawing code meanwhile.

Importing matplotlib and the report's drawing modules takes about 0.5 s of
one core, more than reading a 1M-sample experiment's digest, so the report
stage waited for it. In a ``plpipe run`` that will draw a report,
:func:`start` forks a child when the first stage starts: it imports the
drawing modules while the earlier stages run (they leave the second core
mostly idle), then waits for its job. :func:`render` sends the job (the
digest, a few hundred kilobytes whatever the log's length, pickled through a
pipe) and returns what the child's
:func:`plpipe.report.html.render_report` returned.

The rules of :mod:`plpipe.report.worker` hold: if the child is gone, fails
or hangs, the parent imports the drawing code and renders the report itself,
so the files are the same either way and an error is raised in the parent
by the same code; a child never outlives its use (:func:`stop`), nor its
parent.
"""

from __future__ import annotations

import fcntl
import importlib
import os
import pickle
import select
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from plpipe.io.overlap import Background
from plpipe.report import worker

if TYPE_CHECKING:
    from plpipe.report.digest import ReportDigest
    from plpipe.report.skeleton import Layout

DRAWING_MODULE = "plpipe.report.html"  # the page module; it imports matplotlib, its SVG and PDF backends, the figures
IMPORT_NICENESS = 10  # nice value of the importing thread: it runs on what the stages leave idle [1]
JOB_PATIENCE_S = worker.MIN_PATIENCE_S  # [s] longest wait for the child to take its job (it may still be importing)
F_SETPIPE_SZ = 1031  # fcntl command (linux/fcntl.h): the pipe's capacity
JOB_PIPE_BYTES = 1 << 20  # [B] capacity asked for, so the job is usually written at once (Linux's default limit)


def import_drawing() -> ModuleType:
    """Import the modules that draw the report (matplotlib among them); return the page module."""
    return importlib.import_module(DRAWING_MODULE)


@dataclass(frozen=True)
class Drawer:
    """A forked child that has imported (or is importing) the drawing code and waits for its job.

    Attributes
    ----------
    child : Worker
        The child and the pipe its result comes back through.
    jobs : int
        Write end of the pipe the job goes through.
    """

    child: worker.Worker
    jobs: int


def start(layouts: Callable[[], Sequence[Layout]] = tuple) -> Drawer | None:
    """Fork the drawing child; None where forking is not possible (then :func:`render` draws here).

    ``layouts``, called in the child, gives the layouts of the figures it
    will draw, whose skeletons it builds while it waits (:mod:`plpipe.report.skeleton`).
    """
    read_end, write_end = os.pipe()
    child = worker.start(partial(_serve, read_end, write_end, layouts))
    os.close(read_end)
    if child is None:
        os.close(write_end)
        return None
    try:
        fcntl.fcntl(write_end, F_SETPIPE_SZ, JOB_PIPE_BYTES)
    except OSError:  # a smaller pipe only means the parent waits until the child reads
        pass
    return Drawer(child, write_end)


def _serve(jobs: int, parents_end: int, layouts: Callable[[], Sequence[Layout]]) -> Path:
    """In the child: import (in a thread of low priority) while waiting for the job, then render the report."""
    os.close(parents_end)  # only the parent writes: the end of the job is the end of the pipe
    arrived = threading.Event()
    importing = Background(_import_meekly, arrived, layouts)
    with os.fdopen(jobs, "rb") as stream:
        digest, out_dir, parallel = pickle.loads(stream.read())  # sent by our own parent
    arrived.set()
    return importing.result().render_report(digest, out_dir, parallel=parallel)


def _import_meekly(arrived: threading.Event, layouts: Callable[[], Sequence[Layout]] = tuple) -> ModuleType:
    """:func:`import_drawing` with this thread's priority lowered, so the stages running meanwhile keep their cores.

    On Linux a thread has its own nice value: the thread that renders the
    report afterwards (and the worker it forks) keeps the normal priority.
    Unless the job has ``arrived`` already, the skeletons of the figures in
    ``layouts()`` are then built until it arrives, on idle cores only
    (:func:`plpipe.report.skeleton.prebuild`: about a quarter of drawing
    them, and the first-use costs of matplotlib's figures), and the page
    template is compiled.
    """
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), IMPORT_NICENESS)
    except OSError:  # never for a higher nice value; the import is merely not yielding then
        pass
    page = import_drawing()
    if not arrived.is_set():  # a short run's job may be here already: drawn at once instead
        from plpipe.report.figure_style import REPORT_STYLE
        from plpipe.report.skeleton import prebuild

        _only_when_idle()
        prebuild(REPORT_STYLE, layouts(), arrived.is_set)
        page.page_template()
    return page


def _only_when_idle() -> None:
    """Run this thread only on a core nothing else wants (Linux's SCHED_IDLE): what it does can wait."""
    try:
        os.sched_setscheduler(threading.get_native_id(), os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):  # no such policy here: the thread keeps its nice value
        pass


def _send(pipe: int, payload: bytes, patience_s: float) -> bool:
    """Write ``payload`` to ``pipe`` and close it; False if the child has gone or does not read within ``patience_s``."""
    deadline = time.monotonic() + patience_s
    view = memoryview(payload)
    try:
        os.set_blocking(pipe, False)  # a write takes what fits, so the deadline holds
        while view:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([], [pipe], [], remaining)[1]:
                return False
            try:
                view = view[os.write(pipe, view[: worker.CHUNK_BYTES]) :]
            except BlockingIOError:  # less room than select promised: wait again
                continue
        return True
    except OSError:  # BrokenPipeError: the child died
        return False
    finally:
        os.close(pipe)


def render_here(digest: ReportDigest, out_dir: Path, parallel: bool) -> Path:
    """Render the report in this process (see :func:`plpipe.report.html.render_report`)."""
    return import_drawing().render_report(digest, out_dir, parallel=parallel)


def render(drawer: Drawer | None, digest: ReportDigest, out_dir: Path, parallel: bool) -> Path:
    """Have the drawing child render the report; render it here if there is none or it fails.

    Parameters
    ----------
    drawer : Drawer or None
        What :func:`start` returned.
    digest : ReportDigest
        Everything the report shows.
    out_dir : Path
        ``reports/<experiment>``.
    parallel : bool
        Whether the drawing forks a worker for half of the figures (:mod:`plpipe.report.worker`).

    Returns
    -------
    Path
        ``out_dir/report.html``.
    """
    here: Callable[[], Path] = partial(render_here, digest, out_dir, parallel)
    if drawer is None:
        return here()
    if not _send(drawer.jobs, pickle.dumps((digest, out_dir, parallel), protocol=pickle.HIGHEST_PROTOCOL), JOB_PATIENCE_S):
        worker.stop(drawer.child)
        return here()
    return worker.finish(drawer.child, here, 0.0)


def stop(drawer: Drawer | None) -> None:
    """Kill and reap a drawing child that will get no job (the run ended before its report, or the digest failed)."""
    if drawer is not None:
        os.close(drawer.jobs)
        worker.stop(drawer.child)
