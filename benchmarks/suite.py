"""The benchmark suite of issues 7 and 16: plpipe against the baseline, per stage and end to end, the batch, the floor.

Order of work:

0. plpipe's modules compiled to bytecode, as an installed wheel has them
   (:func:`benchmarks.measure.compile_bytecode`);
1. verify: on a small simulated experiment (CSV and Parquet), plpipe runs and
   the baseline, with its RLS over the whole log, must compute the same
   numbers (see :mod:`benchmarks.compare`); the suite stops otherwise;
2. the start-up of ``plpipe run`` to its first stage (:mod:`benchmarks.startup`);
3. for every size and format: ``plpipe run --force`` as a separate process
   (report included); from TABLE3_FROM samples its Table III against one
   from whole columns (:mod:`benchmarks.table3`); up to STAGES_LIMIT every
   stage alone in a fresh process, with the bytes each reads and writes,
   then the baseline in a fresh process (checked against plpipe's outputs
   again; above BASELINE_LIMIT scaled instead); before those, while the
   run's cache records hold, the bias stage as a user reruns it (one
   ``plpipe bias --lambda`` process with a new value; then once more with
   the experiment's own, untimed, so that bias.parquet is the run's again);
   above STAGES_LIMIT (the opt-in 100M, Parquet only) plpipe run alone,
   after checking that HUGE_FREE_BYTES of disk are free;
4. the batch: ``plpipe batch --jobs 2`` from scratch, then a no-op rerun;
   the same through a local two-worker Dask cluster (``--scheduler``);
5. the RLS engine alone (benchmarks/bench_rls.py);
6. the floor probe and each stage's floor at 1M (:mod:`benchmarks.floor`);
7. the targets, the tables, and JSON in benchmarks/results/.
"""

from __future__ import annotations

import itertools
import json
import math
import shutil
import sys
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from benchmarks import bench_dask, data, floor, startup
from benchmarks.measure import Measurement, compile_bytecode, environment, peak_command, python_command, run_measured
from benchmarks.output import (
    TARGET_COLUMNS,
    all_rows,
    footnote,
    machine,
    machine_line,
    markdown_table,
    target_rows,
    text_table,
    write_results,
)
from benchmarks.targets import TARGET_SAMPLES, evaluate_targets, kinematics_target
from plpipe.io.config import load_config
from plpipe.io.parquet import read_metadata

STAGES = ("ingest", "positions", "fuse", "bias", "check", "report")
DEFAULT_SIZES = (10_000, 100_000, 1_000_000, 10_000_000)
QUICK_SIZES = (10_000, 100_000)
FORMATS = ("csv", "parquet")
VERIFY_SAMPLES = 10_000  # whole-log filterpy RLS: about a second
RLS_SAMPLES = 50_000  # samples of the baseline's filterpy loop on longer logs
QUICK_RLS_SAMPLES = 10_000
BASELINE_LIMIT = 1_000_000  # above it the baseline is not run at all, only extrapolated
STAGES_LIMIT = data.REPEAT_SAMPLES  # above it (100M) no stage alone, no bias rerun: plpipe run only
TABLE3_FROM = 10_000_000  # from it Table III is also computed from whole columns (below: the baseline checks it)
HUGE_FREE_BYTES = 40e9  # [B] free disk a run above STAGES_LIMIT needs (its outputs: about 30 GB at 100M)
HUGE_INPUT_BYTES = 15e9  # [B] more before the 100M input is assembled (about 14 GB)
RERUN_LAMBDA_STEP = 1e-5  # the k-th bias rerun uses lambda = 1 - (k + 1) step: new each time, never the experiment's 1 - 1e-6
REPEATS = 3  # measurements at sizes up to BASELINE_LIMIT: plpipe and the baseline alike, the fastest kept
BATCH_EXPERIMENTS = 100
QUICK_BATCH_EXPERIMENTS = 10
BATCH_DURATION_S = 60.0  # [s] at 1 kHz
BATCH_JOBS = 2
WORK = data.DATA_ROOT / "work"  # processed/ and reports/ of the measured runs


@dataclass(frozen=True)
class SuiteOptions:
    """What to run.

    Attributes
    ----------
    sizes : tuple of int
        Reference samples of each experiment.
    formats : tuple of str
        ``"csv"`` and/or ``"parquet"``.
    rls_samples : int
        Samples of the baseline's filterpy loop on logs longer than that.
    batch_experiments : int
        Experiments of the batch; 0 skips it.
    dask_batch : bool
        Also run the batch through a local Dask cluster (needs plpipe[dask]).
    stages : bool
        Also run every stage alone.
    rls_core : bool
        Also run benchmarks/bench_rls.py.
    repeats : int
        Times each measurement is taken at sizes up to BASELINE_LIMIT (plpipe
        run, every stage, the baseline, the bias rerun); the fastest is kept,
        all are recorded.
    startup : bool
        Also measure the start-up of plpipe run.
    floor : bool
        Also run the floor probe and compute each stage's floor.
    """

    sizes: tuple[int, ...] = DEFAULT_SIZES
    formats: tuple[str, ...] = FORMATS
    rls_samples: int = RLS_SAMPLES
    batch_experiments: int = BATCH_EXPERIMENTS
    dask_batch: bool = True
    stages: bool = True
    rls_core: bool = True
    repeats: int = REPEATS
    startup: bool = True
    floor: bool = True


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _outcome(measurement: Measurement) -> dict[str, Any]:
    """Time, peak and exit status; the end of its error output when it failed."""
    failure = {} if measurement.returncode == 0 else {"error": measurement.stderr[-2000:]}
    return {"seconds": measurement.seconds, "peak_rss_mb": measurement.peak_rss_mb, "returncode": measurement.returncode, **failure}


def _checked(measurement: Measurement) -> Measurement:
    if measurement.returncode != 0:
        raise RuntimeError(f"{' '.join(measurement.command)} failed ({measurement.returncode}):\n{measurement.stderr[-4000:]}")
    return measurement


def plpipe_run(folder: Path, work: Path) -> Measurement:
    """``plpipe run FOLDER --force`` in a fresh process, outputs under ``work`` (emptied first)."""
    shutil.rmtree(work, ignore_errors=True)
    command = peak_command("plpipe", "run", str(folder), "--processed", str(work / "processed"), "--reports", str(work / "reports"), "--force")
    return run_measured(command)


def stage_runs(folder: Path, work: Path) -> dict[str, dict[str, Any]]:
    """Every stage alone, in order, each in a fresh process (inputs from the run before)."""
    results = {}
    for stage in STAGES:
        command = python_command("-m", "benchmarks.driver", "stage", stage, str(folder), str(work / "processed"), str(work / "reports"))
        measurement = _checked(run_measured(command))
        results[stage] = {**measurement.json_line(), "process_seconds": measurement.seconds}
    return results


def baseline_run(folder: Path, work: Path, rls_samples: int | None) -> dict[str, Any]:
    """The baseline in a fresh process, compared with plpipe's outputs in ``work``."""
    processed = work / "processed" / folder.name
    arguments = ["-m", "benchmarks.driver", "baseline", str(folder), str(processed)]
    if rls_samples is not None:
        arguments += ["--rls-samples", str(rls_samples)]
    measurement = _checked(run_measured(python_command(*arguments)))
    return {**measurement.json_line(), "process_seconds": measurement.seconds}


def bias_rerun(folder: Path, work: Path, forgetting_factor: float) -> dict[str, Any]:
    """``plpipe bias FOLDER --lambda L`` after a run: one process, start-up and cache checks included.

    Raises RuntimeError unless bias.parquet was rewritten, with ``forgetting_factor``.
    """
    processed = work / "processed"
    table = processed / folder.name / "bias.parquet"
    written = table.stat().st_mtime_ns
    command = peak_command("plpipe", "bias", str(folder), "--processed", str(processed), "--lambda", repr(forgetting_factor))
    measurement = _checked(run_measured(command))
    recorded = read_metadata(table)["rls"]["lambda"]
    if recorded != forgetting_factor or table.stat().st_mtime_ns == written:
        raise RuntimeError(f"{' '.join(command)} did not recompute bias.parquet (it holds lambda = {recorded})")
    return {**_outcome(measurement), "lambda": forgetting_factor}


def restore_run(folder: Path, work: Path) -> None:
    """The outputs of the timed ``plpipe run`` back after the bias reruns (untimed).

    A bias rerun replaces bias.parquet, so the runner removes check.json and
    the report after it: bias is recomputed with the experiment's own lambda
    and the stages after it run again, as a user's next ``plpipe run`` does.
    """
    bias_rerun(folder, work, load_config(folder).rls.forgetting_factor)
    _checked(run_measured(peak_command("plpipe", "run", str(folder), "--processed", str(work / "processed"),
                                       "--reports", str(work / "reports"), "-q")))


def rerun_lambdas() -> Iterator[float]:
    """Forgetting factors of successive bias reruns: each new, none the experiment's own."""
    return (1.0 - (k + 1) * RERUN_LAMBDA_STEP for k in itertools.count())


def table3_check(folder: Path, work: Path) -> dict[str, Any]:
    """The run's streamed Table III against one from whole columns, in a separate process (benchmarks.table3).

    A check that could not run is recorded as not ok, with its error output (the run's results are kept).
    """
    processed, report = work / "processed" / folder.name, work / "reports" / folder.name
    measurement = run_measured(python_command("-m", "benchmarks.table3", str(processed), str(report)))
    if measurement.returncode != 0:
        return {"ok": False, "error": measurement.stderr[-2000:], "max_abs_difference_m": None, "flags_equal": False, "samples": None}
    return measurement.json_line()


def require_free_space(path: Path, needed_bytes: float, why: str) -> None:
    """SystemExit naming the shortfall unless the file system of ``path`` has ``needed_bytes`` free."""
    path.mkdir(parents=True, exist_ok=True)
    free = shutil.disk_usage(path).free
    if free < needed_bytes:
        raise SystemExit(f"{path}: {free / 1e9:.1f} GB free, {why} needs {needed_bytes / 1e9:.0f} GB: free some space or leave the size out")


def measure_startup(fmt: str) -> dict[str, Any]:
    """Step 2: start-up of ``plpipe run --force`` on the small experiment, best of several fresh processes."""
    folder = data.experiment(VERIFY_SAMPLES, fmt)
    work = WORK / "startup"
    _say(f"start-up: plpipe run {folder.name} to its first stage (best of {startup.REPEATS})")
    arguments = ["run", str(folder), "--processed", str(work / "processed"), "--reports", str(work / "reports"), "--force"]
    try:
        return startup.measure_startup(arguments, environment())
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _failed_quantities(agreement: dict[str, Any]) -> str:
    return ", ".join(q["quantity"] for q in agreement["quantities"] if not q["ok"])


def verify(formats: tuple[str, ...]) -> dict[str, Any]:
    """Step 1: the baseline (whole-log RLS) must reproduce plpipe on a small experiment, in every format."""
    result = {"samples": VERIFY_SAMPLES, "formats": {}}
    for fmt in formats:
        folder = data.experiment(VERIFY_SAMPLES, fmt)
        work = WORK / f"verify-{fmt}"
        _checked(plpipe_run(folder, work))
        agreement = baseline_run(folder, work, rls_samples=None)["agreement"]
        shutil.rmtree(work, ignore_errors=True)
        result["formats"][fmt] = agreement
        _say(f"verify {fmt}: " + ("same numbers" if agreement["ok"] else f"DIFFERENT: {_failed_quantities(agreement)}"))
    result["ok"] = all(entry["ok"] for entry in result["formats"].values())
    return result


def scaled_baseline(samples: int, runs: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The baseline of a log too long to run it: the phase times of the longest measured run, scaled linearly.

    Its whole-array approach holds about 1.7 GB per million samples (measured
    at 1M), so it is not run above BASELINE_LIMIT; None without a shorter run.
    """
    measured = [r for r in runs if r.get("baseline", {}).get("agreement")]
    if not measured:
        return None
    longest = max(measured, key=lambda r: r["samples"])
    factor = samples / longest["samples"]
    seconds = {phase: value * factor for phase, value in longest["baseline"]["seconds"].items()}
    return {
        "samples": samples,
        "seconds": seconds,
        "total_seconds": sum(seconds.values()),
        "rls_samples": 0,
        "rls_note": f"baseline not run at {data.size_label(samples)}: the {longest['label']} run's phase times x {factor:g}",
        "peak_rss_mb": None,
        "agreement": None,
    }


def measure_size(samples: int, fmt: str, options: SuiteOptions, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Step 2 for one size and format; its outputs are deleted afterwards (10M: 5 GB)."""
    label = data.size_label(samples)
    work = WORK / f"{label}-{fmt}"
    try:
        return _measure_size(samples, label, fmt, work, options, runs)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _fastest(measure: Callable[[], dict[str, Any]], repeats: int, seconds: Callable[[dict[str, Any]], float]) -> dict[str, Any]:
    """The fastest of ``repeats`` measurements, with every time under ``all_seconds``."""
    taken = [measure() for _ in range(repeats)]
    return {**min(taken, key=seconds), "all_seconds": [seconds(t) for t in taken]}


def _fastest_stages(folder: Path, work: Path, repeats: int) -> dict[str, dict[str, Any]]:
    """Every stage alone ``repeats`` times in turn; per stage the fastest, with every time."""
    taken = [stage_runs(folder, work) for _ in range(repeats)]
    return {stage: {**min((t[stage] for t in taken), key=lambda m: m["seconds"]), "all_seconds": [t[stage]["seconds"] for t in taken]} for stage in STAGES}


def _measure_size(samples: int, label: str, fmt: str, work: Path, options: SuiteOptions, runs: list[dict[str, Any]]) -> dict[str, Any]:
    folder = data.experiment(samples, fmt)
    if samples > STAGES_LIMIT:
        require_free_space(WORK, HUGE_FREE_BYTES, f"plpipe run of {label} samples")
    repeats = options.repeats if samples <= BASELINE_LIMIT else 1
    _say(f"{label} {fmt}: plpipe run" + (f" (fastest of {repeats})" if repeats > 1 else ""))
    run = {"samples": samples, "label": label, "format": fmt, "experiment": str(folder), "repeats": repeats}
    run["plpipe_run"] = _fastest(lambda: _outcome(plpipe_run(folder, work)), repeats, lambda m: m["seconds"] if m["returncode"] == 0 else math.inf)
    if run["plpipe_run"]["returncode"] != 0:
        run["error"] = run["plpipe_run"]["error"]
        _say(f"{label} {fmt}: plpipe run FAILED ({run['plpipe_run']['returncode']})")
        return run
    if samples >= TABLE3_FROM:
        _say(f"{label} {fmt}: Table III from whole columns")
        run["table3"] = table3_check(folder, work)
    if samples > STAGES_LIMIT:
        run["baseline"] = scaled_baseline(samples, runs)
        return run
    _say(f"{label} {fmt}: bias rerun with a new --lambda")  # first: the run's cache records still hold
    lambdas = rerun_lambdas()
    run["bias_rerun"] = _fastest(lambda: bias_rerun(folder, work, next(lambdas)), repeats, lambda m: m["seconds"])
    restore_run(folder, work)  # bias.parquet, check.json and the report as the run wrote them, for the baseline
    if options.stages:
        _say(f"{label} {fmt}: stages")
        run["stages"] = _fastest_stages(folder, work, repeats)
        run["io"] = floor.stage_io(folder, work / "processed", work / "reports")
    if samples > BASELINE_LIMIT:
        run["baseline"] = scaled_baseline(samples, runs)
    else:
        _say(f"{label} {fmt}: baseline")
        rls_samples = None if samples <= options.rls_samples else options.rls_samples
        run["baseline"] = _fastest(lambda: baseline_run(folder, work, rls_samples), repeats, lambda b: b["total_seconds"])
    return run


def measure_batch(experiments: int, dask_batch: bool = True) -> dict[str, Any]:
    """Step 3: ``plpipe batch --jobs 2`` from scratch on cached inputs, then a no-op rerun; then through Dask."""
    _say(f"batch of {experiments}: inputs")
    raw_root = data.batch_experiments(experiments, BATCH_DURATION_S)
    work = WORK / f"batch-{experiments}"
    shutil.rmtree(work, ignore_errors=True)
    command = peak_command(
        "plpipe", "batch", str(raw_root), "--jobs", str(BATCH_JOBS), "--processed", str(work / "processed"), "--reports", str(work / "reports"), "-q"
    )
    outcomes: dict[str, Any] = {}
    for key, label in (("from_scratch", "from scratch"), ("noop", "no-op rerun")):
        _say(f"batch of {experiments}: {label}")
        outcomes[key] = _batch_outcome(run_measured(command), work / "processed" / "batch-summary.json")
    shutil.rmtree(work, ignore_errors=True)
    if dask_batch and bench_dask.dask_available():
        _say(f"batch of {experiments}: through a local Dask cluster of {bench_dask.DASK_WORKERS} workers")
        outcomes["dask"] = bench_dask.measure_dask_batch(raw_root, work, _batch_outcome)
    return {"experiments": experiments, "duration_s": BATCH_DURATION_S, "jobs": BATCH_JOBS, **outcomes}


def _batch_outcome(measurement: Measurement, summary: Path) -> dict[str, Any]:
    """Time, peak and exit status of one batch, with what its summary says."""
    return {**_outcome(measurement), **_batch_summary(summary)}


def _batch_summary(path: Path) -> dict[str, Any]:
    """Successes, failures and how many experiments ran any stage, from plpipe's batch summary."""
    summary = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    results = summary.get("results", [])
    return {"succeeded": summary.get("succeeded"), "failed": summary.get("failed"), "experiments_that_ran_a_stage": sum(1 for r in results if r["ran"])}


def measure_rls_core(samples: int, filterpy_samples: int) -> dict[str, Any]:
    """Step 4: the RLS engineer's benchmark of the engine alone."""
    from benchmarks import bench_rls

    _say(f"rls core: bench_rls.run({samples})")
    return bench_rls.run(samples, filterpy_samples, repeats=1)


def measure_kinematics_core() -> dict[str, Any]:
    """Issue 3: the positions and fuse computations on 1M samples of three chains, in memory."""
    from benchmarks import bench_kinematics

    _say("kinematics core: bench_kinematics.run()")
    return bench_kinematics.run()


def measure_floor(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Step 6: the probe (one BLAS thread, fresh process) and the floor of every stage of the 1M run.

    The run is the one at TARGET_SAMPLES with per-stage times and bytes
    (Parquet preferred), else the largest smaller one; no rows without any.
    """
    _say("floor: probe of memory bandwidth and one core's flop rate")
    probe = _checked(run_measured(python_command("-m", "benchmarks.floor"), extra_env=floor.THREAD_ENV)).json_line()
    candidates = [r for r in runs if r.get("io") and r["samples"] <= TARGET_SAMPLES]
    if not candidates:
        return {"probe": probe, "samples": None, "format": None, "rows": []}
    run = max(candidates, key=lambda r: (r["samples"], r["format"] == "parquet"))
    rows = floor.floor_rows(run["samples"], run["io"], {stage: m["seconds"] for stage, m in run["stages"].items()}, probe)
    return {"probe": probe, "samples": run["samples"], "format": run["format"], "rows": rows}


def _sizes_and_formats(options: SuiteOptions) -> list[tuple[int, str]]:
    """Every size in every format, smallest first; above STAGES_LIMIT Parquet only."""
    pairs = [(samples, fmt) for samples in sorted(options.sizes) for fmt in options.formats]
    for samples, fmt in pairs:
        if samples > STAGES_LIMIT and fmt != "parquet":
            _say(f"{data.size_label(samples)} {fmt}: skipped (above {data.size_label(STAGES_LIMIT)} samples only Parquet)")
    return [(samples, fmt) for samples, fmt in pairs if samples <= STAGES_LIMIT or fmt == "parquet"]


def run_suite(options: SuiteOptions, say_table: Callable[[str], None] = print) -> dict[str, Any]:
    """Run everything; print the tables; write the JSON; return the results document."""
    stamp = datetime.now().astimezone()
    compile_bytecode()
    results: dict[str, Any] = {"date": stamp.isoformat(timespec="seconds"), "machine": machine(), "options": asdict(options)}
    largest = max(options.sizes)
    if largest > STAGES_LIMIT:
        needed = HUGE_FREE_BYTES + (0.0 if data.is_assembled(largest, "parquet") else HUGE_INPUT_BYTES)
        require_free_space(WORK, needed, f"plpipe run of {data.size_label(largest)} samples (with its input)")
    results["verification"] = verify(options.formats)
    if not results["verification"]["ok"]:
        write_results(results, stamp)
        raise SystemExit("the baseline does not compute the same numbers as plpipe: not timing it (see benchmarks/results/latest.json)")
    results["startup"] = measure_startup(options.formats[-1]) if options.startup else None
    runs: list[dict[str, Any]] = []
    for samples, fmt in _sizes_and_formats(options):
        runs.append(measure_size(samples, fmt, options, runs))
    results["runs"] = [run for run in runs if run["plpipe_run"]["returncode"] == 0]
    results["failed_runs"] = [run for run in runs if run["plpipe_run"]["returncode"] != 0]
    results["batch"] = measure_batch(options.batch_experiments, options.dask_batch) if options.batch_experiments else None
    if options.rls_core:
        results["rls_core"] = measure_rls_core(min(max(options.sizes), BASELINE_LIMIT), options.rls_samples)
        results["kinematics_core"] = measure_kinematics_core()
    results["floor"] = measure_floor(runs) if options.floor else None
    targets = evaluate_targets(runs, results["batch"], results["startup"], results.get("rls_core")) + kinematics_target(results.get("kinematics_core"))
    results["targets"] = targets
    rows = all_rows(results)
    floor_cells = floor.floor_table_rows(results["floor"]["rows"]) if results["floor"] else []
    results["markdown"] = "\n\n".join([markdown_table(rows), markdown_table(target_rows(targets), TARGET_COLUMNS)] + ([markdown_table(floor_cells, floor.FLOOR_COLUMNS)] if floor_cells else []))
    dated, latest = write_results(results, stamp)
    say_table(f"\nplpipe benchmarks, {results['date']}, {machine_line(results['machine'])}\n")
    say_table(text_table(rows))
    say_table(footnote(results) + "\n")
    say_table(text_table(target_rows(targets), TARGET_COLUMNS))
    if results["floor"]:
        say_table("\n" + floor.probe_line(results["floor"]["probe"]))
        if floor_cells:
            say_table(f"floor of each stage at {data.size_label(results['floor']['samples'])} samples, {results['floor']['format']}:")
            say_table(text_table(floor_cells, floor.FLOOR_COLUMNS))
    say_table(f"\nwrote {dated} and {latest}")
    return results
