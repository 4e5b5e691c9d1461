"""Errors of every estimate against the simulator's true end-effector path.

Only simulated experiments have ``truth.parquet``; there the estimates can be
judged directly instead of through the laser interval (Eq. 31).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from plpipe.errors import InputError
from plpipe.report.tables import Table

UM_PER_M = 1e6  # [um/m]
TRUTH_COLUMNS = (
    "experiment",
    "system",
    "mean_ex_before_um",
    "mean_ey_before_um",
    "rms_before_um",
    "mean_ex_after_um",
    "mean_ey_after_um",
    "rms_after_um",
)

XY = tuple[np.ndarray, np.ndarray]  # x and y columns of one estimate [m]


def truth_on_samples(t: np.ndarray, truth_t: np.ndarray, truth_x: np.ndarray, truth_y: np.ndarray) -> XY:
    """True position at the sample times, linearly interpolated.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times of the estimates [s].
    truth_t : ndarray, shape (m,)
        Strictly increasing times of the truth [s].
    truth_x, truth_y : ndarray, shape (m,)
        True end-effector position [m].

    Returns
    -------
    x, y : ndarray, shape (n,)
        Truth at ``t`` [m]; NaN outside ``[truth_t[0], truth_t[-1]]``.
    """
    truth_t = np.asarray(truth_t, dtype=float)
    if truth_t.size < 2 or np.any(np.diff(truth_t) <= 0):
        raise InputError("truth times must be at least two strictly increasing values", where="t")
    if np.array_equal(t, truth_t):  # simulated on the sample times: the truth itself, no interpolation
        return np.asarray(truth_x, dtype=float), np.asarray(truth_y, dtype=float)
    x = np.interp(t, truth_t, truth_x, left=np.nan, right=np.nan)
    y = np.interp(t, truth_t, truth_y, left=np.nan, right=np.nan)
    return x, y


def error_statistics(ex: np.ndarray, ey: np.ndarray) -> tuple[float, float, float]:
    """Mean error vector and RMS distance over the samples where both are finite.

    Parameters
    ----------
    ex, ey : ndarray, shape (n,)
        Estimate minus truth in x and y [m].

    Returns
    -------
    mean_ex, mean_ey, rms : float
        ``mean(ex)``, ``mean(ey)`` and ``sqrt(mean(ex^2 + ey^2))`` [m]; NaN if no sample is finite.
    """
    finite = np.isfinite(ex) & np.isfinite(ey)
    if not np.any(finite):
        return np.nan, np.nan, np.nan
    if not np.all(finite):  # copy out the finite samples only when some are not
        ex, ey = ex[finite], ey[finite]
    # rms = sqrt(sum(ex^2 + ey^2) / n), the sums of squares as dot products (no temporary arrays)
    return float(np.mean(ex)), float(np.mean(ey)), float(np.sqrt((np.dot(ex, ex) + np.dot(ey, ey)) / ex.size))


def truth_error_table(
    experiment: str, before: Mapping[str, XY], after: Mapping[str, XY], truth_xy: XY
) -> Table:
    """Errors against the truth before and after bias removal, one row per estimate.

    Parameters
    ----------
    experiment : str
        Experiment name of every row.
    before, after : mapping of str to (x, y)
        Every system's and the MLE's position before and after bias removal
        (Eq. 35), ndarrays of shape (n,) [m], same keys in both.
    truth_xy : (x, y)
        True position at the same samples [m] (see :func:`truth_on_samples`).

    Returns
    -------
    Table
        Columns ``experiment, system, mean_ex_before_um, mean_ey_before_um,
        rms_before_um, mean_ex_after_um, mean_ey_after_um, rms_after_um`` [um].
    """
    true_x, true_y = truth_xy
    rows = []
    for name in before:
        stats_before = error_statistics(before[name][0] - true_x, before[name][1] - true_y)
        stats_after = error_statistics(after[name][0] - true_x, after[name][1] - true_y)
        values = [v * UM_PER_M for v in stats_before + stats_after]
        rows.append((experiment, name, *values))
    return Table(TRUTH_COLUMNS, tuple(rows))
