"""What the report of one experiment is made from: its documents and, in memory, its whole columns."""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from plpipe.errors import InputError
from plpipe.report.style import MLE
from plpipe.report.tables import field as required_field
from plpipe.report.tables import systems_mle_last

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


def bias_columns_by_system(systems: Sequence[str], names: Iterable[str]) -> dict[str, list[str]]:
    """``<system>_bias<j>`` columns among ``names``, system by system, by joint number (systems without any left out)."""
    names = [str(n) for n in names]
    found = {}
    for system in systems:
        pattern = re.compile(rf"{re.escape(system)}_bias(\d+)")
        joints = {int(m.group(1)): c for c in names if (m := pattern.fullmatch(c))}
        if joints:
            found[system] = [joints[j] for j in sorted(joints)]
    return found


@dataclass(frozen=True, kw_only=True)
class ReportDocuments:
    """The documents of one experiment's report (everything but the log's columns), checked once on construction.

    Attributes
    ----------
    check : dict
        ``check.json``: window, true range, per-system means and the
        ``resolution`` dict at the mean pose.
    provenance : dict
        ``plpipe_version, config_hash, inputs [{path, sha256, bytes}], lambda, mode, engine, created_utc``.
    rls_diagnostics : dict
        Whatever the RLS stage reports (warnings, information eigenvalues, wind-up...).
    metadata : dict
        ``[experiment]`` of experiment.toml (id, description, date): untrusted text.
    labels : mapping of str to str
        Display label of a system (``[[system]] label``); a system without
        one is shown by its name as written.
    """

    check: Mapping[str, Any]
    provenance: Mapping[str, Any]
    rls_diagnostics: Mapping[str, Any] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    labels: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in CHECK_KEYS:
            required_field(self.check, key, "check")
        if not self.systems:
            raise InputError("check lists no system besides the MLE", where="check.systems")
        for name in self.estimates:
            entry = required_field(self.check["systems"], name, "check.systems")
            for key in ESTIMATE_KEYS:
                required_field(entry, key, f"check.systems.{name}")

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

    def documents(self) -> dict[str, Any]:
        """The documents as keyword arguments of any :class:`ReportDocuments`."""
        return {f.name: getattr(self, f.name) for f in fields(ReportDocuments)}


@dataclass(frozen=True, kw_only=True)
class ReportInputs(ReportDocuments):
    """Whole columns of one experiment in memory, with its documents (see :func:`plpipe.report.digest.digest_of_inputs`).

    Attributes
    ----------
    ingest : mapping of str to ndarray, shape (n,)
        ``yr_lo``, ``yr_hi`` [m] (laser range, Eq. 31).
    positions : mapping of str to ndarray, shape (n,)
        ``t`` [s] (the time axis of every frame), ``<system>_x|_y|_sxx|_sxy|_syy`` [m, m^2].
    fused : mapping of str to ndarray, shape (n,)
        ``mle_x|_y|_sxx|_sxy|_syy`` (Eq. 11-12).
    bias : mapping of str to ndarray, shape (n,)
        ``<system>_bias<j>`` [rad], ``<system>_x_corr|_y_corr``, ``mle_x_corr|_y_corr`` [m] (Eq. 35).
    truth : mapping of str to ndarray, shape (m,), or None
        ``t``, ``x``, ``y`` [s, m] of the true end-effector (simulated data only).

    All four tables must have the same number of rows, sample for sample; other
    columns (their own ``t``...) are allowed and ignored.
    """

    ingest: Columns
    positions: Columns
    fused: Columns
    bias: Columns
    truth: Columns | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        position_columns = [f"{s}_{q}" for s in self.systems for q in ("x", "y", *COVARIANCE)]
        corrected = [f"{s}_{q}_corr" for s in self.estimates for q in ("x", "y")]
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

    def columns(self) -> dict[str, np.ndarray]:
        """Every column of the four tables by name (``t`` from positions), as the report's digest reads them."""
        laser = {name: self.ingest[name] for name in ("yr_lo", "yr_hi")}
        return {**self.bias, **self.fused, **laser, **self.positions}

    def bias_columns(self) -> list[str]:
        """``<system>_bias<j>`` columns of the bias table, system by system."""
        return [c for names in bias_columns_by_system(self.systems, self.bias).values() for c in names]
