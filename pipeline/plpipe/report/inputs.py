"""Everything the report of one experiment is made from, checked once on construction."""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from plpipe.errors import InputError
from plpipe.report.style import MLE
from plpipe.report.tables import field as required_field
from plpipe.report.tables import systems_mle_last

XY = tuple[np.ndarray, np.ndarray]  # x and y columns [m]
COVARIANCE = ("sxx", "sxy", "syy")  # entries of the 2x2 resolution covariance (Eq. 5) [m^2]
CHECK_KEYS = ("experiment", "samples", "window_s", "true_range_m", "systems", "passed")
ESTIMATE_KEYS = ("mean_y_before_m", "mean_y_after_m", "inside_before", "inside_after")


def _require_columns(frame: pd.DataFrame | None, columns: list[str], name: str) -> None:
    if not isinstance(frame, pd.DataFrame):
        raise InputError(f"expected a DataFrame, got {type(frame).__name__}", where=name)
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", where=name)


@dataclass(frozen=True)
class ReportInputs:
    """Inputs of :func:`plpipe.report.html.render_report` for one experiment.

    Attributes
    ----------
    check : dict
        ``check.json``: window, true range, per-system means and the
        ``resolution`` dict at the mean pose.
    ingest : DataFrame
        ``yr_lo``, ``yr_hi`` [m] (laser range, Eq. 31).
    positions : DataFrame
        ``t`` [s] (the time axis of every frame), ``<system>_x|_y|_sxx|_sxy|_syy`` [m, m^2].
    fused : DataFrame
        ``mle_x|_y|_sxx|_sxy|_syy`` (Eq. 11-12).
    bias : DataFrame
        ``<system>_bias<j>`` [rad], ``<system>_x_corr|_y_corr``, ``mle_x_corr|_y_corr`` [m] (Eq. 35).
    provenance : dict
        ``plpipe_version, config_hash, inputs [{path, sha256, bytes}], lambda, mode, engine, created_utc``.
    rls_diagnostics : dict
        Whatever the RLS stage reports (warnings, information eigenvalues, wind-up...).
    metadata : dict
        ``[experiment]`` of experiment.toml (id, description, date): untrusted text.
    truth : DataFrame or None
        ``t``, ``x``, ``y`` [s, m] of the true end-effector (simulated data only).

    All frames must have the same number of rows, sample for sample; other
    columns (their own ``t``...) are allowed and ignored.
    """

    check: Mapping[str, Any]
    ingest: pd.DataFrame
    positions: pd.DataFrame
    fused: pd.DataFrame
    bias: pd.DataFrame
    provenance: Mapping[str, Any]
    rls_diagnostics: Mapping[str, Any] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    truth: pd.DataFrame | None = None

    def __post_init__(self) -> None:
        for key in CHECK_KEYS:
            required_field(self.check, key, "check")
        systems = self.systems
        if not systems:
            raise InputError("check lists no system besides the MLE", where="check.systems")
        for name in self.estimates:
            entry = required_field(self.check["systems"], name, "check.systems")
            for key in ESTIMATE_KEYS:
                required_field(entry, key, f"check.systems.{name}")
        _require_columns(self.ingest, ["yr_lo", "yr_hi"], "ingest")
        position_columns = [f"{s}_{q}" for s in systems for q in ("x", "y", *COVARIANCE)]
        _require_columns(self.positions, ["t", *position_columns], "positions")
        _require_columns(self.fused, [f"{MLE}_{q}" for q in ("x", "y", *COVARIANCE)], "fused")
        corrected = [f"{s}_{q}_corr" for s in (*systems, MLE) for q in ("x", "y")]
        _require_columns(self.bias, corrected, "bias")
        if self.truth is not None:
            _require_columns(self.truth, ["t", "x", "y"], "truth")
        lengths = {name: len(getattr(self, name)) for name in ("ingest", "positions", "fused", "bias")}
        if len(set(lengths.values())) != 1:
            raise InputError(f"frames differ in length: {lengths}", where="report inputs")

    @property
    def experiment(self) -> str:
        """Experiment name (from the check dict, else the metadata id)."""
        return str(self.check.get("experiment") or self.metadata.get("id") or "experiment")

    @property
    def systems(self) -> tuple[str, ...]:
        """Measuring systems in config order, the reference first; the MLE excluded."""
        return tuple(name for name in systems_mle_last(self.check["systems"]) if name != MLE)

    @property
    def estimates(self) -> tuple[str, ...]:
        """Every system then the MLE: the series of Fig. 9-10 and Table III."""
        return (*self.systems, MLE)

    @property
    def t(self) -> np.ndarray:
        """Sample times [s], shape (n,)."""
        return self.positions["t"].to_numpy(dtype=float)

    def laser(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times and bounds of the laser range of existence of the true y (Eq. 31) [s, m, m]."""
        return self.t, self.ingest["yr_lo"].to_numpy(), self.ingest["yr_hi"].to_numpy()

    def _column(self, name: str, quantity: str) -> np.ndarray:
        """``<name>_<quantity>`` from the fused frame for the MLE, else from positions."""
        frame = self.fused if name == MLE else self.positions
        return frame[f"{name}_{quantity}"].to_numpy()  # no copy: long logs arrive in single precision

    def xy_before(self) -> dict[str, XY]:
        """Position of every estimate before bias removal [m]."""
        return {name: (self._column(name, "x"), self._column(name, "y")) for name in self.estimates}

    def xy_after(self) -> dict[str, XY]:
        """Position of every estimate after bias removal (Eq. 35) [m]."""
        def corrected(name: str, quantity: str) -> np.ndarray:
            return self.bias[f"{name}_{quantity}_corr"].to_numpy()

        return {name: (corrected(name, "x"), corrected(name, "y")) for name in self.estimates}

    def covariances(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """``(sxx, sxy, syy)`` of every estimate at every sample (Eq. 5, 12) [m^2]."""
        return {name: tuple(self._column(name, q) for q in COVARIANCE) for name in self.estimates}

    def bias_columns(self) -> dict[str, list[str]]:
        """``<system>_bias<j>`` columns of every system, by joint number (systems without any left out)."""
        found = {}
        for system in self.systems:
            pattern = re.compile(rf"{re.escape(system)}_bias(\d+)")
            joints = {int(m.group(1)): c for c in self.bias.columns if (m := pattern.fullmatch(str(c)))}
            if joints:
                found[system] = [joints[j] for j in sorted(joints)]
        return found
