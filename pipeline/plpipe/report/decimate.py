"""Decimation of long logs for display: a min/max envelope per pixel bucket.

A plot a few hundred pixels wide cannot show more than two values per pixel
column, the lowest and the highest. Keeping exactly those two samples of
every time bucket draws the same picture as the full series (every spike
stays visible) at a cost bounded by the number of buckets, so a figure of a
10-million-sample log costs one vectorised pass plus a constant.

A long log is read block by block (:class:`BucketGrid`, :class:`EnvelopeBuilder`,
:class:`BandBuilder`): the bucket edges follow from ``t[0]``, ``t[-1]`` and
the sample count, known before the first block, and each block updates the
extremes of the buckets it touches, so the result is that of the whole
series in one piece whatever the block sizes, in memory bounded by the
number of buckets.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np
from plpipe.core.extensions import load_extension
from plpipe.errors import InputError

DISPLAY_BUCKETS = 1000  # time buckets per plotted series (about the plot width in pixels)
KERNEL_VARIABLE = "PLPIPE_EXTREMES_KERNEL"  # environment variable choosing the bucket extremes' kernel (compiled, numpy)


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


def check_time_axis(t: np.ndarray, previous: float = -np.inf) -> None:
    """Refuse times [s] that are not finite or go back, also against the ``previous`` block's last time (InputError)."""
    if not np.all(np.isfinite(t)):
        raise InputError("time column holds non-finite values", where="t")
    if (t.size and t[0] < previous) or np.any(t[1:] < t[:-1]):
        raise InputError("time column is not non-decreasing", where="t")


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
    check_time_axis(t)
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


@functools.cache
def compiled_kernel() -> ModuleType | None:
    """``plpipe.core._extremes_kernel`` if this process runs it, else None (numpy); chosen on first use from KERNEL_VARIABLE."""
    return load_extension("_extremes_kernel", KERNEL_VARIABLE).module


def first_extremes(y: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the first sample equal to each bucket's minimum and to its maximum (NaN ignored; n if all NaN).

    Parameters
    ----------
    y : ndarray of float, shape (n,)
        Values (any unit).
    starts : ndarray of int, shape (m,)
        First index of every bucket, strictly increasing from 0; the last
        bucket runs to the end.

    Returns
    -------
    lowest, highest : ndarray of int, shape (m,) each
        :func:`_first_extreme_index` with numpy.fmin and numpy.fmax, the
        specification; the compiled kernel finds both in one pass.
    """
    kernel = compiled_kernel()
    if kernel is None or y.size == 0:
        return _first_extreme_index(y, starts, np.fmin), _first_extreme_index(y, starts, np.fmax)
    values = np.ascontiguousarray(y, dtype=np.float64)
    first = np.ascontiguousarray(starts, dtype=np.int64)
    lowest, highest = np.empty(first.size, dtype=np.int64), np.empty(first.size, dtype=np.int64)
    kernel.first_extremes(values, first, lowest, highest, values.size, first.size)
    return lowest, highest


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
    lowest, highest = first_extremes(y, axis.starts)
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


@dataclass(frozen=True)
class BucketGrid:
    """Equal-duration time buckets of a log known before it is read.

    Attributes
    ----------
    t_first, t_last : float
        Time of the first and of the last sample [s].
    samples : int
        Number of samples n.
    buckets : int
        Number of equal time intervals spanning ``[t_first, t_last]``.
    """

    t_first: float
    t_last: float
    samples: int
    buckets: int

    def __post_init__(self) -> None:
        if self.buckets < 1:
            raise InputError(f"buckets must be at least 1, got {self.buckets}")
        if not (np.isfinite(self.t_first) and np.isfinite(self.t_last)) or self.t_last < self.t_first:
            raise InputError(f"time axis from {self.t_first} to {self.t_last} s is not finite and increasing", where="t")

    @property
    def keeps_all(self) -> bool:
        """Whether every sample is kept (``n <= 2 * buckets``), as :func:`time_buckets` does."""
        return self.samples <= 2 * self.buckets

    def edges(self) -> np.ndarray:
        """Left edge of every bucket [s], shape (buckets,) (those of :func:`bucket_starts`)."""
        return np.linspace(self.t_first, self.t_last, self.buckets + 1)[:-1]


@dataclass(frozen=True)
class BlockBuckets:
    """How one block of consecutive samples falls into the buckets of a grid.

    Attributes
    ----------
    offset : int
        Index of the block's first sample in the log.
    t : ndarray, shape (m,)
        Times of the block's samples [s].
    starts : ndarray of int, shape (k,)
        First index (in the block) of every bucket the block touches.
    ids : ndarray of int, shape (k,)
        The bucket number of each of them, increasing.
    """

    offset: int
    t: np.ndarray
    starts: np.ndarray
    ids: np.ndarray

    @property
    def ends(self) -> np.ndarray:
        """One past the last index (in the block) of every bucket it touches."""
        return np.append(self.starts[1:], self.t.size)


@dataclass
class BlockCursor:
    """Splits consecutive blocks of a log into the buckets of ``grid``, checking the time axis on the way.

    A sample belongs to the last bucket whose left edge is at or before its
    time: the split :func:`bucket_starts` makes of the whole series.
    """

    grid: BucketGrid
    offset: int = 0
    last_t: float = -np.inf
    _edges: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._edges = self.grid.edges()

    def block(self, t: np.ndarray) -> BlockBuckets:
        """The buckets of the next block of times; raises InputError on a bad or inconsistent time axis."""
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or not t.size:
            raise InputError(f"a block of times must be 1-D and not empty, got shape {t.shape}", where="t")
        check_time_axis(t, self.last_t)
        if (self.offset == 0 and t[0] != self.grid.t_first) or t[-1] > self.grid.t_last:
            raise InputError(f"times outside the announced span {self.grid.t_first} to {self.grid.t_last} s", where="t")
        if self.offset + t.size > self.grid.samples:
            raise InputError(f"more than the announced {self.grid.samples} samples", where="t")
        bucket = np.searchsorted(self._edges, t, side="right") - 1
        starts = np.flatnonzero(np.diff(bucket, prepend=-1))
        block = BlockBuckets(self.offset, t, starts, bucket[starts])
        self.offset += t.size
        self.last_t = float(t[-1])
        return block

    def close(self) -> None:
        """Check that the blocks held the announced samples, up to the announced last time."""
        if self.offset != self.grid.samples or (self.offset and self.last_t != self.grid.t_last):
            raise InputError(f"{self.offset} samples ending at {self.last_t} s, not the announced "
                             f"{self.grid.samples} ending at {self.grid.t_last} s", where="t")


@dataclass(frozen=True)
class Envelope:
    """Decimated samples of one series: indices, times, values and values of companion series there.

    Attributes
    ----------
    index : ndarray of int, shape (m,)
        Increasing sample indices in the log.
    t : ndarray of float, shape (m,)
        Their times [s].
    values : ndarray of float, shape (m,)
        The series there (any unit).
    extra : mapping of str to ndarray, shape (m,)
        Companion series at the same samples (e.g. y where the envelope of x was taken).
    """

    index: np.ndarray
    t: np.ndarray
    values: np.ndarray
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)


def _floats(block: BlockBuckets, values: np.ndarray) -> np.ndarray:
    values = np.asarray(values)
    if values.shape != block.t.shape:
        raise InputError(f"time and values must be 1-D of equal length, got shapes {[block.t.shape, values.shape]}")
    return values if np.issubdtype(values.dtype, np.floating) else values.astype(float)


class _Extreme:
    """Per bucket: the first sample holding the bucket's minimum (or maximum) so far, and what goes with it."""

    def __init__(self, buckets: int, extra: Sequence[str], ufunc: np.ufunc) -> None:
        self.ufunc = ufunc
        self.value = np.full(buckets, np.nan)
        self.index = np.full(buckets, -1, dtype=np.int64)
        self.t = np.zeros(buckets)
        self.extra = {name: np.zeros(buckets) for name in extra}

    def add(self, block: BlockBuckets, values: np.ndarray, extra: Mapping[str, np.ndarray], local: np.ndarray) -> None:
        """Take in a block's samples; ``local``: the first index of each of its buckets' extremes (see :func:`first_extremes`)."""
        found = local < values.size  # not an all-NaN bucket
        ids, local = block.ids[found], local[found]
        new = values[local]
        old = self.value[ids]
        better = ~((old <= new) if self.ufunc is np.fmin else (old >= new))  # ties keep the earlier sample
        ids, local = ids[better], local[better]
        self.value[ids] = new[better]
        self.index[ids] = block.offset + local
        self.t[ids] = block.t[local]
        for name, column in extra.items():
            self.extra[name][ids] = column[local]


class EnvelopeBuilder:
    """Min/max envelope of one series (:func:`minmax_envelope`) built block by block.

    Parameters
    ----------
    grid : BucketGrid
        The log's buckets.
    extra : sequence of str
        Companion series whose values are kept at the envelope's samples.
    """

    def __init__(self, grid: BucketGrid, extra: Sequence[str] = ()) -> None:
        self.extra_names = tuple(extra)
        self.kept: list[tuple[int, np.ndarray, np.ndarray, dict[str, np.ndarray]]] | None = [] if grid.keeps_all else None
        self.low = _Extreme(grid.buckets, extra, np.fmin)
        self.high = _Extreme(grid.buckets, extra, np.fmax)

    def add(self, block: BlockBuckets, values: np.ndarray, extra: Mapping[str, np.ndarray] | None = None) -> None:
        """Take in the block's samples of the series (and of the companion series)."""
        values = _floats(block, values)
        extra = {name: _floats(block, (extra or {})[name]) for name in self.extra_names}
        if self.kept is not None:
            self.kept.append((block.offset, block.t, values, extra))
            return
        lowest, highest = first_extremes(values, block.starts)
        self.low.add(block, values, extra, lowest)
        self.high.add(block, values, extra, highest)

    def result(self) -> Envelope:
        """The envelope of everything added, in time order."""
        if self.kept is not None:
            return _kept_envelope(self.kept, self.extra_names)
        found = [(e, e.index >= 0) for e in (self.low, self.high)]
        index, first = np.unique(np.concatenate([e.index[mask] for e, mask in found]), return_index=True)

        def pick(column: str) -> np.ndarray:
            return np.concatenate([getattr(e, column)[mask] if column in ("t", "value") else e.extra[column][mask]
                                   for e, mask in found])[first].astype(float)

        return Envelope(index, pick("t"), pick("value"), {name: pick(name) for name in self.extra_names})


def _kept_envelope(kept: list, names: Sequence[str]) -> Envelope:
    """Every sample of a short series, as an envelope."""
    if not kept:
        return Envelope(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), {name: np.zeros(0) for name in names})
    return Envelope(
        np.concatenate([offset + np.arange(t.size) for offset, t, _, _ in kept]),
        np.concatenate([t for _, t, _, _ in kept]),
        np.concatenate([v for _, _, v, _ in kept]).astype(float),
        {name: np.concatenate([e[name] for _, _, _, e in kept]).astype(float) for name in names},
    )


@dataclass(frozen=True)
class Band:
    """Step outline of a band ``lower <= y <= upper`` for display (see :class:`BandBuilder`) [s, any, any]."""

    t: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class BandBuilder:
    """Outer envelope of a band ``lower <= y <= upper``, built block by block.

    Every bucket becomes a flat step from its first to its last sample time,
    spanning the bucket's lowest ``lower`` and highest ``upper``, so the
    drawn band covers every sample's interval. NaN bounds (no data) are
    ignored; an all-NaN bucket stays NaN and is drawn as a gap. A log of at
    most ``2 * buckets`` samples is kept as it is.
    """

    def __init__(self, grid: BucketGrid) -> None:
        self.kept: list[tuple[np.ndarray, np.ndarray, np.ndarray]] | None = [] if grid.keeps_all else None
        self.seen = np.zeros(grid.buckets, dtype=bool)
        self.first_t = np.zeros(grid.buckets)
        self.last_t = np.zeros(grid.buckets)
        self.lower = np.full(grid.buckets, np.nan)
        self.upper = np.full(grid.buckets, np.nan)

    def add(self, block: BlockBuckets, lower: np.ndarray, upper: np.ndarray) -> None:
        """Take in the block's bounds."""
        lower, upper = _floats(block, lower), _floats(block, upper)
        if self.kept is not None:
            self.kept.append((block.t, lower.astype(float), upper.astype(float)))
            return
        ids, starts = block.ids, block.starts
        new = ~self.seen[ids]
        self.first_t[ids[new]] = block.t[starts[new]]
        self.seen[ids] = True
        self.last_t[ids] = block.t[block.ends - 1]
        self.lower[ids] = np.fmin(self.lower[ids], np.fmin.reduceat(lower, starts))
        self.upper[ids] = np.fmax(self.upper[ids], np.fmax.reduceat(upper, starts))

    def result(self) -> Band:
        """The band's outline over everything added."""
        if self.kept is not None:
            if not self.kept:
                return Band(np.zeros(0), np.zeros(0), np.zeros(0))
            return Band(*(np.concatenate(parts) for parts in zip(*self.kept)))
        seen = self.seen
        t_out = np.column_stack([self.first_t[seen], self.last_t[seen]]).ravel()
        return Band(t_out, np.repeat(self.lower[seen], 2), np.repeat(self.upper[seen], 2))
