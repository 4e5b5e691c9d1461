"""The targets of issues 7, 13 and 16, evaluated on the suite's results.

A target whose measurement is not part of the run (a size or the batch was
skipped) is reported as not measured (``met`` is None). Issue 16's targets
replace those of issue 7 they supersede: the 4 GB at 10M (now 1 GB), the
speed-up of ``plpipe run`` at 1M (8x, now 15x), the bias stage's ratio (now
the user's rerun, ``plpipe bias --lambda``, start-up included) and the peak
RSS slope (now the ratio peak(10M) / peak(1M)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

TARGET_SAMPLES = 1_000_000  # size of the speed targets
LONG_SAMPLES = 10_000_000  # a 3-hour log at 1 kHz
HUGE_SAMPLES = 100_000_000  # a weekend of tests at 1 kHz (opt-in size, Parquet)
BIAS_RATIO = 25.0  # [1] one `plpipe bias --lambda` process vs the baseline's RLS loop
RUN_RATIO = 15.0  # [1] plpipe run vs the whole baseline (Parquet input)
LONG_RSS_MB = 1000.0  # [MB] peak RSS of plpipe run at LONG_SAMPLES
RSS_GROWTH = 1.5  # [1] largest peak(LONG_SAMPLES) / peak(TARGET_SAMPLES) of plpipe run
HUGE_RSS_MB = 1500.0  # [MB] peak RSS of plpipe run at HUGE_SAMPLES
TABLE3_TOLERANCE_M = 1e-12  # [m] streamed Table III against the one computed from whole columns
STARTUP_SECONDS = 0.3  # [s] from the command's start to its first stage, fresh process
RLS_KERNEL_SECONDS = 0.2  # [s] per million samples, the RLS kernel alone
LINEAR_SLOPE = 1.1  # [1] largest log-log slope of cost against samples that counts as linear
LINEAR_FROM_SAMPLES = 100_000  # smaller logs are dominated by fixed costs (start-up, imports)
BATCH_EXPERIMENTS = 100
BATCH_SECONDS = 120.0  # [s] batch from scratch with --jobs 2
NOOP_SECONDS = 5.0  # [s] no-op rerun of the batch
DASK_OVERHEAD = 0.10  # [1] batch through a local two-worker Dask cluster against --jobs 2, from scratch


@dataclass(frozen=True)
class Target:
    """One target with its measured value.

    Attributes
    ----------
    name : str
        What is measured.
    goal : str
        The target, e.g. ``">= 25x"``.
    measured : str
        The measured value, formatted, or why it was not measured.
    met : bool or None
        None when not measured.
    value : float or None
        The measured number.
    """

    name: str
    goal: str
    measured: str
    met: bool | None
    value: float | None = None


def loglog_slope(samples: Sequence[float], cost: Sequence[float]) -> float:
    """Least-squares slope of log(cost) against log(samples): 1 is linear growth.

    Parameters
    ----------
    samples : sequence of float, length >= 2
        Sizes (distinct, positive).
    cost : sequence of float
        Cost at each size (seconds, MB; positive).

    Returns
    -------
    float
        d log(cost) / d log(samples) [1].
    """
    if len(samples) < 2 or len(samples) != len(cost):
        raise ValueError("need at least two sizes with a cost each")
    x = [math.log(s) for s in samples]
    y = [math.log(c) for c in cost]
    mx, my = sum(x) / len(x), sum(y) / len(y)
    return sum((a - mx) * (b - my) for a, b in zip(x, y)) / sum((a - mx) ** 2 for a in x)


def _find(runs: list[dict[str, Any]], samples: int, fmt: str | None = None) -> dict[str, Any] | None:
    """The run of that size (and format; any format preferring Parquet when None)."""
    matches = [r for r in runs if r["samples"] == samples and (fmt is None or r["format"] == fmt)]
    matches.sort(key=lambda r: r["format"] != "parquet")
    return matches[0] if matches else None


def _missing(name: str, goal: str, why: str) -> Target:
    return Target(name, goal, f"not measured ({why})", None)


def _at_least(name: str, goal_value: float, value: float, unit: str = "x") -> Target:
    return Target(name, f">= {goal_value:g}{unit}", f"{value:.1f}{unit}", value >= goal_value, value)


def _at_most(name: str, goal_value: float, value: float, unit: str, digits: int = 0) -> Target:
    return Target(name, f"<= {goal_value:g} {unit}".strip(), f"{value:.{digits}f} {unit}".strip(), value <= goal_value, value)


def _label(samples: int) -> str:
    return f"{samples // 1_000_000}M"


def _failed(run: dict[str, Any]) -> str | None:
    """Why the run's ``plpipe run`` does not count, or None when it succeeded."""
    code = run["plpipe_run"]["returncode"]
    return None if code == 0 else f"plpipe run failed (exit {code})"


def memory_targets(runs: list[dict[str, Any]]) -> list[Target]:
    """Per format: peak RSS at 10M <= 1 GB and peak(10M) / peak(1M) <= 1.5; at 100M (Parquet) <= 1.5 GB."""
    targets = []
    for fmt in sorted({r["format"] for r in runs}) or ["parquet"]:
        long_run, short_run = _find(runs, LONG_SAMPLES, fmt), _find(runs, TARGET_SAMPLES, fmt)
        name = f"plpipe run peak RSS, {_label(LONG_SAMPLES)} samples, {fmt}"
        growth = f"plpipe run peak RSS growth, {_label(TARGET_SAMPLES)} -> {_label(LONG_SAMPLES)} samples, {fmt}"
        if long_run is None:
            targets += [_missing(name, f"<= {LONG_RSS_MB:g} MB", "no 10M run"), _missing(growth, f"<= {RSS_GROWTH:g}", "no 10M run")]
            continue
        if _failed(long_run):
            targets += [Target(name, f"<= {LONG_RSS_MB:g} MB", _failed(long_run), False), Target(growth, f"<= {RSS_GROWTH:g}", _failed(long_run), False)]
            continue
        peak = long_run["plpipe_run"]["peak_rss_mb"]
        targets.append(_at_most(name, LONG_RSS_MB, peak, "MB"))
        if short_run is None or _failed(short_run):
            targets.append(_missing(growth, f"<= {RSS_GROWTH:g}", "no 1M run"))
        else:
            targets.append(_at_most(growth, RSS_GROWTH, peak / short_run["plpipe_run"]["peak_rss_mb"], "", digits=2))
    return targets + [huge_target(runs)]


def huge_target(runs: list[dict[str, Any]]) -> Target:
    """100M samples in Parquet complete with peak RSS <= 1.5 GB; the time it took is reported with it."""
    name = f"plpipe run completes, {_label(HUGE_SAMPLES)} samples, parquet, peak RSS"
    goal = f"<= {HUGE_RSS_MB:g} MB"
    run = _find(runs, HUGE_SAMPLES, "parquet")
    if run is None:
        return _missing(name, goal, "no 100M run: opt-in, --sizes 100M")
    if _failed(run):
        return Target(name, goal, _failed(run), False)
    outcome = run["plpipe_run"]
    peak = outcome["peak_rss_mb"]
    return Target(name, goal, f"{peak:.0f} MB in {outcome['seconds']:.0f} s", peak <= HUGE_RSS_MB, peak)


def table3_targets(runs: list[dict[str, Any]]) -> list[Target]:
    """Where the suite compared them: the streamed Table III equals the one computed from whole columns."""
    targets = []
    for run in runs:
        comparison = run.get("table3")
        if comparison is None:
            continue
        name = f"streamed Table III = whole-column Table III, {run['label']} samples, {run['format']}"
        goal = f"<= {TABLE3_TOLERANCE_M:g} m, same flags"
        if comparison.get("error") is not None:
            targets.append(Target(name, goal, "the comparison failed to run", False))
            continue
        measured = f"max |difference| {comparison['max_abs_difference_m']:.1e} m" + ("" if comparison["flags_equal"] else ", flags differ")
        targets.append(Target(name, goal, measured, bool(comparison["ok"]), comparison["max_abs_difference_m"]))
    return targets


def speed_targets(runs: list[dict[str, Any]]) -> list[Target]:
    """At 1M: plpipe run >= 15x the whole baseline (Parquet); one `plpipe bias --lambda` process >= 25x its RLS loop."""
    speed = f"plpipe run vs whole baseline, {_label(TARGET_SAMPLES)} samples, Parquet"
    rerun = f"bias rerun (one plpipe bias --lambda process) vs baseline RLS (filterpy), {_label(TARGET_SAMPLES)} samples"
    targets = []
    run = _find(runs, TARGET_SAMPLES, "parquet")
    if run is not None and _failed(run):
        targets.append(Target(speed, f">= {RUN_RATIO:g}x", _failed(run), False))
    elif run is None or not run.get("baseline"):
        targets.append(_missing(speed, f">= {RUN_RATIO:g}x", "no 1M Parquet run with the baseline"))
    else:
        targets.append(_at_least(speed, RUN_RATIO, run["baseline"]["total_seconds"] / run["plpipe_run"]["seconds"]))
    run = _find(runs, TARGET_SAMPLES)
    if run is not None and _failed(run):
        targets.append(Target(rerun, f">= {BIAS_RATIO:g}x", _failed(run), False))
    elif run is None or not run.get("bias_rerun") or not run.get("baseline"):
        targets.append(_missing(rerun, f">= {BIAS_RATIO:g}x", "no 1M run with the bias rerun and the baseline"))
    else:
        targets.append(_at_least(rerun, BIAS_RATIO, run["baseline"]["seconds"]["rls"] / run["bias_rerun"]["seconds"]))
    return targets


def linear_targets(runs: list[dict[str, Any]]) -> list[Target]:
    """Time of plpipe run grows at most linearly: log-log slope over the two largest sizes, per format."""
    targets = []
    for fmt in sorted({r["format"] for r in runs}):
        done = [r for r in runs if r["format"] == fmt and r["samples"] >= LINEAR_FROM_SAMPLES and not _failed(r)]
        sized = sorted(done, key=lambda r: r["samples"])[-2:]
        name = f"plpipe run time linear in samples, {fmt} (log-log slope)"
        if len(sized) < 2:
            targets.append(_missing(name, f"<= {LINEAR_SLOPE:g}", f"needs two sizes >= {LINEAR_FROM_SAMPLES}"))
            continue
        slope = loglog_slope([r["samples"] for r in sized], [r["plpipe_run"]["seconds"] for r in sized])
        span = f"{sized[0]['label']} -> {sized[1]['label']}"
        targets.append(Target(f"{name} {span}", f"<= {LINEAR_SLOPE:g}", f"{slope:.2f}", slope <= LINEAR_SLOPE, slope))
    return targets


def startup_target(startup: dict[str, Any] | None) -> Target:
    """Start-up of the plpipe command (fresh process to its first stage, best of several) < 0.3 s."""
    name = "start-up of plpipe run (fresh process to its first stage)"
    if startup is None:
        return _missing(name, f"< {STARTUP_SECONDS:g} s", "start-up not measured")
    seconds = startup["seconds"]
    return Target(name, f"< {STARTUP_SECONDS:g} s", f"{seconds:.3f} s", seconds < STARTUP_SECONDS, seconds)


def rls_kernel_target(core: dict[str, Any] | None) -> Target:
    """The RLS kernel alone (bench_rls, FAST engine, CPU time) < 0.2 s per million samples."""
    name = "RLS kernel alone (bench_rls), per 1M samples"
    if core is None:
        return _missing(name, f"< {RLS_KERNEL_SECONDS:g} s", "bench_rls skipped")
    per_million = core["fast_seconds"] * 1e6 / core["samples"]
    return Target(name, f"< {RLS_KERNEL_SECONDS:g} s", f"{per_million:.3f} s", per_million < RLS_KERNEL_SECONDS, per_million)


def batch_targets(batch: dict[str, Any] | None) -> list[Target]:
    """Batch of 100 x 60 s at 1 kHz from scratch < 2 min with --jobs 2; no-op rerun < 5 s."""
    scratch = f"batch of {BATCH_EXPERIMENTS} x 60 s at 1 kHz from scratch, --jobs 2"
    noop = "batch no-op rerun"
    if batch is None or batch["experiments"] != BATCH_EXPERIMENTS:
        why = "batch skipped" if batch is None else f"batch of {batch['experiments']}"
        return [_missing(scratch, f"< {BATCH_SECONDS:g} s", why), _missing(noop, f"< {NOOP_SECONDS:g} s", why)]
    results = []
    for name, key, limit in ((scratch, "from_scratch", BATCH_SECONDS), (noop, "noop", NOOP_SECONDS)):
        outcome = batch[key]
        ok = outcome["returncode"] == 0 and outcome["seconds"] < limit
        results.append(Target(name, f"< {limit:g} s", f"{outcome['seconds']:.1f} s" + ("" if outcome["returncode"] == 0 else " (failed)"), ok, outcome["seconds"]))
    return results


def dask_targets(batch: dict[str, Any] | None) -> list[Target]:
    """Issue 13: the batch of 100 through two Dask workers at most 10 % slower than --jobs 2; its no-op rerun < 5 s."""
    overhead = f"batch of {BATCH_EXPERIMENTS} on a local two-worker Dask cluster vs --jobs 2, overhead"
    noop = "batch no-op rerun through Dask"
    dask = None if batch is None else batch.get("dask")
    if dask is None or batch["experiments"] != BATCH_EXPERIMENTS:
        why = "batch skipped" if batch is None else ("Dask batch skipped" if dask is None else f"batch of {batch['experiments']}")
        return [_missing(overhead, f"< {DASK_OVERHEAD:.0%}", why), _missing(noop, f"< {NOOP_SECONDS:g} s", why)]
    local, remote, rerun = batch["from_scratch"], dask["from_scratch"], dask["noop"]
    if local["returncode"] != 0 or remote["returncode"] != 0:
        first = Target(overhead, f"< {DASK_OVERHEAD:.0%}", "a batch failed", False)
    else:
        ratio = remote["seconds"] / local["seconds"] - 1.0
        first = Target(overhead, f"< {DASK_OVERHEAD:.0%}", f"{ratio:+.1%}", ratio < DASK_OVERHEAD, ratio)
    ok = rerun["returncode"] == 0 and rerun["seconds"] < NOOP_SECONDS
    return [first, Target(noop, f"< {NOOP_SECONDS:g} s", f"{rerun['seconds']:.1f} s" + ("" if rerun["returncode"] == 0 else " (failed)"), ok, rerun["seconds"])]


def evaluate_targets(
    runs: list[dict[str, Any]], batch: dict[str, Any] | None, startup: dict[str, Any] | None = None, rls_core: dict[str, Any] | None = None
) -> list[Target]:
    """Every target of issues 16, 7 and 13: memory, Table III, speed, growth, start-up, RLS kernel, batch, Dask."""
    return [
        *memory_targets(runs), *table3_targets(runs), *speed_targets(runs), *linear_targets(runs), startup_target(startup),
        rls_kernel_target(rls_core), *batch_targets(batch), *dask_targets(batch),
    ]


def kinematics_target(core: dict[str, Any] | None) -> list[Target]:
    """Issue 3: positions + fuse computations on 1M samples of three chains well under a second."""
    if core is None:
        return []
    seconds = core["seconds"]
    name = f"positions + fuse computations, {core['samples'] // 1000}k samples, 3 chains (in memory)"
    return [Target(name, f"< {core['target_s']:g} s", f"{seconds:.2f} s", bool(core["met"]), seconds)]
