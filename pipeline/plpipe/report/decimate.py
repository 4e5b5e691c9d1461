"""Decimation of long logs for display: a min/max envelope per pixel bucket.

A plot a few hundred pixels wide cannot show more than two values per pixel
column, the lowest and the highest. Keeping exactly those two samples of
every time bucket draws the same picture as the full series (every spike
stays visible) at a cost bounded by the number of buckets, so a figure of a
10-million-sample log costs one vectorised pass plus a constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from plpipe.errors import InputError


@dataclass(frozen=True)
class TimeBuckets:
    """Equal-duration time buckets of one checked time axis, shared by every series drawn against it.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, finite and non-decreasing [s].
    buckets : int
        Number of equal time intervals spanning ``[t[0], t[-1]]``.
    starts : ndarray of int, shape (m,), m <= buckets, or None
        First sample index of every non-empty bucket (see
        :func:`bucket_starts`); None when ``n <= 2 * buckets``: every sample is kept.
    """

    t: np.ndarray
    buckets: int
    starts: np.ndarray | None


def time_buckets(t: np.ndarray, buckets: int) -> TimeBuckets:
    """Check a time axis once and split it into ``buckets`` equal time intervals.

    Raises
    ------
    InputError
        ``buckets < 1``, ``t`` not 1-D, not finite or decreasing somewhere.
    """
    if buckets < 1:
        raise InputError(f"buckets must be at least 1, got {buckets}")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise InputError(f"time and values must be 1-D of equal length, got time of shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InputError("time column holds non-finite values", where="t")
    if np.any(t[1:] < t[:-1]):
        raise InputError("time column is not non-decreasing", where="t")
    return TimeBuckets(t, buckets, bucket_starts(t, buckets) if t.size > 2 * buckets else None)


def _values(axis: TimeBuckets, y: np.ndarray) -> np.ndarray:
    """A value column of the axis's length, floating point (float32 kept: no copy of a long log)."""
    y = np.asarray(y)
    if y.shape != axis.t.shape:
        raise InputError(f"time and values must be 1-D of equal length, got shapes {[axis.t.shape, y.shape]}")
    return y if np.issubdtype(y.dtype, np.floating) else y.astype(float)


def bucket_starts(t: np.ndarray, buckets: int) -> np.ndarray:
    """First sample index of every non-empty bucket of equal duration.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, non-decreasing [s].
    buckets : int
        Number of equal time intervals spanning ``[t[0], t[-1]]``.

    Returns
    -------
    ndarray of int, shape (m,), m <= buckets
        Strictly increasing start indices, the first is 0.
    """
    edges = np.linspace(t[0], t[-1], buckets + 1)[:-1]  # left edge of every bucket [s]
    return np.unique(np.searchsorted(t, edges, side="left"))


def _first_extreme_index(y: np.ndarray, starts: np.ndarray, extreme: np.ufunc) -> np.ndarray:
    """Index of the first sample equal to each bucket's extreme (NaN ignored; n if all NaN)."""
    n = y.size
    value = extreme.reduceat(y, starts)  # bucket min or max, NaN-aware (fmin / fmax)
    ends = np.append(starts[1:], n)
    hits = np.flatnonzero(y == np.repeat(value, ends - starts))  # samples equal to their bucket's extreme
    first = np.append(hits, n)[np.searchsorted(hits, starts)]  # first hit at or after each bucket start
    return np.where(first < ends, first, n)  # a hit beyond the bucket means the bucket is all NaN


def envelope_indices(axis: TimeBuckets, y: np.ndarray) -> np.ndarray:
    """Indices of the min and max sample of every time bucket, in time order.

    Parameters
    ----------
    axis : TimeBuckets
        The time axis of ``y`` and its buckets (about the plot width in pixels).
    y : ndarray, shape (n,)
        Values (any unit); NaN samples are dropped unless the series is short.

    Returns
    -------
    ndarray of int, shape (m,), m <= 2 * buckets
        Increasing sample indices; every index when ``n <= 2 * buckets``.
    """
    y = _values(axis, y)
    if axis.starts is None:
        return np.arange(y.size)
    lowest = _first_extreme_index(y, axis.starts, np.fmin)
    highest = _first_extreme_index(y, axis.starts, np.fmax)
    kept = np.unique(np.concatenate([lowest, highest]))  # sorted: time order
    return kept[kept < y.size]  # drop the marker of all-NaN buckets


def minmax_envelope(axis: TimeBuckets, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min/max envelope of a series for display.

    Parameters
    ----------
    axis : TimeBuckets
        The time axis of ``y`` and its buckets.
    y : ndarray, shape (n,)
        Values (any unit).

    Returns
    -------
    t_out, y_out : ndarray of float, shape (m,), m <= 2 * buckets
        The samples holding each bucket's minimum and maximum, in time
        order; the whole series when ``n <= 2 * buckets``.
    """
    index = envelope_indices(axis, y)
    return axis.t[index], np.asarray(y)[index].astype(float)


def band_envelope(axis: TimeBuckets, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outer envelope of a band ``lower <= y <= upper`` for display.

    Every bucket becomes a flat step from its first to its last sample time,
    spanning the bucket's lowest ``lower`` and highest ``upper``, so the
    drawn band covers every sample's interval. NaN bounds (no data) are
    ignored; an all-NaN bucket stays NaN and is drawn as a gap.

    Parameters
    ----------
    axis : TimeBuckets
        The time axis of the band and its buckets.
    lower, upper : ndarray, shape (n,)
        Band bounds (any unit).

    Returns
    -------
    t_out, lower_out, upper_out : ndarray of float, shape (m,), m <= 2 * buckets
        Step outline of the band; the band itself when ``n <= 2 * buckets``.
    """
    lower, upper = _values(axis, lower), _values(axis, upper)
    if axis.starts is None:
        return axis.t, lower.astype(float), upper.astype(float)
    starts = axis.starts
    ends = np.append(starts[1:], axis.t.size) - 1  # last sample of every bucket
    t_out = np.column_stack([axis.t[starts], axis.t[ends]]).ravel()
    lower_out = np.repeat(np.fmin.reduceat(lower, starts), 2).astype(float)  # bucket min of the lower bound
    upper_out = np.repeat(np.fmax.reduceat(upper, starts), 2).astype(float)  # bucket max of the upper bound
    return t_out, lower_out, upper_out
