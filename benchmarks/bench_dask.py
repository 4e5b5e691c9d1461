"""The batch through Dask (issue 13): a local two-worker cluster against ``plpipe batch --jobs 2``.

The scheduler and the two workers (one thread each, as ``--jobs 2`` has two
processes) are started before the clock runs and are the same for both
measurements; what is timed is ``plpipe batch --scheduler ADDRESS`` as a
separate process: connecting, the workers' check of the shared paths, the
tasks, the summary and the index. Run from scratch, then a no-op rerun, on
the inputs of the local batch.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks.measure import Measurement, peak_command, run_measured

DASK_WORKERS = 2
ALLOWED_FAILURES = 3  # Dask's default


def dask_available() -> bool:
    """Whether ``distributed`` (the extra plpipe[dask]) is installed."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def measure_dask_batch(raw_root: Path, work: Path, outcome: Callable[[Measurement, Path], dict[str, Any]]) -> dict[str, Any]:
    """``plpipe batch --scheduler`` on a local cluster of DASK_WORKERS workers: from scratch, then a no-op rerun.

    Parameters
    ----------
    raw_root : Path
        The batch's experiments.
    work : Path
        Where processed/ and reports/ go (emptied first and afterwards).
    outcome : callable
        Summarises one measurement, given the batch summary's path.
    """
    from tests.helpers.cluster import start_cluster

    shutil.rmtree(work, ignore_errors=True)
    with tempfile.TemporaryDirectory(prefix="plpipe-bench-dask-") as logs:
        cluster = start_cluster(Path(logs), DASK_WORKERS, ALLOWED_FAILURES)
        try:
            command = peak_command(
                "plpipe", "batch", str(raw_root), "--scheduler", cluster.address,
                "--processed", str(work / "processed"), "--reports", str(work / "reports"), "-q",
            )
            results = {key: outcome(run_measured(command), work / "processed" / "batch-summary.json") for key in ("from_scratch", "noop")}
        finally:
            cluster.stop()
    shutil.rmtree(work, ignore_errors=True)
    return {"workers": DASK_WORKERS, **results}
