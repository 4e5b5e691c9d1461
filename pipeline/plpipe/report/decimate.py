"""Decimation of long logs for display: a min/max envelope per pixel bucket.

A plot a few hundred pixels wide cannot show more than two values per pixel
column, the lowest and the highest. Keeping exactly those two samples of
every time bucket draws the same picture as the full series (every spike
stays visible) at a cost bounded by the number of buckets, so a figure of a
10-million-sample log costs one vectorised pass plus a constant.
"""

from __future__ import annotations

import numpy as np

from plpipe.errors import InputError


def _as_series(buckets: int, t: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
    """Validate a bucket count, a time column and same-length value columns; return float arrays."""
    if buckets < 1:
        raise InputError(f"buckets must be at least 1, got {buckets}")
    t = np.asarray(t, dtype=float)
    arrays = tuple(np.asarray(c, dtype=float) for c in columns)
    if t.ndim != 1 or any(a.shape != t.shape for a in arrays):
        shapes = [t.shape] + [a.shape for a in arrays]
        raise InputError(f"time and values must be 1-D of equal length, got shapes {shapes}")
    if not np.all(np.isfinite(t)):
        raise InputError("time column holds non-finite values", where="t")
    if np.any(np.diff(t) < 0):
        raise InputError("time column is not non-decreasing", where="t")
    return (t, *arrays)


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


def envelope_indices(t: np.ndarray, y: np.ndarray, buckets: int) -> np.ndarray:
    """Indices of the min and max sample of every time bucket, in time order.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, non-decreasing [s].
    y : ndarray, shape (n,)
        Values (any unit); NaN samples are dropped unless the series is short.
    buckets : int
        Number of equal time buckets (about the plot width in pixels).

    Returns
    -------
    ndarray of int, shape (m,), m <= 2 * buckets
        Increasing sample indices; every index when ``n <= 2 * buckets``.
    """
    t, y = _as_series(buckets, t, y)
    if t.size <= 2 * buckets:
        return np.arange(t.size)
    starts = bucket_starts(t, buckets)
    lowest = _first_extreme_index(y, starts, np.fmin)
    highest = _first_extreme_index(y, starts, np.fmax)
    kept = np.unique(np.concatenate([lowest, highest]))  # sorted: time order
    return kept[kept < t.size]  # drop the marker of all-NaN buckets


def minmax_envelope(t: np.ndarray, y: np.ndarray, buckets: int) -> tuple[np.ndarray, np.ndarray]:
    """Min/max envelope of a series for display.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, non-decreasing [s].
    y : ndarray, shape (n,)
        Values (any unit).
    buckets : int
        Number of equal time buckets.

    Returns
    -------
    t_out, y_out : ndarray, shape (m,), m <= 2 * buckets
        The samples holding each bucket's minimum and maximum, in time
        order; the input itself when ``n <= 2 * buckets``.
    """
    index = envelope_indices(t, y, buckets)
    return np.asarray(t, dtype=float)[index], np.asarray(y, dtype=float)[index]


def band_envelope(
    t: np.ndarray, lower: np.ndarray, upper: np.ndarray, buckets: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outer envelope of a band ``lower <= y <= upper`` for display.

    Every bucket becomes a flat step from its first to its last sample time,
    spanning the bucket's lowest ``lower`` and highest ``upper``, so the
    drawn band covers every sample's interval. NaN bounds (no data) are
    ignored; an all-NaN bucket stays NaN and is drawn as a gap.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, non-decreasing [s].
    lower, upper : ndarray, shape (n,)
        Band bounds (any unit).
    buckets : int
        Number of equal time buckets.

    Returns
    -------
    t_out, lower_out, upper_out : ndarray, shape (m,), m <= 2 * buckets
        Step outline of the band; the input itself when ``n <= 2 * buckets``.
    """
    t, lower, upper = _as_series(buckets, t, lower, upper)
    if t.size <= 2 * buckets:
        return t, lower, upper
    starts = bucket_starts(t, buckets)
    ends = np.append(starts[1:], t.size) - 1  # last sample of every bucket
    t_out = np.column_stack([t[starts], t[ends]]).ravel()
    lower_out = np.repeat(np.fmin.reduceat(lower, starts), 2)  # bucket min of the lower bound
    upper_out = np.repeat(np.fmax.reduceat(upper, starts), 2)  # bucket max of the upper bound
    return t_out, lower_out, upper_out
