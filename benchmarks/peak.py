"""Peak resident set of a process, measured by the process itself.

``getrusage``/``wait4`` cannot be used for a child: on Linux ``exec`` folds
the high-water mark of the parent's address space into the child's
``ru_maxrss``, so every child would report at least the suite's own
resident set. ``VmHWM`` in /proc/self/status is the high-water mark of the
process's own address space since its ``exec``: the true peak.

``python -m benchmarks.peak MODULE ARGS...`` runs MODULE as
``python -m MODULE ARGS...`` would and, on exit, writes this process's peak
(and that of the largest child it waited for, e.g. a process pool's forked
workers) as JSON to the file named by the environment variable PEAK_FILE_ENV.
"""

from __future__ import annotations

import json
import os
import resource
import runpy
import sys
from pathlib import Path

PEAK_FILE_ENV = "PLPIPE_BENCH_PEAK_FILE"
BYTES_PER_KIB = 1024  # VmHWM and ru_maxrss are in KiB
BYTES_PER_MB = 1e6


def peak_rss_mb() -> float:
    """This process's peak resident set since its exec (VmHWM) [MB]."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * BYTES_PER_KIB / BYTES_PER_MB
    raise RuntimeError("no VmHWM in /proc/self/status (Linux only)")


def children_peak_rss_mb() -> float:
    """Peak resident set of the largest child waited for [MB]; forked (not exec'ed) children report their own."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * BYTES_PER_KIB / BYTES_PER_MB


def write_peak(path: str | Path) -> None:
    """Write ``{"self_mb": ..., "children_mb": ...}`` to ``path``."""
    Path(path).write_text(json.dumps({"self_mb": peak_rss_mb(), "children_mb": children_peak_rss_mb()}))


def _record() -> None:
    if os.environ.get(PEAK_FILE_ENV):
        write_peak(os.environ[PEAK_FILE_ENV])


def main() -> None:
    """Run ``sys.argv[1]`` as the main module with the remaining arguments; record the peak on exit.

    Also when the module leaves through ``os._exit`` (``plpipe`` does, see
    :func:`plpipe.cli.entry`): the peak is written just before (by this
    process only, not by the children it forks, which leave that way too).
    """
    module = sys.argv[1]
    sys.argv = sys.argv[1:]
    leave, me = os._exit, os.getpid()

    def record_and_leave(status: int) -> None:
        if os.getpid() == me:  # not a forked child
            _record()
        leave(status)

    os._exit = record_and_leave  # type: ignore[assignment]
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    finally:
        os._exit = leave
        _record()


if __name__ == "__main__":
    main()
