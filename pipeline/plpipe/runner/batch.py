"""Batch reprocessing of every experiment under a folder, in parallel, cached.

The unit of work is :func:`process_experiment`, a plain function of
(folder, options) returning a plain dict, mapped over local processes here
and over a Dask cluster by :mod:`plpipe.runner.dask_batch`.
"""

from __future__ import annotations

import functools
import json
import os
import time
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from plpipe import __version__
from plpipe.core.verdict import Verdict
from plpipe.errors import ConfigError, PlpipeError
from plpipe.io.atomic import atomic_write_text
from plpipe.io.config import CONFIG_NAME
from plpipe.io.experiment import RunOptions, output_subpath
from plpipe.runner.guard import SUMMARY_NAME, refuse_overlaps
from plpipe.runner.pipeline import run_experiment
from plpipe.stages import check, report


def find_experiments(raw_root: Path) -> list[Path]:
    """Every folder under ``raw_root`` (itself included) holding an experiment.toml, sorted."""
    root = Path(raw_root)
    return sorted(p.parent for p in root.rglob(CONFIG_NAME) if not any(part.startswith(".") for part in p.relative_to(root).parts))


def _check_summary(document: dict[str, Any]) -> dict[str, Any]:
    """The verdict, its reasons, the warnings and the Table III part of check.json that the index and monitoring need."""
    return {
        "verdict": document["verdict"],
        "passed": document["passed"],
        "reasons": document["reasons"],
        "warnings": document["warnings"],
        "suspects": document["consistency"]["suspects"],
        "true_range_m": document["true_range_m"],
        "systems": {
            name: {k: entry[k] for k in ("mean_y_before_m", "mean_y_after_m", "inside_before", "inside_after")}
            for name, entry in document["systems"].items()
        },
    }


def process_experiment(folder: str | Path, options: RunOptions) -> dict[str, Any]:
    """Bring one experiment up to date; never raises (a failure is reported in the result).

    Returns
    -------
    dict
        ``experiment``, ``folder``, ``status`` ("ok" or "failed"), ``error``
        (one line), ``ran`` (stages that ran), ``waited_for_lock``,
        ``seconds``, and for a good run ``check`` and ``report``.
    """
    folder = Path(folder)
    started = time.perf_counter()
    waited = []
    result: dict[str, Any] = {"experiment": _label(folder, options.raw_root), "folder": str(folder), "status": "ok", "error": None, "ran": []}
    try:
        run = run_experiment(folder, options, on_wait=lambda: waited.append(True))
        result["ran"] = run.ran
        result["reasons"] = {s.name: s.reason for s in run.stages}
        if not options.dry_run:
            result["check"] = _check_summary(check.load(run.context))
            result["report"] = str(run.context.reports / report.OUTPUT)
    except PlpipeError as error:
        result.update(status="failed", error=str(error))
    except Exception as error:  # a bug must not stop the other experiments
        last = traceback.extract_tb(error.__traceback__)[-1]
        result.update(status="failed", error=f"internal error {type(error).__name__}: {error} ({Path(last.filename).name}:{last.lineno})")
    result["waited_for_lock"] = bool(waited)
    result["seconds"] = round(time.perf_counter() - started, 3)
    return result


def _nested(folders: list[Path], raw_root: Path | None) -> dict[str, dict[str, Any]]:
    """Failures for experiment folders inside another one: their outputs would land inside the other's."""
    resolved = {folder.resolve(): folder for folder in folders}
    nested = {}
    for path, folder in resolved.items():
        outer = next((resolved[p] for p in path.parents if p in resolved), None)
        if outer is not None:
            error = f"{folder}: is inside the experiment folder {outer}, so its outputs would be inside that one's; move it beside it"
            nested[str(folder)] = failed_result(folder, error, raw_root)
    return nested


def _label(folder: Path, raw_root: Path | None) -> str:
    """The experiment's name in results: its path below the raw root, or its folder's name."""
    try:
        return output_subpath(folder, raw_root).as_posix()
    except ConfigError:
        return folder.name


def failed_result(folder: Path, error: str, raw_root: Path | None) -> dict[str, Any]:
    """The result of an experiment that could not be processed (outside :func:`process_experiment`)."""
    return {"experiment": _label(folder, raw_root), "folder": str(folder), "status": "failed", "error": error, "ran": [], "waited_for_lock": False, "seconds": 0.0}


ResultSource = Callable[[list[Path], RunOptions], Iterator[dict[str, Any]]]


def run_batch(
    folders: list[Path],
    options: RunOptions,
    jobs: int,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    source: ResultSource | None = None,
) -> list[dict[str, Any]]:
    """Process every folder; results in folder order, each passed to ``on_result`` as it comes.

    ``source`` yields the results of the folders in any order (default: on
    ``jobs`` local processes; :func:`plpipe.runner.dask_batch.cluster_results`
    runs them on a Dask cluster). Folders nested inside another experiment
    folder are not processed and are reported as failed.

    Raises
    ------
    OutputError
        An output root overlaps one of the folders (nothing is written then).
    """
    refuse_overlaps(folders, options)
    results = _nested(folders, options.raw_root)
    for item in results.values():
        if on_result is not None:
            on_result(item)
    todo = [f for f in folders if str(f) not in results]
    for item in (source or functools.partial(local_results, jobs=jobs))(todo, options) if todo else ():
        results[item["folder"]] = item
        if on_result is not None:
            on_result(item)
    return [results[str(f)] for f in folders]


def local_results(folders: list[Path], options: RunOptions, jobs: int) -> Iterator[dict[str, Any]]:
    """Results of :func:`process_experiment` on ``jobs`` local processes, as they complete."""
    if jobs <= 1 or len(folders) <= 1:
        yield from (process_experiment(f, options) for f in folders)
        return
    options = replace(options, report_worker=False)  # the processes fill the cores: a forked report worker would only compete
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(process_experiment, f, options) for f in folders]
        for future in as_completed(futures):
            yield future.result()


def default_jobs() -> int:
    """The number of cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def batch_summary(
    results: list[dict[str, Any]], raw_root: Path, options: RunOptions, seconds: float, scheduler: str | None = None
) -> dict[str, Any]:
    """The document of ``processed/batch-summary.json``, for monitoring (``scheduler``: the Dask cluster's address, if any)."""
    failed = [r for r in results if r["status"] != "ok"]
    document = {
        "plpipe_version": __version__,
        "finished_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "raw_root": str(raw_root),
        "scheduler": scheduler,
        "options": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(options).items()},
        "seconds": round(seconds, 3),
        "experiments": len(results),
        "succeeded": len(results) - len(failed),
        "failed": len(failed),
        "checks_failed": sum(1 for r in results if r.get("check") and not r["check"]["passed"]),
        "verdicts": {verdict.value: sum(1 for r in results if r.get("check", {}).get("verdict") == verdict.value) for verdict in Verdict},
        "warnings": sum(len(r["check"]["warnings"]) for r in results if r.get("check")),
        "results": results,
    }
    return document


def write_summary(document: dict[str, Any], options: RunOptions) -> Path:
    """Write the batch summary atomically; return its path."""
    target = Path(options.processed_root) / SUMMARY_NAME
    atomic_write_text(target, json.dumps(document, indent=2) + "\n")
    return target
