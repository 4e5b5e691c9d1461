"""The truth-interval check (paper Section IV-B/IV-D, Eq. 31, Table III).

The lasers bound the true y between ``yr_lo`` and ``yr_hi`` at every sample.
Over a window, the *true range* is ``[mean(yr_lo), mean(yr_hi)]`` and a
measurement passes when its mean y lies inside it (bounds included).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from plpipe.core.tiles import tiles


def time_window(t: np.ndarray, t_start: float | None = None, t_end: float | None = None) -> np.ndarray:
    """Samples inside [t_start, t_end] (bounds included; an absent bound does not limit).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s].
    t_start, t_end : float, optional
        Window bounds [s].

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    mask = np.ones(t.shape, dtype=bool)
    if t_start is not None:
        mask &= t >= t_start
    if t_end is not None:
        mask &= t <= t_end
    return mask


def check_window(
    t: np.ndarray, yr_lo: np.ndarray, yr_hi: np.ndarray, t_start: float | None = None, t_end: float | None = None
) -> np.ndarray:
    """Samples of the check: a finite laser interval, inside [t_start, t_end] when given.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s].
    yr_lo, yr_hi : ndarray, shape (n,)
        Laser interval [m]; NaN where the laser has no data.
    t_start, t_end : float, optional
        Window bounds [s], both included.

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    return np.isfinite(yr_lo) & np.isfinite(yr_hi) & time_window(t, t_start, t_end)


@dataclass(frozen=True)
class IntervalStatistics:
    """How one y series relates to the laser interval over the window.

    Attributes
    ----------
    mean_y_m : float
        Mean y over the window [m] (a Table III entry).
    inside : bool
        Whether the mean lies in the true range, bounds included.
    share_inside : float
        Fraction of samples with ``yr_lo <= y <= yr_hi`` at that sample [1].
    rms_outside_m : float
        RMS over samples of the distance from y to the sample's interval
        (0 inside) [m].
    """

    mean_y_m: float
    inside: bool
    share_inside: float
    rms_outside_m: float


@dataclass(frozen=True)
class IntervalSums:
    """Running sums of one y series against the laser interval, so a log can be read in chunks.

    Attributes
    ----------
    samples : int
        Samples added.
    sum_y : float
        Sum of y [m].
    inside : int
        Samples with ``yr_lo <= y <= yr_hi``.
    sum_squared_distance : float
        Sum of the squared distance from y to the sample's interval (0 inside) [m^2].
    """

    samples: int = 0
    sum_y: float = 0.0
    inside: int = 0
    sum_squared_distance: float = 0.0

    def add(self, y: np.ndarray, yr_lo: np.ndarray, yr_hi: np.ndarray) -> IntervalSums:
        """The sums with the samples ``y`` (and their intervals) added.

        The distances are computed a cache-sized tile at a time into one
        array, so the sums are those of the whole block.
        """
        distance = np.empty(np.shape(y))
        for tile in tiles(distance.size):
            below = yr_lo[tile] - y[tile]
            np.maximum(below, 0.0, out=below)
            above = y[tile] - yr_hi[tile]
            np.maximum(above, 0.0, out=above)
            np.add(below, above, out=distance[tile])  # below + above the interval
        return IntervalSums(
            self.samples + int(y.size),
            self.sum_y + float(np.sum(y)),
            self.inside + int(np.count_nonzero(distance == 0.0)),
            # einsum, not np.dot: a long dot product wakes OpenBLAS's threads, which then spin on the other core
            self.sum_squared_distance + float(np.einsum("i,i->", distance, distance)),
        )

    def statistics(self, true_range_m: tuple[float, float]) -> IntervalStatistics:
        """Mean, inside-or-not against the true range, share inside and RMS distance."""
        mean = self.sum_y / self.samples
        return IntervalStatistics(
            mean_y_m=mean,
            inside=bool(true_range_m[0] <= mean <= true_range_m[1]),
            share_inside=self.inside / self.samples,
            rms_outside_m=float(np.sqrt(self.sum_squared_distance / self.samples)),
        )


def interval_statistics(
    y: np.ndarray, yr_lo: np.ndarray, yr_hi: np.ndarray, true_range_m: tuple[float, float]
) -> IntervalStatistics:
    """Compare y with the laser interval, sample by sample and in the mean.

    Parameters
    ----------
    y : ndarray, shape (m,)
        Measured y over the window [m].
    yr_lo, yr_hi : ndarray, shape (m,)
        Laser interval over the window [m].
    true_range_m : (float, float)
        ``(mean(yr_lo), mean(yr_hi))`` over the window [m].

    Returns
    -------
    IntervalStatistics
    """
    return IntervalSums().add(y, yr_lo, yr_hi).statistics(true_range_m)
