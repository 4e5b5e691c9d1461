"""Which part of an x-y path to draw, and where to put its resolution ellipses.

A weave (Eq. 29) repeats the same loop every period, so the whole path of a
long log is a tangle of identical loops. The path figure draws a span of
``PATH_CYCLES`` periods from the middle of the log instead, found from the
upward crossings of x through its mean, and puts its ellipses at poses
spread evenly over the x extent of that span (evenly spaced sample times
can all fall at the same phase of the weave: the same x).
"""

from __future__ import annotations

import numpy as np

PATH_CYCLES = 2  # periods of the motion drawn
POSE_INSET = 0.1  # share of the x extent left free at either end when placing ellipses [1]


def cycle_span(x: np.ndarray, cycles: int = PATH_CYCLES) -> slice:
    """Samples of ``cycles`` whole periods of ``x`` around the middle of the log.

    Parameters
    ----------
    x : ndarray, shape (n,)
        A coordinate of the path [m]; NaN allowed.
    cycles : int
        Periods wanted, >= 1.

    Returns
    -------
    slice
        From one upward crossing of the mean of ``x`` to the ``cycles``-th
        next one; the whole log when it holds fewer than ``cycles`` + 1
        crossings (no repeated motion to cut).
    """
    values = np.asarray(x, dtype=float)
    finite = np.isfinite(values)
    if not finite.any():
        return slice(0, values.size)
    mean = float(np.mean(values[finite]))
    upward = np.flatnonzero((values[:-1] < mean) & (values[1:] >= mean)) + 1
    if upward.size < cycles + 1:
        return slice(0, values.size)
    first = (upward.size - 1 - cycles) // 2
    return slice(int(upward[first]), int(upward[first + cycles]) + 1)


def spread_poses(x: np.ndarray, count: int) -> np.ndarray:
    """Indices of ``count`` samples whose x values are spread evenly over the extent of ``x``.

    Parameters
    ----------
    x : ndarray, shape (n,)
        A coordinate of the path [m]; NaN samples are never chosen.
    count : int
        Poses wanted, >= 1.

    Returns
    -------
    ndarray of int, shape (k,), k <= count
        Sorted, distinct sample indices, each the first sample nearest to one
        of ``count`` x targets evenly spaced between the extremes (inset by
        POSE_INSET of the extent); empty if ``x`` holds no finite value.
    """
    values = np.asarray(x, dtype=float)
    if not np.isfinite(values).any() or count < 1:
        return np.zeros(0, dtype=int)
    low, high = float(np.nanmin(values)), float(np.nanmax(values))
    inset = POSE_INSET * (high - low)
    targets = np.linspace(low + inset, high - inset, count)
    finite = np.isfinite(values)  # a NaN sample is never the nearest
    nearest = [int(np.argmin(np.where(finite, np.abs(values - target), np.inf))) for target in targets]  # a pass per pose
    return np.unique(nearest)
