"""The targets of issues 16 and 7 (benchmarks.targets), met and not met, and the results JSON."""

from __future__ import annotations

import json
from datetime import datetime

import numpy as np
import pytest

from benchmarks import data
from benchmarks.targets import (
    BATCH_EXPERIMENTS,
    evaluate_targets,
    huge_target,
    linear_targets,
    memory_targets,
    rls_kernel_target,
    speed_targets,
    startup_target,
    table3_targets,
)


def run(samples, fmt="parquet", seconds=4.0, rss=400.0, code=0, rls_seconds=30.0, baseline_seconds=60.0, rerun_seconds=1.0, table3=None):
    """One run of the results document, as the suite writes it (a failed plpipe run stops there)."""
    document = {"samples": samples, "label": data.size_label(samples), "format": fmt, "plpipe_run": {"seconds": seconds, "peak_rss_mb": rss, "returncode": code}}
    if code != 0:
        return document
    document.update({
        "stages": {"bias": {"seconds": 0.5}},
        "bias_rerun": {"seconds": rerun_seconds, "peak_rss_mb": 300.0, "returncode": 0, "lambda": 0.99999},
        "baseline": {"seconds": {"rls": rls_seconds}, "total_seconds": baseline_seconds},
    })
    if table3 is not None:
        document["table3"] = table3
    return document


def by_name(targets):
    return {t.name: t for t in targets}


@pytest.mark.parametrize(
    ("short_rss", "long_rss", "met", "growth"),
    [(700.0, 1000.0, (True, True), 1000.0 / 700.0), (700.0, 1001.0, (False, True), 1001.0 / 700.0),
     (600.0, 950.0, (True, False), 950.0 / 600.0), (800.0, 1200.0, (False, True), 1.5)],
)
def test_memory_at_10m_and_its_growth(short_rss, long_rss, met, growth):
    runs = [run(1_000_000, rss=short_rss), run(10_000_000, rss=long_rss)]
    targets = by_name(memory_targets(runs))
    peak = targets["plpipe run peak RSS, 10M samples, parquet"]
    ratio = targets["plpipe run peak RSS growth, 1M -> 10M samples, parquet"]
    assert (peak.met, ratio.met) == met
    assert peak.value == long_rss and peak.goal == "<= 1000 MB"
    assert ratio.value == pytest.approx(growth) and ratio.goal == "<= 1.5"


def test_memory_targets_per_format_and_a_failed_long_run():
    runs = [run(1_000_000, "csv"), run(10_000_000, "csv", code=137), run(1_000_000), run(10_000_000, rss=500.0)]
    targets = by_name(memory_targets(runs))
    assert targets["plpipe run peak RSS, 10M samples, csv"].met is False
    assert targets["plpipe run peak RSS, 10M samples, csv"].measured == "plpipe run failed (exit 137)"
    assert targets["plpipe run peak RSS growth, 1M -> 10M samples, csv"].met is False
    assert targets["plpipe run peak RSS, 10M samples, parquet"].met is True


@pytest.mark.parametrize(("rss", "code", "met"), [(1500.0, 0, True), (1400.0, 0, True), (1501.0, 0, False), (900.0, 1, False)])
def test_huge_run_completes_under_1_5_gb_with_its_time(rss, code, met):
    target = huge_target([run(100_000_000, seconds=1234.4, rss=rss, code=code)])
    assert target.met is met
    assert target.measured == (f"{rss:.0f} MB in 1234 s" if code == 0 else "plpipe run failed (exit 1)")


def test_huge_run_is_opt_in():
    target = huge_target([run(10_000_000), run(100_000_000, "csv")])
    assert target.met is None and "--sizes 100M" in target.measured


@pytest.mark.parametrize(("ok", "difference", "flags", "met"), [(True, 3e-18, True, True), (False, 2e-12, True, False), (False, 0.0, False, False)])
def test_table3_target_follows_the_comparison(ok, difference, flags, met):
    comparison = {"ok": ok, "max_abs_difference_m": difference, "flags_equal": flags}
    (target,) = table3_targets([run(1_000_000), run(100_000_000, table3=comparison)])
    assert target.met is met and target.value == difference
    assert target.name == "streamed Table III = whole-column Table III, 100M samples, parquet"
    assert ("flags differ" in target.measured) is not flags


def test_a_table3_check_that_failed_to_run_is_not_met():
    (target,) = table3_targets([run(100_000_000, table3={"ok": False, "error": "MemoryError", "max_abs_difference_m": None, "flags_equal": False})])
    assert target.met is False and target.measured == "the comparison failed to run"


@pytest.mark.parametrize(
    ("baseline_seconds", "rls_seconds", "rerun_seconds", "met"),
    [(60.0, 25.0, 1.0, (True, True)), (59.9, 24.9, 1.0, (False, False)), (80.0, 30.0, 1.5, (True, False))],
)
def test_speed_targets_at_1m(baseline_seconds, rls_seconds, rerun_seconds, met):
    runs = [run(1_000_000, seconds=4.0, baseline_seconds=baseline_seconds, rls_seconds=rls_seconds, rerun_seconds=rerun_seconds)]
    whole, rerun = speed_targets(runs)
    assert (whole.met, rerun.met) == met
    assert whole.value == pytest.approx(baseline_seconds / 4.0) and whole.goal == ">= 15x"
    assert rerun.value == pytest.approx(rls_seconds / rerun_seconds) and rerun.goal == ">= 25x"


def test_a_failed_run_does_not_meet_the_speed_targets():
    whole, rerun = speed_targets([run(1_000_000, code=2)])
    assert whole.met is False and rerun.met is False and rerun.measured == whole.measured == "plpipe run failed (exit 2)"


def test_time_growth_is_the_loglog_slope_of_the_two_largest_sizes():
    runs = [run(100_000, seconds=1.0), run(1_000_000, seconds=5.0), run(10_000_000, seconds=50.0), run(100_000_000, seconds=700.0)]
    (target,) = linear_targets(runs)
    assert target.name.endswith("10M -> 100M") and target.value == pytest.approx(np.log10(14.0)) and target.met is False
    (target,) = linear_targets(runs[:3])
    assert target.value == pytest.approx(1.0) and target.met is True


@pytest.mark.parametrize(("seconds", "met"), [(0.12, True), (0.299, True), (0.3, False), (0.7, False)])
def test_startup_under_0_3_s(seconds, met):
    target = startup_target({"seconds": seconds, "all_seconds": [seconds]})
    assert target.met is met and target.value == seconds


@pytest.mark.parametrize(("fast_seconds", "samples", "met"), [(0.04, 250_000, True), (0.05, 250_000, False), (0.19, 1_000_000, True)])
def test_rls_kernel_per_million_samples(fast_seconds, samples, met):
    target = rls_kernel_target({"fast_seconds": fast_seconds, "samples": samples})
    assert target.met is met and target.value == pytest.approx(fast_seconds * 1e6 / samples)


def test_targets_without_measurements_are_not_met_or_missed():
    targets = evaluate_targets([run(100_000, "csv")], None)
    assert targets and all(t.met is None for t in targets)
    assert all(t.measured.startswith("not measured") for t in targets)


def test_every_target_is_evaluated_when_measured():
    table3 = {"ok": True, "max_abs_difference_m": 0.0, "flags_equal": True}
    runs = [run(100_000, seconds=0.5), run(1_000_000, rss=600.0), run(10_000_000, seconds=40.0, rss=800.0), run(100_000_000, seconds=400.0, rss=900.0, table3=table3)]
    batch = {"experiments": BATCH_EXPERIMENTS, "from_scratch": {"seconds": 100.0, "returncode": 0}, "noop": {"seconds": 2.0, "returncode": 0}, "dask": None}
    targets = evaluate_targets(runs, batch, {"seconds": 0.2}, {"fast_seconds": 0.1, "samples": 1_000_000})
    assert [t.met for t in targets] == [True] * 11 + [None, None]  # the Dask batch was skipped


def test_results_json_is_plain(tmp_path):
    from benchmarks.output import write_results

    runs = [run(1_000_000), run(10_000_000, rss=700.0)]
    dated, latest = write_results({"targets": evaluate_targets(runs, None), "runs": runs}, datetime(2025, 1, 2, 3, 4, 5), tmp_path)
    assert dated.name == "2025-01-02T030405.json" and latest.read_text() == dated.read_text()
    assert json.loads(latest.read_text())["targets"][0] == {
        "name": "plpipe run peak RSS, 10M samples, parquet", "goal": "<= 1000 MB", "measured": "700 MB", "met": True, "value": 700.0
    }
