"""The Dask targets of the benchmark suite (issue 13): overhead against --jobs 2, and the no-op rerun."""

from __future__ import annotations

import pytest

from benchmarks.output import batch_rows
from benchmarks.targets import BATCH_EXPERIMENTS, dask_targets


def outcome(seconds: float, returncode: int = 0) -> dict:
    return {"seconds": seconds, "peak_rss_mb": 100.0, "returncode": returncode, "succeeded": 100, "failed": 0, "experiments_that_ran_a_stage": 100}


def batch(local_s: float, dask_s: float, noop_s: float, experiments: int = BATCH_EXPERIMENTS, dask_code: int = 0) -> dict:
    dask = {"workers": 2, "from_scratch": outcome(dask_s, dask_code), "noop": outcome(noop_s)}
    return {"experiments": experiments, "duration_s": 60.0, "jobs": 2, "from_scratch": outcome(local_s), "noop": outcome(1.0), "dask": dask}


@pytest.mark.parametrize(
    ("local_s", "dask_s", "noop_s", "met", "measured"),
    [
        (70.0, 73.5, 1.5, (True, True), ("+5.0%", "1.5 s")),
        (70.0, 63.0, 4.9, (True, True), ("-10.0%", "4.9 s")),
        (70.0, 77.0, 1.5, (False, True), ("+10.0%", "1.5 s")),  # exactly 10 %: not under
        (70.0, 84.0, 5.0, (False, False), ("+20.0%", "5.0 s")),
    ],
)
def test_overhead_and_noop_targets(local_s, dask_s, noop_s, met, measured):
    targets = dask_targets(batch(local_s, dask_s, noop_s))
    assert tuple(t.met for t in targets) == met and tuple(t.measured for t in targets) == measured


def test_a_failed_dask_batch_does_not_meet_the_target():
    overhead, _ = dask_targets(batch(70.0, 10.0, 1.0, dask_code=1))
    assert overhead.met is False and overhead.measured == "a batch failed"


@pytest.mark.parametrize(("document", "why"), [(None, "batch skipped"), ({**batch(70.0, 71.0, 1.0), "dask": None}, "Dask batch skipped"),
                                               (batch(70.0, 71.0, 1.0, experiments=10), "batch of 10")])
def test_targets_not_measured_say_why(document, why):
    assert [(t.met, t.measured) for t in dask_targets(document)] == [(None, f"not measured ({why})")] * 2


def test_rows_show_both_ways_of_running_the_batch():
    steps = [row[2] for row in batch_rows(batch(70.0, 71.0, 1.0))]
    assert steps == ["batch --jobs 2 from scratch", "batch --jobs 2 no-op rerun",
                     "batch --scheduler (2 Dask workers) from scratch", "batch --scheduler (2 Dask workers) no-op rerun"]
