"""The targets of issue 7, evaluated on the suite's results.

A target whose measurement is not part of the run (a size or the batch was
skipped) is reported as not measured (``met`` is None).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

TARGET_SAMPLES = 1_000_000  # size of the speed and 1.5 GB targets
LONG_SAMPLES = 10_000_000  # a 3-hour log at 1 kHz
BIAS_RATIO = 25.0  # [1] bias stage vs the baseline's RLS
RUN_RATIO = 8.0  # [1] plpipe run vs the whole baseline (Parquet input)
RUN_RSS_MB = 1500.0  # [MB] peak RSS of plpipe run at TARGET_SAMPLES
LONG_RSS_MB = 4000.0  # [MB] peak RSS of plpipe run at LONG_SAMPLES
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


def bias_target(runs: list[dict[str, Any]]) -> Target:
    """bias stage >= 25x faster than the baseline's RLS at 1M samples."""
    name = f"bias stage vs baseline RLS (filterpy), {TARGET_SAMPLES // 1_000_000}M samples"
    run = _find(runs, TARGET_SAMPLES)
    if run is None or "bias" not in run.get("stages", {}) or not run.get("baseline"):
        return _missing(name, f">= {BIAS_RATIO:g}x", "no 1M run with stages and baseline")
    return _at_least(name, BIAS_RATIO, run["baseline"]["seconds"]["rls"] / run["stages"]["bias"]["seconds"])


def run_targets(runs: list[dict[str, Any]]) -> list[Target]:
    """plpipe run >= 8x faster than the whole baseline at 1M (Parquet), peak RSS <= 1.5 GB."""
    speed = "plpipe run vs whole baseline, 1M samples, Parquet"
    memory = "plpipe run peak RSS, 1M samples, Parquet"
    run = _find(runs, TARGET_SAMPLES, "parquet")
    if run is None:
        return [_missing(speed, f">= {RUN_RATIO:g}x", "no 1M Parquet run"), _missing(memory, f"<= {RUN_RSS_MB:g} MB", "no 1M Parquet run")]
    if run["plpipe_run"]["returncode"] != 0:
        failed = f"plpipe run failed (exit {run['plpipe_run']['returncode']})"
        return [Target(speed, f">= {RUN_RATIO:g}x", failed, False), Target(memory, f"<= {RUN_RSS_MB:g} MB", failed, False)]
    memory_target = _at_most(memory, RUN_RSS_MB, run["plpipe_run"]["peak_rss_mb"], "MB")
    if not run.get("baseline"):
        return [_missing(speed, f">= {RUN_RATIO:g}x", "no baseline"), memory_target]
    ratio = run["baseline"]["total_seconds"] / run["plpipe_run"]["seconds"]
    return [_at_least(speed, RUN_RATIO, ratio), memory_target]


def linear_targets(runs: list[dict[str, Any]]) -> list[Target]:
    """Time and peak RSS of plpipe run grow at most linearly: slope over the two largest sizes, per format."""
    targets = []
    for fmt in sorted({r["format"] for r in runs}):
        done = [r for r in runs if r["format"] == fmt and r["samples"] >= LINEAR_FROM_SAMPLES and r["plpipe_run"]["returncode"] == 0]
        sized = sorted(done, key=lambda r: r["samples"])[-2:]
        for quantity, key in (("time", "seconds"), ("peak RSS", "peak_rss_mb")):
            name = f"plpipe run {quantity} linear in samples, {fmt} (log-log slope)"
            if len(sized) < 2:
                targets.append(_missing(name, f"<= {LINEAR_SLOPE:g}", f"needs two sizes >= {LINEAR_FROM_SAMPLES}"))
                continue
            slope = loglog_slope([r["samples"] for r in sized], [r["plpipe_run"][key] for r in sized])
            span = f"{sized[0]['label']} -> {sized[1]['label']}"
            targets.append(Target(f"{name} {span}", f"<= {LINEAR_SLOPE:g}", f"{slope:.2f}", slope <= LINEAR_SLOPE, slope))
    return targets


def long_log_targets(runs: list[dict[str, Any]]) -> list[Target]:
    """10 million samples complete with peak RSS <= 4 GB, per format."""
    targets = []
    long_runs = [r for r in runs if r["samples"] == LONG_SAMPLES]
    if not long_runs:
        return [_missing("plpipe run completes, 10M samples, peak RSS", f"<= {LONG_RSS_MB:g} MB", "no 10M run")]
    for run in long_runs:
        name = f"plpipe run completes, 10M samples, {run['format']}, peak RSS"
        outcome = run["plpipe_run"]
        if outcome["returncode"] != 0:
            targets.append(Target(name, f"<= {LONG_RSS_MB:g} MB", f"failed (exit {outcome['returncode']})", False))
        else:
            targets.append(_at_most(name, LONG_RSS_MB, outcome["peak_rss_mb"], "MB"))
    return targets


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


def evaluate_targets(runs: list[dict[str, Any]], batch: dict[str, Any] | None) -> list[Target]:
    """Every target of issues 7 and 13, in the issues' order."""
    return [bias_target(runs), *run_targets(runs), *linear_targets(runs), *long_log_targets(runs), *batch_targets(batch), *dask_targets(batch)]


def kinematics_target(core: dict[str, Any] | None) -> list[Target]:
    """Issue 3: positions + fuse computations on 1M samples of three chains well under a second."""
    if core is None:
        return []
    seconds = core["seconds"]
    name = f"positions + fuse computations, {core['samples'] // 1000}k samples, 3 chains (in memory)"
    return [Target(name, f"< {core['target_s']:g} s", f"{seconds:.2f} s", bool(core["met"]), seconds)]
