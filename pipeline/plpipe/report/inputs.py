"""Everything the report of one experiment is made from, checked once on construction."""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from plpipe.errors import InputError
from plpipe.report.style import MLE
from plpipe.report.tables import field as required_field
from plpipe.report.tables import systems_mle_last

XY = tuple[np.ndarray, np.ndarray]  # x and y columns [m]
Columns = Mapping[str, np.ndarray]  # a table as named 1-D columns of one length
COVARIANCE = ("sxx", "sxy", "syy")  # entries of the 2x2 resolution covariance (Eq. 5) [m^2]
CHECK_KEYS = ("experiment", "samples", "window_s", "true_range_m", "systems", "passed")
ESTIMATE_KEYS = ("mean_y_before_m", "mean_y_after_m", "inside_before", "inside_after")


def _rows(frame: Columns | None, columns: list[str], name: str) -> int:
    """Check that ``frame`` holds ``columns``, 1-D and of one length; return that length."""
    if not isinstance(frame, Mapping):
        raise InputError(f"expected a mapping of column names to arrays, got {type(frame).__name__}", where=name)
    missing = [c for c in columns if c not in frame]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", where=name)
    shapes = {np.shape(frame[c]) for c in columns}
    if len(shapes) != 1 or len(next(iter(shapes))) != 1:
        raise InputError(f"columns must be 1-D of one length, got shapes {sorted(shapes)}", where=name)
    return next(iter(shapes))[0]


@dataclass(frozen=True)
class ReportInputs:
    """Inputs of :func:`plpipe.report.html.render_report` for one experiment.

    Attributes
    ----------
    check : dict
        ``check.json``: window, true range, per-system means and the
        ``resolution`` dict at the mean pose.
    ingest : mapping of str to ndarray, shape (n,)
        ``yr_lo``, ``yr_hi`` [m] (laser range, Eq. 31).
    positions : mapping of str to ndarray, shape (n,)
        ``t`` [s] (the time axis of every frame), ``<system>_x|_y|_sxx|_sxy|_syy`` [m, m^2].
    fused : mapping of str to ndarray, shape (n,)
        ``mle_x|_y|_sxx|_sxy|_syy`` (Eq. 11-12).
    bias : mapping of str to ndarray, shape (n,)
        ``<system>_bias<j>`` [rad], ``<system>_x_corr|_y_corr``, ``mle_x_corr|_y_corr`` [m] (Eq. 35).
    provenance : dict
        ``plpipe_version, config_hash, inputs [{path, sha256, bytes}], lambda, mode, engine, created_utc``.
    rls_diagnostics : dict
        Whatever the RLS stage reports (warnings, information eigenvalues, wind-up...).
    metadata : dict
        ``[experiment]`` of experiment.toml (id, description, date): untrusted text.
    truth : mapping of str to ndarray, shape (m,), or None
        ``t``, ``x``, ``y`` [s, m] of the true end-effector (simulated data only).
    labels : mapping of str to str
        Display label of a system (``[[system]] label``); a system without
        one is shown by its name as written.

    All four tables must have the same number of rows, sample for sample; other
    columns (their own ``t``...) are allowed and ignored.
    """

    check: Mapping[str, Any]
    ingest: Columns
    positions: Columns
    fused: Columns
    bias: Columns
    provenance: Mapping[str, Any]
    rls_diagnostics: Mapping[str, Any] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    truth: Columns | None = None
    labels: Mapping[str, str] = field(default_factory=dict)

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
        position_columns = [f"{s}_{q}" for s in systems for q in ("x", "y", *COVARIANCE)]
        corrected = [f"{s}_{q}_corr" for s in (*systems, MLE) for q in ("x", "y")]
        lengths = {
            "ingest": _rows(self.ingest, ["yr_lo", "yr_hi"], "ingest"),
            "positions": _rows(self.positions, ["t", *position_columns], "positions"),
            "fused": _rows(self.fused, [f"{MLE}_{q}" for q in ("x", "y", *COVARIANCE)], "fused"),
            "bias": _rows(self.bias, corrected, "bias"),
        }
        if self.truth is not None:
            _rows(self.truth, ["t", "x", "y"], "truth")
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
        return np.asarray(self.positions["t"], dtype=float)

    def laser(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times and bounds of the laser range of existence of the true y (Eq. 31) [s, m, m]."""
        return self.t, np.asarray(self.ingest["yr_lo"]), np.asarray(self.ingest["yr_hi"])

    def _column(self, name: str, quantity: str) -> np.ndarray:
        """``<name>_<quantity>`` from the fused frame for the MLE, else from positions."""
        frame = self.fused if name == MLE else self.positions
        return np.asarray(frame[f"{name}_{quantity}"])  # no copy: long logs arrive in single precision

    def xy_before(self) -> dict[str, XY]:
        """Position of every estimate before bias removal [m]."""
        return {name: (self._column(name, "x"), self._column(name, "y")) for name in self.estimates}

    def xy_after(self) -> dict[str, XY]:
        """Position of every estimate after bias removal (Eq. 35) [m]."""
        def corrected(name: str, quantity: str) -> np.ndarray:
            return np.asarray(self.bias[f"{name}_{quantity}_corr"])

        return {name: (corrected(name, "x"), corrected(name, "y")) for name in self.estimates}

    def covariances(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """``(sxx, sxy, syy)`` of every estimate at every sample (Eq. 5, 12) [m^2]."""
        return {name: tuple(self._column(name, q) for q in COVARIANCE) for name in self.estimates}

    def final_biases(self) -> dict[str, float]:
        """Bias estimate of every unknown after the last sample, by column name (``pl1_bias2``) [rad]."""
        columns = [c for names in self.bias_columns().values() for c in names]
        return {c: float(self.bias[c][-1]) for c in columns} if self.t.size else {}

    def bias_columns(self) -> dict[str, list[str]]:
        """``<system>_bias<j>`` columns of every system, by joint number (systems without any left out)."""
        found = {}
        for system in self.systems:
            pattern = re.compile(rf"{re.escape(system)}_bias(\d+)")
            joints = {int(m.group(1)): c for c in self.bias if (m := pattern.fullmatch(str(c)))}
            if joints:
                found[system] = [joints[j] for j in sorted(joints)]
        return found
