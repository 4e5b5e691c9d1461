"""Batch reprocessing of every experiment under a folder, in parallel, cached.

The unit of work is :func:`process_experiment`, a plain function of
(folder, options) returning a plain dict: the same batch can later be
mapped over a distributed engine instead of a local process pool.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from plpipe import __version__
from plpipe.errors import PlpipeError
from plpipe.io.atomic import atomic_write_text
from plpipe.io.config import CONFIG_NAME
from plpipe.io.experiment import RunOptions
from plpipe.runner.guard import SUMMARY_NAME, refuse_overlaps
from plpipe.runner.pipeline import run_experiment
from plpipe.stages import check, report


def find_experiments(raw_root: Path) -> list[Path]:
    """Every folder under ``raw_root`` (itself included) holding an experiment.toml, sorted."""
    return sorted(path.parent for path in Path(raw_root).rglob(CONFIG_NAME) if not any(p.startswith(".") for p in path.parts))


def _check_summary(document: dict[str, Any]) -> dict[str, Any]:
    """The Table III part of check.json that the index and monitoring need."""
    return {
        "passed": document["passed"],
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
    result: dict[str, Any] = {"experiment": folder.name, "folder": str(folder), "status": "ok", "error": None, "ran": []}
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


def _name_clashes(folders: list[Path]) -> dict[str, dict[str, Any]]:
    """Failures for folders whose names collide: their outputs would share one folder."""
    by_name: dict[str, list[Path]] = {}
    for folder in folders:
        by_name.setdefault(folder.name, []).append(folder)
    clashes = {}
    for name, group in by_name.items():
        for folder in group if len(group) > 1 else ():
            others = ", ".join(str(f) for f in group if f != folder)
            error = f"{folder}: another experiment folder has the same name ({others}); outputs are named after the folder, rename one"
            clashes[str(folder)] = {"experiment": name, "folder": str(folder), "status": "failed", "error": error, "ran": [], "waited_for_lock": False, "seconds": 0.0}
    return clashes


def run_batch(
    folders: list[Path], options: RunOptions, jobs: int, on_result: Callable[[dict[str, Any]], None] | None = None
) -> list[dict[str, Any]]:
    """Process every folder on ``jobs`` processes; results in folder order.

    Folders whose names collide are not processed (they would overwrite each
    other's outputs) and are reported as failed.

    Raises
    ------
    OutputError
        An output root overlaps one of the folders (nothing is written then).
    """
    refuse_overlaps(folders, options)
    results = _name_clashes(folders)
    for item in results.values():
        if on_result is not None:
            on_result(item)
    for item in _results([f for f in folders if str(f) not in results], options, jobs):
        results[item["folder"]] = item
        if on_result is not None:
            on_result(item)
    return [results[str(f)] for f in folders]


def _results(folders: list[Path], options: RunOptions, jobs: int) -> Iterator[dict[str, Any]]:
    if jobs <= 1 or len(folders) <= 1:
        yield from (process_experiment(f, options) for f in folders)
        return
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(process_experiment, f, options) for f in folders]
        for future in as_completed(futures):
            yield future.result()


def default_jobs() -> int:
    """The number of cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def batch_summary(results: list[dict[str, Any]], raw_root: Path, options: RunOptions, seconds: float) -> dict[str, Any]:
    """The document of ``processed/batch-summary.json``, for monitoring."""
    failed = [r for r in results if r["status"] != "ok"]
    document = {
        "plpipe_version": __version__,
        "finished_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "raw_root": str(raw_root),
        "options": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(options).items()},
        "seconds": round(seconds, 3),
        "experiments": len(results),
        "succeeded": len(results) - len(failed),
        "failed": len(failed),
        "checks_failed": sum(1 for r in results if r.get("check") and not r["check"]["passed"]),
        "results": results,
    }
    return document


def write_summary(document: dict[str, Any], options: RunOptions) -> Path:
    """Write the batch summary atomically; return its path."""
    target = Path(options.processed_root) / SUMMARY_NAME
    atomic_write_text(target, json.dumps(document, indent=2) + "\n")
    return target
