"""Stage check: Table III means against an independent computation, windows, chunking."""

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from plpipe.core.check import IntervalSums, check_window, interval_statistics
from plpipe.io import columns as tables
from plpipe.io.experiment import RunOptions
from plpipe.runner.pipeline import run_experiment
from plpipe.stages import check

DEMO = Path(__file__).resolve().parents[2] / "raw" / "demo-weaving"
MEAN_TOL = 1e-12  # [m]


def run_check(folder, root):
    options = RunOptions(processed_root=root / "p", reports_root=root / "r")
    return run_experiment(folder, options, until="check").context.processed


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    root = tmp_path_factory.mktemp("check")
    processed = run_check(DEMO, root)
    return processed, json.loads((processed / "check.json").read_text())


def test_means_match_an_independent_computation(demo):
    processed, document = demo
    frames = [pd.read_parquet(processed / f"{name}.parquet") for name in ("ingest", "positions", "fused", "bias")]
    data = pd.concat([frames[0], frames[1].drop(columns="t"), frames[2].drop(columns="t"), frames[3].drop(columns="t")], axis=1)
    window = data[np.isfinite(data["yr_lo"]) & np.isfinite(data["yr_hi"])]
    lo, hi = window["yr_lo"].mean(), window["yr_hi"].mean()
    assert document["true_range_m"] == pytest.approx([lo, hi], abs=MEAN_TOL)
    assert document["samples"] == len(window)
    assert document["window_s"] == [window["t"].iloc[0], window["t"].iloc[-1]]
    for name in ("manipulator", "pl1", "pl2", "mle"):
        entry = document["systems"][name]
        before, after = window[f"{name}_y"].mean(), window[f"{name}_y_corr"].mean()
        assert entry["mean_y_before_m"] == pytest.approx(before, abs=MEAN_TOL)
        assert entry["mean_y_after_m"] == pytest.approx(after, abs=MEAN_TOL)
        assert entry["inside_after"] == bool(lo <= after <= hi)
        share = ((window[f"{name}_y_corr"] >= window["yr_lo"]) & (window[f"{name}_y_corr"] <= window["yr_hi"])).mean()
        assert entry["share_inside_after"] == pytest.approx(share, abs=1e-15)
    assert document["passed"] is True and document["passed_before"] is False
    for pair in document["consistency"]["pairs"]:
        a, b = pair["a"], pair["b"]
        dx, dy = (window[f"{a}_{q}_corr"] - window[f"{b}_{q}_corr"] for q in "xy")
        sxx, sxy, syy = (window[f"{a}_{k}"] + window[f"{b}_{k}"] for k in ("sxx", "sxy", "syy"))
        nis = (syy * dx**2 - 2 * sxy * dx * dy + sxx * dy**2) / (sxx * syy - sxy**2)
        assert pair["rms_x_m"] == pytest.approx(np.sqrt((dx**2).mean()), rel=1e-12)
        assert pair["rms_y_m"] == pytest.approx(np.sqrt((dy**2).mean()), rel=1e-12)
        assert pair["normalised_rms"] == pytest.approx(np.sqrt(nis.mean() / 2), rel=1e-9)
    assert set(document["resolution"]) == {"pose", "systems", "mle", "ratio"}


def test_chunked_reading_gives_the_same_document(demo, tmp_path, monkeypatch):
    _, whole = demo
    monkeypatch.setattr(check, "CHUNK_ROWS", 333)
    monkeypatch.setattr(tables, "CHUNK_ROWS", 333)
    chunked = json.loads((run_check(DEMO, tmp_path) / "check.json").read_text())
    for name, entry in whole["systems"].items():
        for key, value in entry.items():
            assert chunked["systems"][name][key] == pytest.approx(value, rel=1e-12, abs=1e-15)
    assert chunked["true_range_m"] == pytest.approx(whole["true_range_m"], rel=1e-13)
    for key in ("pairs", "pairs_before"):
        for cut, one in zip(chunked["consistency"][key], whole["consistency"][key]):
            assert cut == {k: pytest.approx(v, rel=1e-12) if isinstance(v, float) else v for k, v in one.items()}
    assert chunked["coverage"] == whole["coverage"] and chunked["verdict"] == whole["verdict"] == "passed"


def test_window_limits_the_samples(tmp_path):
    folder = tmp_path / "exp"
    shutil.copytree(DEMO, folder)
    toml = folder / "experiment.toml"
    text = toml.read_text().replace("t_start = 0.01", "t_start = 5.0").replace("t_end = 20.01", "t_end = 10.0")
    toml.write_text(text)
    document = json.loads((run_check(folder, tmp_path) / "check.json").read_text())
    assert document["window_s"][0] >= 5.0 and document["window_s"][1] <= 10.0
    assert document["samples"] == pytest.approx(5.0 * 250, abs=2)


def test_bounds_are_included_and_sums_add_up():
    y = np.array([1.0, 2.0, 3.0])
    stats = interval_statistics(y, np.full(3, 1.0), np.full(3, 3.0), (2.0, 2.0))
    assert stats.inside and stats.share_inside == 1.0 and stats.rms_outside_m == 0.0
    below = interval_statistics(np.array([0.0]), np.array([1.0]), np.array([3.0]), (1.0, 3.0))
    assert not below.inside and below.rms_outside_m == 1.0
    rng = np.random.default_rng(0)
    y, lo = rng.normal(size=100), rng.normal(size=100) - 1
    hi = lo + 1.5
    split = IntervalSums().add(y[:37], lo[:37], hi[:37]).add(y[37:], lo[37:], hi[37:])
    chunked, whole = split.statistics((0.0, 1.0)), interval_statistics(y, lo, hi, (0.0, 1.0))
    assert chunked.mean_y_m == pytest.approx(whole.mean_y_m, abs=1e-15) and chunked.share_inside == whole.share_inside
    assert chunked.rms_outside_m == pytest.approx(whole.rms_outside_m, rel=1e-14)
    mask = check_window(np.arange(5.0), np.array([0, np.nan, 0, 0, 0.0]), np.zeros(5), 1.0, 3.0)
    assert mask.tolist() == [False, False, True, True, False]
