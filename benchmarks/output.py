"""The suite's results as a table (terminal and Markdown), the targets, the machine, and JSON files."""

from __future__ import annotations

import json
import os
import platform
import subprocess
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import Any

from benchmarks.measure import REPO_ROOT
from benchmarks.targets import Target

RESULTS_DIR = Path(__file__).resolve().parent / "results"
BASELINE_PHASE = {"ingest": "read", "positions": "positions", "fuse": "fuse", "bias": "rls", "check": "means", "report": None}
COLUMNS = ("size", "format", "step", "plpipe [s]", "peak RSS [MB]", "baseline [s]", "ratio", "notes")
EXTRAPOLATED = "*"  # marks an extrapolated baseline time
KIB = 1024  # /proc/meminfo counts in KiB


def machine() -> dict[str, Any]:
    """Cores available, CPU model, RAM, Python and library versions, the commit."""
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("model name")), platform.processor())
    memory_kib = next(int(line.split()[1]) for line in Path("/proc/meminfo").read_text().splitlines() if line.startswith("MemTotal"))
    versions = {}
    for module in ("numpy", "pandas", "pyarrow", "scipy", "filterpy", "matplotlib", "plpipe"):
        versions[module] = getattr(__import__(module), "__version__", "?")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True).stdout.strip()
    return {
        "cores": len(os.sched_getaffinity(0)),
        "cpu": cpu,
        "ram_gb": round(memory_kib * KIB / 1e9, 1),
        "python": platform.python_version(),
        "versions": versions,
        "commit": commit or None,
    }


def _seconds(value: float | None, mark: str = "") -> str:
    return "-" if value is None else f"{value:.2f}{mark}"


def _mb(value: float | None) -> str:
    return "-" if value is None else f"{value:.0f}"


def _mark(baseline: dict[str, Any] | None, samples: int) -> str:
    return EXTRAPOLATED if baseline and baseline["rls_samples"] != samples else ""


def _baseline_note(baseline: dict[str, Any] | None) -> str:
    if baseline is None:
        return "no baseline"
    if baseline["agreement"] is None:
        return "baseline not run (scaled)"
    same = "same numbers" if baseline["agreement"]["ok"] else "NUMBERS DIFFER"
    return f"baseline peak RSS {_mb(baseline['peak_rss_mb'])} MB; {same}"


def run_rows(run: dict[str, Any]) -> list[tuple[str, ...]]:
    """Table rows of one size and format: each stage, then plpipe run end to end."""
    rows = []
    baseline = run.get("baseline")
    mark = _mark(baseline, run["samples"])
    for stage, measured in run.get("stages", {}).items():
        phase = BASELINE_PHASE[stage]
        reference = None if phase is None or baseline is None else baseline["seconds"][phase]
        ratio = "-" if reference is None else f"{reference / measured['seconds']:.1f}x"
        note = "no baseline counterpart" if stage == "report" else ""
        if stage == "bias" and baseline:
            note = f"vs baseline RLS only; baseline correction {baseline['seconds']['correct']:.2f} s"
        rows.append((run["label"], run["format"], stage, _seconds(measured["seconds"]), _mb(measured["peak_rss_mb"]), _seconds(reference, mark if stage == "bias" else ""), ratio, note))
    if run.get("bias_rerun"):
        rows.append(_rerun_row(run, baseline, mark))
    e2e = run["plpipe_run"]
    total = None if baseline is None else baseline["total_seconds"]
    ratio = "-" if total is None else f"{total / e2e['seconds']:.1f}x"
    rows.append((run["label"], run["format"], "plpipe run", _seconds(e2e["seconds"]), _mb(e2e["peak_rss_mb"]), _seconds(total, mark), ratio, _baseline_note(baseline)))
    if run.get("table3"):
        rows.append(_table3_row(run))
    return rows


def _rerun_row(run: dict[str, Any], baseline: dict[str, Any] | None, mark: str) -> tuple[str, ...]:
    """``plpipe bias --lambda`` after the run, one process, against the baseline's RLS loop."""
    rerun = run["bias_rerun"]
    reference = None if baseline is None else baseline["seconds"]["rls"]
    ratio = "-" if reference is None else f"{reference / rerun['seconds']:.1f}x"
    note = f"one process, start-up included, new --lambda ({rerun['lambda']!r}); vs baseline RLS only"
    return (run["label"], run["format"], "bias rerun (plpipe bias --lambda)", _seconds(rerun["seconds"]), _mb(rerun["peak_rss_mb"]), _seconds(reference, mark), ratio, note)


def _table3_row(run: dict[str, Any]) -> tuple[str, ...]:
    """The run's streamed Table III (check.json and the report's CSV) against the one from whole columns."""
    comparison = run["table3"]
    if comparison.get("error") is not None:
        return (run["label"], run["format"], "Table III streamed vs whole columns", "-", "-", "-", "-", "COMPARISON FAILED (see table3.error in the JSON)")
    verdict = "equal" if comparison["ok"] else "DIFFERENT"
    note = (f"{verdict}: max |difference| {comparison['max_abs_difference_m']:.1e} m (tolerance {comparison['tolerance_m']:g} m), "
            f"inside flags {'equal' if comparison['flags_equal'] else 'DIFFER'}, {comparison['samples']} samples")
    return (run["label"], run["format"], "Table III streamed vs whole columns", "-", "-", "-", "-", note)


def startup_rows(startup: dict[str, Any]) -> list[tuple[str, ...]]:
    """Row of the start-up of plpipe run: fresh process to its first stage."""
    heavy = ", ".join(startup["heavy"]) or "none"
    note = f"best of {len(startup['all_seconds'])}; {startup['modules']} modules imported before {startup['stage']}, heavy: {heavy}"
    return [("-", "-", "start-up of plpipe run (to its first stage)", f"{startup['seconds']:.3f}", "-", "-", "-", note)]


def batch_rows(batch: dict[str, Any]) -> list[tuple[str, ...]]:
    """Rows of the batch: from scratch, then the no-op rerun; the same through Dask when it ran."""
    size = f"{batch['experiments']}x{batch['duration_s']:g}s"
    runs = [(f"batch --jobs {batch['jobs']}", batch, "largest process")]
    if batch.get("dask"):
        runs.append((f"batch --scheduler ({batch['dask']['workers']} Dask workers)", batch["dask"], "plpipe batch process only"))
    return [
        (size, "csv", f"{step} {label}", _seconds(outcome[key]["seconds"]), _mb(outcome[key]["peak_rss_mb"]), "-", "-",
         f"{rss}; {outcome[key]['experiments_that_ran_a_stage']} experiments ran stages, {outcome[key]['failed']} failed")
        for step, outcome, rss in runs
        for key, label in (("from_scratch", "from scratch"), ("noop", "no-op rerun"))
    ]


def rls_core_rows(core: dict[str, Any]) -> list[tuple[str, ...]]:
    """Row of bench_rls.py: the RLS engine alone against the filterpy loop."""
    from benchmarks.data import size_label

    return [
        (size_label(core["samples"]), "-", "rls core (bench_rls)", _seconds(core["fast_seconds"]), _mb(core["fast_peak_memory_mb"]),
         _seconds(core["filterpy_seconds_extrapolated"], EXTRAPOLATED), f"{core['ratio']:.1f}x", "engine only, synthetic H and z; RSS: traced allocations")
    ]


def all_rows(results: dict[str, Any]) -> list[tuple[str, ...]]:
    """Every row of the results table."""
    rows = startup_rows(results["startup"]) if results.get("startup") else []
    rows += [row for run in results["runs"] for row in run_rows(run)]
    if results.get("batch"):
        rows += batch_rows(results["batch"])
    if results.get("rls_core"):
        rows += rls_core_rows(results["rls_core"])
    return rows


def footnote(results: dict[str, Any]) -> str:
    """How the extrapolated and whole-baseline times were obtained."""
    notes = {run["baseline"]["rls_note"] for run in results["runs"] if _mark(run.get("baseline"), run["samples"])}
    lines = [f"{EXTRAPOLATED} extrapolated baseline times: " + "; ".join(sorted(notes))] if notes else []
    lines.append("baseline for 'plpipe run' = sum of its phases (read, positions, fuse, rls, correct, means), without interpreter start-up; "
                 "plpipe run = the whole `plpipe run --force` process, report included")
    repeated = sorted({run["repeats"] for run in results["runs"] if run.get("repeats", 1) > 1})
    if repeated:
        lines.append(f"up to 1M samples every time (plpipe run, each stage, the baseline) is the fastest of {'/'.join(map(str, repeated))} runs")
    return "\n".join(lines)


def text_table(rows: list[tuple[str, ...]], header: tuple[str, ...] = COLUMNS) -> str:
    """Aligned plain-text table."""
    widths = [max(len(str(row[i])) for row in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(cell).ljust(width) for cell, width in zip(row, widths)).rstrip() for row in [header, *rows]]
    return "\n".join([lines[0], "-" * len(lines[0]), *lines[1:]])


def markdown_table(rows: list[tuple[str, ...]], header: tuple[str, ...] = COLUMNS) -> str:
    """GitHub Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def target_rows(targets: list[Target]) -> list[tuple[str, ...]]:
    """Rows of the targets table."""
    return [(t.name, t.goal, t.measured, "not measured" if t.met is None else ("met" if t.met else "NOT MET")) for t in targets]


TARGET_COLUMNS = ("target", "goal", "measured", "")


def machine_line(info: dict[str, Any]) -> str:
    """One line describing the machine."""
    return f"{info['cores']} cores, {info['cpu']}, {info['ram_gb']} GB RAM, Python {info['python']}"


def write_results(results: dict[str, Any], stamp: datetime, directory: Path = RESULTS_DIR) -> tuple[Path, Path]:
    """Write ``<date>.json`` and ``latest.json``; return their paths."""
    from plpipe.io.atomic import atomic_write_text

    text = json.dumps(results, indent=2, default=_plain) + "\n"
    dated = directory / f"{stamp.strftime('%Y-%m-%dT%H%M%S')}.json"
    latest = directory / "latest.json"
    atomic_write_text(dated, text)
    atomic_write_text(latest, text)
    return dated, latest


def _plain(value: Any) -> Any:
    if isinstance(value, Target):
        return asdict(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
