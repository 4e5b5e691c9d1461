"""``plpipe batch --scheduler ADDRESS``: the batch's experiments as tasks on a Dask cluster.

One task per experiment runs :func:`plpipe.runner.batch.process_experiment`
on a worker and returns its plain dict; the results come back as the tasks
complete. Before anything is submitted, every worker is asked whether it
sees the experiment folders and the output roots at the same paths as this
process (a marker file written here must be readable there) and runs the
same plpipe version, so a worker writing to a disk of its own, or computing
with other code, is an error up front rather than missing or different
outputs. The markers stay until the batch ends and every task checks them
again, for workers that join later.

A worker that dies while it processes an experiment (killed, out of memory)
leaves no output that a later run trusts (the experiment's lock dies with
it, temporaries are removed under the lock, and every stage's record is
written last); the scheduler reruns the task on another worker and, after
``distributed.scheduler.allowed-failures`` deaths (Dask's default: 3), gives
up with ``KilledWorker``, which becomes a failed entry of the batch.

While the batch runs, the workers' statistical profiler is paused
(:mod:`plpipe.runner.dask_plugin`: it cost a worker 5 to 7 % of its CPU),
and the results are fetched by the client's event loop as the tasks finish
(``as_completed(..., with_results=True)``), not by one round trip from this
thread per experiment.

Dask is an optional extra (``pip install 'plpipe[dask]'``) imported only here,
only when a scheduler is given.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import os
import secrets
import threading
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any

from plpipe import __version__
from plpipe.errors import ClusterError
from plpipe.io.atomic import atomic_write_text
from plpipe.io.config import CONFIG_NAME
from plpipe.io.experiment import RunOptions
from plpipe.runner.batch import ResultSource, failed_result, process_experiment

INSTALL_HINT = "Dask is not installed: pip install 'plpipe[dask]'"
TASK_RETRIES = 2  # [1] reruns of a task that raised on its worker (a worker's death is counted by the scheduler)
MARKER_PREFIX = ".plpipe-visible-"

_ONE_AT_A_TIME = threading.Lock()  # per worker process: matplotlib and the report's fork are not for threads side by side


def _distributed() -> ModuleType:
    """``dask.distributed``, or a ClusterError saying how to install it."""
    try:
        return importlib.import_module("distributed")
    except ImportError:
        raise ClusterError(INSTALL_HINT, where="--scheduler") from None


def connect(address: str, timeout_s: float) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` with at least one worker.

    Raises
    ------
    ClusterError
        Dask is not installed, the scheduler does not answer within
        ``timeout_s`` or no worker joins it in that time.
    """
    distributed = _distributed()
    try:
        client = distributed.Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        raise ClusterError(f"cannot reach the Dask scheduler within {timeout_s:g} s ({error})", address) from None
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except (OSError, TimeoutError):
        client.close()
        raise ClusterError(f"no Dask worker joined the scheduler within {timeout_s:g} s (start some: dask worker {address})", address) from None
    return client


def shared_options(options: RunOptions) -> RunOptions:
    """The options with absolute roots (a worker's working directory is not this one's), without the forked report worker (a cluster's workers fill their cores)."""
    raw_root = None if options.raw_root is None else Path(options.raw_root).absolute()
    return replace(
        options,
        processed_root=Path(options.processed_root).absolute(),
        reports_root=Path(options.reports_root).absolute(),
        raw_root=raw_root,
        report_worker=False,
    )


def worker_view(folders: list[str], markers: dict[str, str]) -> dict[str, Any]:
    """Run on a worker: its plpipe version, the first folder it cannot see, the first marker it cannot read.

    Parameters
    ----------
    folders : list of str
        Absolute paths of experiment folders (each must hold experiment.toml).
    markers : dict
        Absolute path of each marker file -> the token it must hold.
    """
    unseen = next((f for f in folders if not os.path.isfile(os.path.join(f, CONFIG_NAME))), None)
    unread = None
    for path, token in markers.items():
        try:
            with open(path, encoding="utf-8") as handle:
                if handle.read() == token:
                    continue
        except OSError:
            pass
        unread = os.path.dirname(path)
        break
    return {"version": __version__, "unseen": unseen, "unread": unread}


def _unseen(view: dict[str, Any]) -> str | None:
    """The first folder a worker's view says it cannot see, or None."""
    return view["unseen"] or view["unread"]


def _not_visible(worker: str) -> str:
    return f"not visible at this path on worker {worker}: raw, processed and reports must be on a filesystem every worker shares"


@contextlib.contextmanager
def visibility_markers(options: RunOptions) -> Iterator[dict[str, str]]:
    """A file with a random token in each output root (created if missing) while the batch runs, removed afterwards."""
    roots = [Path(options.processed_root), Path(options.reports_root)]
    token = secrets.token_hex(16)
    paths = [root / f"{MARKER_PREFIX}{token}" for root in roots]
    try:
        for path in paths:
            atomic_write_text(path, token)
        yield {str(path): token for path in paths}
    finally:
        for path in paths:
            path.unlink(missing_ok=True)


def check_workers(client: Any, address: str, folders: list[Path], markers: dict[str, str]) -> None:
    """Refuse a cluster whose workers do not see the folders and markers at the same paths or run another plpipe.

    Raises
    ------
    ClusterError
        Naming the worker and the folder (or the version) that differs.
    """
    answers = client.run(worker_view, [str(f.absolute()) for f in folders], markers, on_error="return")
    for worker, answer in sorted(answers.items()):
        if isinstance(answer, BaseException):
            raise ClusterError(f"worker {worker} cannot run plpipe ({type(answer).__name__}: {answer}); install plpipe {__version__} there", address)
        if answer["version"] != __version__:
            raise ClusterError(f"worker {worker} runs plpipe {answer['version']}, this is {__version__}: install one version everywhere", address)
        if _unseen(answer) is not None:
            raise ClusterError(_not_visible(worker), _unseen(answer))


def run_one(folder: str, options: RunOptions, markers: dict[str, str], version: str) -> dict[str, Any]:
    """The task: :func:`process_experiment`, one at a time in each worker process.

    A worker that joined after :func:`check_workers` is checked here, on the
    same terms: another plpipe version, or a folder or marker it cannot see,
    makes the experiment a failed entry instead of outputs computed by other
    code or written to a disk nobody else sees.
    """
    view = worker_view([folder], markers)
    worker = importlib.import_module("distributed").get_worker().address
    if view["version"] != version:
        return failed_result(Path(folder), f"{folder}: worker {worker} runs plpipe {view['version']}, the batch {version}", options.raw_root)
    if _unseen(view) is not None:
        return failed_result(Path(folder), f"{_unseen(view)}: {_not_visible(worker)}", options.raw_root)
    with _ONE_AT_A_TIME:
        return process_experiment(folder, options)


def _outcome(future: Any, result: Any, folder: Path, options: RunOptions, killed: type[BaseException]) -> dict[str, Any]:
    """The result of one task, or a failed entry saying why the cluster gave none.

    ``result`` is what ``as_completed(..., with_results=True, raise_errors=False)``
    gives with the future: its value when it finished, the (type, exception,
    traceback) of its error, or the CancelledError of a cancelled one.
    """
    if future.status == "finished":
        return {**result, "folder": str(folder)}  # the folder as given here, not the worker's absolute path
    error = result[1] if isinstance(result, tuple) else result
    if isinstance(error, killed):
        tries = getattr(error, "allowed_failures", 0) + 1
        why = f"each of the {tries} Dask workers that took it died (killed, or out of memory); nothing they left half-written is trusted: rerun the batch"
        return failed_result(folder, f"{folder}: {why}", options.raw_root)
    # the cluster lost the task: one failed entry, the others go on
    return failed_result(folder, f"{folder}: the Dask cluster could not run it ({type(error).__name__}: {error})", options.raw_root)


def cluster_results(folders: list[Path], options: RunOptions, client: Any, markers: dict[str, str]) -> Iterator[dict[str, Any]]:
    """Submit one task per folder; yield each result as its task completes."""
    distributed = _distributed()
    shared = shared_options(options)
    batch = secrets.token_hex(4)
    keys = [f"plpipe-{batch}-{i}-{folder.name}" for i, folder in enumerate(folders)]
    futures = client.map(
        run_one, [str(f.absolute()) for f in folders], options=shared, markers=markers, version=__version__,
        key=keys, retries=TASK_RETRIES, pure=False,
    )
    by_key = dict(zip(keys, folders))
    for future, result in distributed.as_completed(futures, with_results=True, raise_errors=False, loop=client.loop):
        yield _outcome(future, result, by_key[future.key], options, distributed.KilledWorker)


@contextlib.contextmanager
def paused_profiler(client: Any) -> Iterator[None]:
    """The workers' profile sampling paused while the block runs (workers joining meanwhile too); resumed after."""
    from plpipe.runner.dask_plugin import PLUGIN_NAME, PausedProfiler

    client.register_plugin(PausedProfiler(), name=PLUGIN_NAME)
    try:
        yield
    finally:
        with contextlib.suppress(OSError, TimeoutError):  # a scheduler gone meanwhile took its plugins with it
            client.unregister_worker_plugin(PLUGIN_NAME)


@contextlib.contextmanager
def cluster_source(address: str, timeout_s: float, folders: list[Path], options: RunOptions) -> Iterator[ResultSource]:
    """Connect to the scheduler, check its workers, and give a result source for :func:`plpipe.runner.batch.run_batch`."""
    client = connect(address, timeout_s)
    try:
        with visibility_markers(shared_options(options)) as markers:
            check_workers(client, address, folders, markers)
            with paused_profiler(client):
                yield functools.partial(cluster_results, client=client, markers=markers)
    finally:
        client.close()
