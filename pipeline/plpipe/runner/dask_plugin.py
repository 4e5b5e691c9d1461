"""The Dask worker plugin of ``plpipe batch --scheduler``: the workers' statistical profiler paused while the batch runs.

A Dask worker samples the stack of every running task (by default every
10 ms, ``distributed.worker.profile.interval``) for its dashboard. An
experiment is seconds to hours of Python (the report's matplotlib figures
have deep stacks), and walking those stacks a hundred times a second, with
the GIL taken from the task each time, cost a worker 5 to 7 % of its CPU on
plpipe's benchmark batch (measured: process CPU time per experiment, on a
worker against a local process, profiler on and off). plpipe registers
:class:`PausedProfiler` for the batch: every worker, including one that
joins later, stops its sampling, and starts it again when the batch
unregisters the plugin at its end (or when the worker closes). Only the
dashboard's profile page misses the batch; nothing else on the worker
changes.

This module imports ``distributed`` and is imported only by
:mod:`plpipe.runner.dask_batch` once it knows Dask is installed (and by the
workers, when they unpickle the plugin).
"""

from __future__ import annotations

from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

PROFILER_CALLBACKS = ("profile", "profile-cycle")  # a worker's periodic callbacks that sample and roll its profile
PLUGIN_NAME = "plpipe-paused-profiler"


class PausedProfiler(WorkerPlugin):
    """Stops a worker's profile sampling on setup; starts it again on teardown.

    The callbacks are taken out of ``worker.periodic_callbacks`` (not only
    stopped), so that a worker that joins after the plugin was registered,
    whose plugins are set up before its periodic callbacks start, does not
    start them either.
    """

    idempotent = False  # a second batch's registration replaces the first's: teardown, then setup again

    def __init__(self) -> None:
        self.paused: dict[str, Any] = {}

    def setup(self, worker: Any) -> None:
        for name in PROFILER_CALLBACKS:
            callback = worker.periodic_callbacks.pop(name, None)
            if callback is not None:
                callback.stop()
                self.paused[name] = callback

    def teardown(self, worker: Any) -> None:
        for name, callback in self.paused.items():
            worker.periodic_callbacks[name] = callback
            callback.start()
        self.paused = {}
