"""Errors of every estimate against the simulator's true end-effector path.

Only simulated experiments have ``truth.parquet``; there the estimates can be
judged directly instead of through the laser interval (Eq. 31).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
from plpipe.errors import InputError
from plpipe.report.tables import Table

NOT_INCREASING = "truth times must be at least two strictly increasing values"  # the message of a bad truth time column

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


def check_truth_times(truth_t: np.ndarray) -> np.ndarray:
    """The truth's times as floats, checked: at least two, strictly increasing [s].

    Raises
    ------
    InputError
        Fewer than two times, or a time not after the one before.
    """
    truth_t = np.asarray(truth_t, dtype=float)
    if truth_t.size < 2 or np.any(np.diff(truth_t) <= 0):
        raise InputError(NOT_INCREASING, where="t")
    return truth_t


def interpolate_truth(t: np.ndarray, truth_t: np.ndarray, truth_x: np.ndarray, truth_y: np.ndarray) -> XY:
    """True position at the sample times, linearly interpolated between checked truth times (:func:`check_truth_times`).

    Returns
    -------
    x, y : ndarray, shape (n,)
        Truth at ``t`` [m]; NaN outside ``[truth_t[0], truth_t[-1]]``.
    """
    x = np.interp(t, truth_t, truth_x, left=np.nan, right=np.nan)
    y = np.interp(t, truth_t, truth_y, left=np.nan, right=np.nan)
    return x, y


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
    truth_t = check_truth_times(truth_t)
    if np.array_equal(t, truth_t):  # simulated on the sample times: the truth itself, no interpolation
        return np.asarray(truth_x, dtype=float), np.asarray(truth_y, dtype=float)
    return interpolate_truth(t, truth_t, truth_x, truth_y)


class TruthCursor:
    """The truth interpolated at the sample times block after block, reading the truth once, in order.

    Sample blocks must come in time order (non-decreasing times). The cursor
    keeps the truth's rows from the last one at or before the current block's
    first time: at most one chunk of the truth plus its rows within one
    block's time span. The result is that of :func:`interpolate_truth` on the
    whole truth (the same two knots bracket every sample).

    Parameters
    ----------
    chunks : iterator of mappings with ``t``, ``x``, ``y``
        Consecutive chunks of the truth [s, m, m].
    """

    def __init__(self, chunks: Iterator[Mapping[str, np.ndarray]]) -> None:
        self.chunks = chunks
        self.t, self.x, self.y = np.zeros(0), np.zeros(0), np.zeros(0)
        self.read = 0  # truth rows read so far
        self.exhausted = False

    def _more(self) -> None:
        chunk = next(self.chunks, None)
        if chunk is None:
            self.exhausted = True
            if self.read < 2:
                raise InputError(NOT_INCREASING, where="t")
            return
        t = np.asarray(chunk["t"], dtype=float)
        if np.any(np.diff(t) <= 0) or (self.t.size and t.size and t[0] <= self.t[-1]):
            raise InputError(NOT_INCREASING, where="t")
        self.read += t.size
        self.t, self.x, self.y = (np.concatenate([old, chunk[q]]) for old, q in ((self.t, "t"), (self.x, "x"), (self.y, "y")))

    def at(self, t: np.ndarray) -> XY:
        """True x, y at the times of the next block ``t`` [m]; NaN outside the truth's time span."""
        while not self.exhausted and (not self.t.size or self.t[-1] < t[-1]):
            self._more()
        keep = max(int(np.searchsorted(self.t, t[0], side="right")) - 1, 0)  # the last knot at or before t[0]
        self.t, self.x, self.y = self.t[keep:], self.x[keep:], self.y[keep:]
        return interpolate_truth(t, self.t, self.x, self.y)


@dataclass(frozen=True)
class ErrorSums:
    """Running sums of an estimate's error against the truth, so a log can be read in blocks.

    Attributes
    ----------
    samples : int
        Samples where both error components are finite.
    sum_ex, sum_ey : float
        Sums of the x and y errors [m].
    sum_squared : float
        Sum of ``ex^2 + ey^2`` [m^2].
    """

    samples: int = 0
    sum_ex: float = 0.0
    sum_ey: float = 0.0
    sum_squared: float = 0.0

    def add(self, ex: np.ndarray, ey: np.ndarray) -> ErrorSums:
        """The sums with the samples of one block added (those with a non-finite component left out).

        Parameters
        ----------
        ex, ey : ndarray, shape (m,)
            Estimate minus truth in x and y [m].
        """
        finite = np.isfinite(ex) & np.isfinite(ey)
        if not np.all(finite):  # copy out the finite samples only when some are not
            ex, ey = ex[finite], ey[finite]
        return ErrorSums(  # sums of squares by einsum: no temporary arrays, no BLAS threads (np.dot's)
            self.samples + int(ex.size), self.sum_ex + float(np.sum(ex)), self.sum_ey + float(np.sum(ey)),
            self.sum_squared + float(np.einsum("i,i->", ex, ex) + np.einsum("i,i->", ey, ey)),
        )

    def statistics(self) -> tuple[float, float, float]:
        """``mean(ex)``, ``mean(ey)`` and ``sqrt(mean(ex^2 + ey^2))`` [m]; NaN if no sample was finite."""
        if not self.samples:
            return np.nan, np.nan, np.nan
        return self.sum_ex / self.samples, self.sum_ey / self.samples, float(np.sqrt(self.sum_squared / self.samples))


def truth_error_table(experiment: str, sums: Mapping[str, tuple[ErrorSums, ErrorSums]]) -> Table:
    """Errors against the truth before and after bias removal, one row per estimate.

    Parameters
    ----------
    experiment : str
        Experiment name of every row.
    sums : mapping of str to (ErrorSums, ErrorSums)
        Every system's and the MLE's error sums before and after bias removal
        (Eq. 35), in row order.

    Returns
    -------
    Table
        Columns ``experiment, system, mean_ex_before_um, mean_ey_before_um,
        rms_before_um, mean_ex_after_um, mean_ey_after_um, rms_after_um`` [um].
    """
    rows = []
    for name, (before, after) in sums.items():
        values = [v * UM_PER_M for v in before.statistics() + after.statistics()]
        rows.append((experiment, name, *values))
    return Table(TRUTH_COLUMNS, tuple(rows))
