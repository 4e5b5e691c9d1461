"""Synthetic report inputs: a weaving motion (Eq. 29) with the numbers of the paper's Tables II and III."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import pytest
from plpipe.report.inputs import ReportInputs
from plpipe.report.truth import ErrorSums

SYSTEMS = ("manipulator", "pl1", "pl2")
ESTIMATES = (*SYSTEMS, "mle")
RATE_HZ = 100.0  # [Hz]
# Table III of the paper [m]: means before and after bias removal, and the true range
MEAN_BEFORE_M = {"manipulator": 0.05000, "pl1": 0.04840, "pl2": 0.04861, "mle": 0.04903}
MEAN_AFTER_M = {name: 0.04870 for name in ESTIMATES}
TRUE_RANGE_M = (0.04835, 0.04895)
# Table II of the paper [m]: x and y resolution of the manipulator and of the fusion
RESOLUTION_M = {"manipulator": (6.01e-6, 9.83e-6), "pl1": (4.10e-6, 7.20e-6), "pl2": (4.60e-6, 8.10e-6),
                "mle": (3.43e-6, 5.66e-6)}
CORRELATION = 0.4  # of x and y in every resolution covariance [1]
UNTRUSTED = "<script>alert(1)</script>"
SUMS_REL = 1e-12  # error sums block by block against other blocks (another summation order) [1]
FINAL_BIAS_RAD = {"manipulator": (1e-4, -2e-4, 5e-5), "pl1": (3e-5, 0.0, -4e-5), "pl2": (-2e-5, 1e-5, 0.0)}


def sigma(name: str) -> list[list[float]]:
    rx, ry = RESOLUTION_M[name]
    return [[rx * rx, CORRELATION * rx * ry], [CORRELATION * rx * ry, ry * ry]]


def check_dict(experiment: str, samples: int, window: tuple[float, float], passed: bool = True) -> dict:
    """Check results with the paper's numbers (Table II and III)."""
    lo, hi = TRUE_RANGE_M
    systems = {
        name: {
            "mean_y_before_m": MEAN_BEFORE_M[name],
            "mean_y_after_m": MEAN_AFTER_M[name] if passed or name != "pl1" else 0.04830,
            "inside_before": bool(lo <= MEAN_BEFORE_M[name] <= hi),
            "inside_after": passed or name != "pl1",
            "share_inside_before": 0.25 if name == "manipulator" else 0.875,
            "share_inside_after": 1.0,
            "rms_outside_before_m": 1.05e-3 if name == "manipulator" else 2.5e-5,
            "rms_outside_after_m": 0.0,
        }
        for name in ESTIMATES
    }
    resolution = {
        "pose": {"x_m": 0.444, "y_m": 0.0487, "phi_rad": -np.pi / 2},
        "systems": {
            name: {"theta_rad": [0.1, -0.2, 0.3], "sigma_m2": sigma(name),
                   "resolution_m": dict(zip("xy", RESOLUTION_M[name]))}
            for name in SYSTEMS
        },
        "mle": {"sigma_m2": sigma("mle"), "resolution_m": dict(zip("xy", RESOLUTION_M["mle"]))},
        "ratio": {"x": 3.43 / 6.01, "y": 5.66 / 9.83},
    }
    return {
        "experiment": experiment,
        "samples": samples,
        "window_s": list(window),
        "true_range_m": list(TRUE_RANGE_M),
        "systems": systems,
        "verdict": "passed" if passed else "failed",
        "passed": passed,
        "reasons": [] if passed else ["After bias removal the mean y of pl1, 48.300 mm, lies outside the true range 48.350 mm to 48.950 mm."],
        "warnings": [],
        "consistency": {
            "max_disagreement_m": 1e-3,
            "pairs": [{"a": a, "b": b, "rms_x_m": 1e-5, "rms_y_m": 4e-5, "normalised_rms": 3.5, "consistent": True}
                      for a, b in (("manipulator", "pl1"), ("manipulator", "pl2"), ("pl1", "pl2"))],
            "pairs_before": [],
            "suspects": [],
        },
        "resolution": resolution,
    }


def frames(samples: int, systems: tuple[str, ...] = SYSTEMS, seed: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """ingest, positions, fused, bias and truth columns of a weaving motion at RATE_HZ.

    Columns that are equal share one array, so millions of samples stay cheap.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(samples) / RATE_HZ
    x_true = 0.444 + 0.020 * np.sin(2 * np.pi * t)  # Eq. 29
    y_true = np.full(samples, 0.04870) + 2e-5 * np.sin(2 * np.pi * 3 * t)
    laser_lo = np.full(samples, TRUE_RANGE_M[0]) + rng.normal(0, 1e-5, samples)
    laser_hi = np.full(samples, TRUE_RANGE_M[1]) + rng.normal(0, 1e-5, samples)
    laser_lo[: samples // 20] = np.nan  # the laser starts late
    laser_hi[: samples // 20] = np.nan
    noise = rng.normal(0, 5e-6, samples)
    x_measured, y_corrected = x_true + noise, y_true + noise
    phi = np.full(samples, -np.pi / 2)
    settle = 1.0 - np.exp(-t / (0.2 * t[-1] + 1e-9))  # RLS convergence shape
    ingest = {"t": t, "yr_lo": laser_lo, "yr_hi": laser_hi}
    positions, fused, bias = {"t": t}, {"t": t}, {"t": t}
    for name in (*systems, "mle"):
        target = fused if name == "mle" else positions
        target[f"{name}_x"] = x_measured
        target[f"{name}_y"] = y_corrected + (MEAN_BEFORE_M[name] - 0.04870)
        (sxx, sxy), (_, syy) = sigma(name)
        target.update({f"{name}_sxx": np.full(samples, sxx), f"{name}_sxy": np.full(samples, sxy),
                       f"{name}_syy": np.full(samples, syy)})
        if name != "mle":
            target[f"{name}_phi"] = phi
            bias.update({f"{name}_bias{j}": final * settle for j, final in enumerate(FINAL_BIAS_RAD[name], start=1)})
        bias.update({f"{name}_x_corr": x_measured, f"{name}_y_corr": y_corrected})
    truth = {"t": t, "x": x_true, "y": y_true, "phi": phi}
    tables = {"ingest": ingest, "positions": positions, "fused": fused, "bias": bias, "truth": truth}
    return tables


def rls_diagnostics(samples: int) -> dict:
    """Diagnostics shaped like the RLS stage's: per-unknown lists, weak directions, traces."""
    labels = [f"{s}_bias{j}" for s in SYSTEMS for j in (1, 2, 3)]
    traced = list(range(samples // 25, samples, samples // 25 or 1))
    return {
        "warnings": ["weak excitation along pl1_bias3 & pl2_bias3"],
        "labels": labels,
        "prior_variance": [0.15] * 6 + [1e-10] * 3,
        "settled_after": [400, 420, 380, 300, 310, 0, 0, 0, 0],
        "information_eigenvalues": [2.0e-2, 0.5, 4.5e1, 1.2e2, 3.0e2, 6.4e2, 1.4e3, 2.6e3, 6.5e3],
        "condition_number": 6.0e4,
        "weak_directions": [{"eigenvalue": 2.0e-2, "components": [0.0] * 5 + [0.71, 0.0, 0.0, -0.70],
                             "held_by_prior": False}],
        "windup": False,
        "updates": 1234,
        "excitation": {"min_singular_value": 3.1e-3},
        "trace_samples": traced,
        "trace_variance_growth": [1.0 + 1e-5 * k for k in range(len(traced))],
        "trace_theta": [[1e-4 * k] * len(labels) for k in range(len(traced))],
    }


PROVENANCE = {
    "plpipe_version": "0.1.0",
    "config_hash": "c0ffee" * 4,
    "inputs": [{"path": "raw/demo/log.csv", "sha256": "ab" * 32, "bytes": 123456}],
    "lambda": 1 - 1e-6,
    "mode": "joint",
    "engine": "numpy",
    "created_utc": "2024-05-01T12:00:00Z",
}


def build_inputs(samples: int = 600, truth: bool = True, passed: bool = True, metadata: dict | None = None,
                 diagnostics: dict | None = None, systems: tuple[str, ...] = SYSTEMS) -> ReportInputs:
    """ReportInputs of the synthetic weaving experiment (the laser starts after 5 % of the samples)."""
    data = frames(samples, systems)
    t = data["positions"]["t"]
    window = (float(t[samples // 20]), float(t[-1]))
    check = check_dict("demo-weaving", samples - samples // 20, window, passed)
    check["systems"] = {name: entry for name, entry in check["systems"].items() if name in (*systems, "mle")}
    check["resolution"]["systems"] = {n: e for n, e in check["resolution"]["systems"].items() if n in systems}
    return ReportInputs(
        check=check,
        ingest=data["ingest"],
        positions=data["positions"],
        fused=data["fused"],
        bias=data["bias"],
        provenance=PROVENANCE,
        rls_diagnostics=rls_diagnostics(samples) if diagnostics is None else diagnostics,
        metadata={"id": "demo-weaving", "description": f"weaving {UNTRUSTED} & co", "date": "2024-05-01"}
        if metadata is None else metadata,
        truth=data["truth"] if truth else None,
    )


def assert_same(a, b, where: str = "digest") -> None:
    """Two report digests (or parts of them) equal: arrays exactly (NaN where NaN), error sums to SUMS_REL."""
    if isinstance(a, ErrorSums):
        assert a.samples == b.samples, where
        for name in ("sum_ex", "sum_ey", "sum_squared"):
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=SUMS_REL, abs=0.0), f"{where}.{name}"
    elif dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, Mapping):
        assert list(a) == list(b), where
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{k}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b or (a != a and b != b), where
