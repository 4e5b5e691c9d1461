"""Signal conditioning of the raw logs: counter unwrapping, counts to angles, resampling.

Pure numpy; the ingest stage applies these to a log a block at a time.
"""

from __future__ import annotations

import numpy as np


def unwrap_counts(logged: np.ndarray, counter_bits: int, previous: tuple[float, int] | None = None) -> np.ndarray:
    """Undo the wrap-around of a B-bit hardware counter.

    The first value of a log is read as a B-bit two's-complement number;
    every step between samples is taken modulo 2**B into [-2**(B-1), 2**(B-1)).
    A log taken in blocks gives the same counts as taken whole when each
    block after the first is given the last logged value and absolute count
    of the block before it.

    Parameters
    ----------
    logged : ndarray, shape (n,)
        Logged counter values (whole numbers; only the low B bits matter) [count].
    counter_bits : int
        B; 0 means the counts are absolute and are returned unchanged.
    previous : (float, int), optional
        The logged value and the absolute count of the sample just before
        ``logged[0]`` [count]; None at the start of the log.

    Returns
    -------
    ndarray of int64, shape (n,)
        Absolute counts [count].
    """
    counts = np.asarray(logged).astype(np.int64)
    if counter_bits == 0:
        return counts
    low_bits = np.int64((1 << counter_bits) - 1)  # x mod 2^B = x & (2^B - 1) in two's complement (Python ints: B = 63 fits)
    half = np.int64(1 << (counter_bits - 1))  # whole-array int64 sums wrap mod 2^64, which the mask then takes mod 2^B
    out = np.empty_like(counts)
    if previous is None:
        out[:1] = ((counts[:1] + half) & low_bits) - half  # two's complement of the first value
    else:  # the absolute count before the block plus the step into it (int64 wraps as in the running sum)
        logged_before, count_before = np.asarray([previous[0]]).astype(np.int64), np.asarray([previous[1]], dtype=np.int64)
        out[:1] = (((counts[:1] - logged_before + half) & low_bits) - half) + count_before
    steps = np.subtract(counts[1:], counts[:-1], out=out[1:])  # steps between samples
    steps += half
    steps &= low_bits
    steps -= half  # each step into [-2^(B-1), 2^(B-1))
    return np.cumsum(out, out=out)  # first value + running sum of the steps


def counts_to_angles(counts: np.ndarray, home_rad: float, direction: int, resolution_rad: float) -> np.ndarray:
    """Joint angle from encoder counts: ``theta = home + direction * count * r``.

    Parameters
    ----------
    counts : ndarray, shape (n,)
        Absolute counts [count].
    home_rad : float
        Joint angle at count 0 [rad].
    direction : int
        +1 or -1, the counting direction.
    resolution_rad : float
        Encoder resolution r [rad/count].

    Returns
    -------
    ndarray, shape (n,)
        Joint angle [rad].
    """
    angles = np.multiply(counts, direction, dtype=np.float64)  # direction * count, a new array for the rest in place
    angles *= resolution_rad
    angles += home_rad  # home + direction * count * r
    return angles


def to_seconds(logged: np.ndarray, per_second: float, offset_s: float) -> np.ndarray:
    """A log's time column on the reference clock: ``t = logged / per_second + offset_s``.

    Parameters
    ----------
    logged : ndarray, shape (n,)
        Times as logged, in the log's unit.
    per_second : float
        Logged units per second (1, 1e3, 1e6 or 1e9) [1/s].
    offset_s : float
        Offset of the log's clock to the reference clock [s].

    Returns
    -------
    ndarray, shape (n,)
        Time [s]; a logged value in seconds with no offset is returned unchanged.
    """
    seconds = np.divide(logged, per_second, dtype=np.float64)
    seconds += offset_s
    return seconds


def span_of(timeline: np.ndarray, t: np.ndarray) -> slice:
    """The samples of a strictly increasing timeline inside the span [t[0], t[-1]] of another clock.

    Parameters
    ----------
    timeline : ndarray, shape (m,)
        Strictly increasing target times [s].
    t : ndarray, shape (n,)
        Strictly increasing times of the other clock [s].

    Returns
    -------
    slice
        ``timeline[span]`` is every sample with ``t[0] <= timeline <= t[-1]`` (a
        contiguous run, since the timeline increases).
    """
    return slice(int(np.searchsorted(timeline, t[0], side="left")), int(np.searchsorted(timeline, t[-1], side="right")))


def resample(timeline: np.ndarray, t: np.ndarray, values: np.ndarray, outside: float = np.nan) -> np.ndarray:
    """Linear interpolation of ``values`` sampled at ``t`` onto ``timeline``.

    Only the source samples that bracket the timeline are used (found by
    bisection), so resampling a long log block by block costs each block
    its own length, not the log's.

    Parameters
    ----------
    timeline : ndarray, shape (m,)
        Increasing target times [s].
    t : ndarray, shape (n,)
        Strictly increasing source times [s].
    values : ndarray, shape (n,)
        Source values.
    outside : float
        Value returned outside [t[0], t[-1]].

    Returns
    -------
    ndarray, shape (m,)
    """
    if timeline.size == 0:
        return np.empty(0)
    first = max(int(np.searchsorted(t, timeline[0], side="right")) - 1, 0)  # last source time <= timeline[0]
    stop = min(int(np.searchsorted(t, timeline[-1], side="left")) + 1, t.size)  # past the first >= timeline[-1]
    window = slice(first, stop)
    return np.interp(timeline, t[window], np.asarray(values[window], dtype=np.float64), left=outside, right=outside)


def laser_interval(readings_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range of existence of the true y (Eq. 31): min and max over the sensors.

    Parameters
    ----------
    readings_m : ndarray, shape (s, n)
        y seen by each of the s sensors [m]; NaN where a sensor has no data.

    Returns
    -------
    yr_lo, yr_hi : ndarray, shape (n,)
        Lower and upper bound of the true y [m]; NaN where any sensor is NaN.
    """
    return np.min(readings_m, axis=0), np.max(readings_m, axis=0)
