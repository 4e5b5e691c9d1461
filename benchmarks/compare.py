"""Does the baseline compute the same numbers as plpipe? Compare it with plpipe's outputs.

plpipe's processed tables (``ingest``, ``positions``, ``fused``, ``bias``
Parquet files and ``check.json``) are read column by column with pyarrow and
compared with the baseline's arrays, quantity by quantity, elementwise:
``|baseline - plpipe| <= atol + rtol max|plpipe|`` (max over the column, so
that entries near zero, like an off-diagonal covariance, are held to the
column's scale). Biases and corrected
positions are compared on the samples the baseline's filterpy loop ran on
(online RLS is causal, so those samples do not depend on the rest of the
log); the Table III means after bias removal only when it ran on all of them.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from benchmarks.baseline import BaselineRun, read_setup

MLE = "mle"


@dataclass(frozen=True)
class Tolerance:
    """Elementwise tolerance ``atol + rtol max|reference|`` of one quantity (max over a column)."""

    atol: float
    rtol: float = 0.0


# FK, Jacobian and fusion differ only by rounding (operation order, inv vs closed form);
# the two RLS forms (filterpy's covariance update, plpipe's information form) by ~1e-13 rad.
TOLERANCES = {
    "time": Tolerance(0.0),  # [s] the same parsed numbers
    "joint angles": Tolerance(1e-12),  # [rad]
    "laser interval": Tolerance(1e-12),  # [m]
    "positions": Tolerance(1e-12),  # [m]
    "posture": Tolerance(1e-12),  # [rad]
    "covariances": Tolerance(0.0, 1e-9),  # [m^2] relative
    "mle position": Tolerance(1e-12),  # [m]
    "mle covariance": Tolerance(0.0, 1e-9),  # [m^2] relative
    "biases": Tolerance(1e-10),  # [rad]
    "corrected positions": Tolerance(1e-10),  # [m]
    "true range": Tolerance(1e-12),  # [m]
    "means before": Tolerance(1e-12),  # [m]
    "means after": Tolerance(1e-10),  # [m]
}


@dataclass(frozen=True)
class Agreement:
    """How closely one quantity agrees.

    Attributes
    ----------
    quantity : str
        A key of TOLERANCES.
    values : int
        Number of values compared.
    max_abs_difference : float
        Largest ``|baseline - plpipe|`` (SI unit of the quantity).
    max_abs_value : float
        Largest ``|plpipe|``, for scale.
    atol, rtol : float
        The tolerance.
    ok : bool
        Every value within tolerance (and the shapes agree).
    """

    quantity: str
    values: int
    max_abs_difference: float
    max_abs_value: float
    atol: float
    rtol: float
    ok: bool


class _Accumulator:
    """Running maxima of one quantity over its columns."""

    def __init__(self, quantity: str):
        self.quantity = quantity
        self.tolerance = TOLERANCES[quantity]
        self.values = 0
        self.difference = 0.0
        self.scale = 0.0
        self.ok = True

    def add(self, baseline: np.ndarray, reference: np.ndarray) -> None:
        baseline = np.asarray(baseline, dtype=float)
        reference = np.asarray(reference, dtype=float)
        self.values += int(reference.size)
        if baseline.shape != reference.shape:
            self.ok = False
            return
        compared = ~(np.isnan(baseline) & np.isnan(reference))  # NaN in both: no laser data at that sample
        kept = reference[compared]
        difference = np.abs(baseline[compared] - kept)
        difference[np.isnan(difference)] = np.inf  # NaN on one side only
        scale = float(np.abs(kept).max()) if kept.size else 0.0
        self.ok &= bool(np.all(difference <= self.tolerance.atol + self.tolerance.rtol * scale))
        self.difference = max(self.difference, float(difference.max()) if difference.size else 0.0)
        self.scale = max(self.scale, scale)

    def result(self) -> Agreement:
        return Agreement(self.quantity, self.values, self.difference, self.scale, self.tolerance.atol, self.tolerance.rtol, self.ok)


def _columns(path: Path, names: list[str], rows: int | None = None) -> Iterator[tuple[str, np.ndarray]]:
    """Each named column of a processed table (its first ``rows`` rows when given), one at a time."""
    for name in names:
        values = pq.read_table(path, columns=[name]).column(name).to_numpy()
        yield name, values if rows is None else values[:rows]


def _compare_table(
    result: dict[str, _Accumulator], path: Path, pairs: dict[str, tuple[str, Callable[[], np.ndarray]]], rows: int | None = None
) -> None:
    """Compare plpipe column -> (quantity, baseline values) for every pair."""
    for name, values in _columns(path, list(pairs), rows):
        quantity, baseline = pairs[name]
        result.setdefault(quantity, _Accumulator(quantity)).add(baseline(), values)


def compare_with_plpipe(run: BaselineRun, folder: str | Path, processed: str | Path) -> list[Agreement]:
    """Compare a baseline run with plpipe's processed outputs of the same experiment.

    Parameters
    ----------
    run : BaselineRun
        The baseline's results.
    folder : str or Path
        The experiment folder (for the system names).
    processed : str or Path
        plpipe's ``processed/<experiment>/`` folder.

    Returns
    -------
    list of Agreement
        One per quantity compared, in the order of TOLERANCES.
    """
    processed = Path(processed)
    chains = read_setup(folder).chains
    names = [chain.name for chain in chains]
    result: dict[str, _Accumulator] = {}
    logs, poses = run.logs, run.poses
    ingest = {"t": ("time", lambda: logs.t), "yr_lo": ("laser interval", lambda: logs.yr_lo), "yr_hi": ("laser interval", lambda: logs.yr_hi)}
    for chain in chains:
        for j in range(chain.links_m.size):
            ingest[f"{chain.name}_theta{j + 1}"] = ("joint angles", lambda c=chain.name, j=j: logs.theta[c][:, j])
    _compare_table(result, processed / "ingest.parquet", ingest)
    positions = {}
    for name in names:
        pose = poses[name]
        positions[f"{name}_x"] = ("positions", lambda p=pose: p.xy[:, 0])
        positions[f"{name}_y"] = ("positions", lambda p=pose: p.xy[:, 1])
        positions[f"{name}_phi"] = ("posture", lambda p=pose: p.phi)
        for key, (r, c) in {"sxx": (0, 0), "sxy": (0, 1), "syy": (1, 1)}.items():
            positions[f"{name}_{key}"] = ("covariances", lambda p=pose, r=r, c=c: p.covariance[:, r, c])
    _compare_table(result, processed / "positions.parquet", positions)
    fused = {
        "mle_x": ("mle position", lambda: run.fused.xy[:, 0]),
        "mle_y": ("mle position", lambda: run.fused.xy[:, 1]),
        **{f"mle_{key}": ("mle covariance", lambda r=r, c=c: run.fused.covariance[:, r, c]) for key, (r, c) in {"sxx": (0, 0), "sxy": (0, 1), "syy": (1, 1)}.items()},
    }
    _compare_table(result, processed / "fused.parquet", fused)
    if run.rls_samples:
        labels = [f"{chain.name}_bias{j + 1}" for chain in chains for j in range(chain.links_m.size)]
        bias = {label: ("biases", lambda i=i: run.bias[:, i]) for i, label in enumerate(labels)}
        for name in [*names, MLE]:
            bias[f"{name}_x_corr"] = ("corrected positions", lambda n=name: run.corrected[n][: run.rls_samples, 0])
            bias[f"{name}_y_corr"] = ("corrected positions", lambda n=name: run.corrected[n][: run.rls_samples, 1])
        _compare_table(result, processed / "bias.parquet", bias, rows=run.rls_samples)
    _compare_means(result, run, json.loads((processed / "check.json").read_text(encoding="utf-8")))
    return [result[q].result() for q in TOLERANCES if q in result]


def _compare_means(result: dict[str, _Accumulator], run: BaselineRun, check: dict[str, Any]) -> None:
    """Table III: the true range, the means before and (whole-log RLS only) after."""
    result.setdefault("true range", _Accumulator("true range")).add(run.means["true_range_m"], check["true_range_m"])
    quantities = [("means before", "mean_y_before_m")] + ([("means after", "mean_y_after_m")] if run.rls_complete else [])
    for quantity, key in quantities:
        names = list(check["systems"])
        baseline = [run.means[name][key] if name in run.means else np.nan for name in names]
        result.setdefault(quantity, _Accumulator(quantity)).add(baseline, [check["systems"][name][key] for name in names])


def agreement_summary(agreements: list[Agreement]) -> dict[str, Any]:
    """JSON-ready: all ok?, and every quantity."""
    return {"ok": all(a.ok for a in agreements), "quantities": [asdict(a) for a in agreements]}
