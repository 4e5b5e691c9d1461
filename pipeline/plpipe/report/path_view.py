"""Which part of an x-y path to draw, and where to put its resolution ellipses.

A weave (Eq. 29) repeats the same loop every period, so the whole path of a
long log is a tangle of identical loops. The path figure draws a span of
``PATH_CYCLES`` periods from the middle of the log instead, found from the
upward crossings of x through its mean, and puts its ellipses at poses
spread evenly over the x extent of that span (evenly spaced sample times
can all fall at the same phase of the weave: the same x).

A long log is never held whole for it (:func:`streamed_path_view`): the
upward crossings are counted block by block, then only the span is read
back, in one slice when it is short (two periods of a weave), in blocks
when it is long (a motion without repeats: the whole log).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from plpipe.report.decimate import BlockCursor, BucketGrid, EnvelopeBuilder, envelope_indices, time_buckets

PATH_CYCLES = 2  # periods of the motion drawn
POSES_PER_PATH = 5  # resolution ellipses drawn along each path
SLICE_ROWS = 262_144  # longest span read in one piece (about 45 MB of path columns for four estimates)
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


XY = tuple[np.ndarray, np.ndarray]  # x and y [m]
COVARIANCE = ("sxx", "sxy", "syy")  # entries of the 2x2 resolution covariance (Eq. 5) [m^2]


@dataclass(frozen=True)
class PathView:
    """What the path figure draws: decimated paths over the span and the poses of its ellipses.

    Attributes
    ----------
    whole : bool
        The span is the whole log (no repeated motion to cut).
    span_s : (float, float)
        Times of the span's first and last sample [s].
    paths : mapping of str to (x, y), ndarrays of shape (m,)
        Every estimate's path over the span, min/max-decimated in x and y [m].
    poses : mapping of str to (x, y), ndarrays of shape (k,)
        Every estimate's position at the ellipse poses (:func:`spread_poses`
        on the reference's x; the same samples for every estimate) [m].
    covariances : mapping of str to (sxx, sxy, syy), ndarrays of shape (k,)
        Resolution covariance there (Eq. 5, 12) [m^2].
    """

    whole: bool
    span_s: tuple[float, float]
    paths: Mapping[str, XY]
    poses: Mapping[str, XY]
    covariances: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


class Source(Protocol):
    """Named columns of one log, row for row, read in consecutive blocks or as a slice of rows."""

    samples: int

    def blocks(self, columns: Sequence[str]) -> Iterator[dict[str, np.ndarray]]:
        """Consecutive blocks of the columns, from the first row to the last."""

    def rows(self, columns: Sequence[str], start: int, stop: int) -> dict[str, np.ndarray]:
        """Rows ``start`` to ``stop - 1`` of the columns."""


@dataclass(frozen=True)
class ReferenceX:
    """What one pass over the whole log tells of the reference's x: the mean and extremes of its finite values [m]."""

    mean: float
    low: float
    high: float


@dataclass(frozen=True)
class FiniteSums:
    """Count, sum and extremes of the finite values of a column, block by block (for :class:`ReferenceX`) [m]."""

    count: int = 0
    total: float = 0.0
    low: float = np.inf
    high: float = -np.inf

    def add(self, values: np.ndarray) -> FiniteSums:
        """The sums with one block's finite values added."""
        finite = values[np.isfinite(values)]
        if not finite.size:
            return self
        return FiniteSums(self.count + finite.size, self.total + float(np.sum(finite)),
                          min(self.low, float(finite.min())), max(self.high, float(finite.max())))

    def reference(self) -> ReferenceX | None:
        """Mean and extremes of the values added, None if none was finite."""
        return ReferenceX(self.total / self.count, self.low, self.high) if self.count else None


def path_columns(name: str) -> list[str]:
    """Columns of one estimate the path figure reads."""
    return [f"{name}_x", f"{name}_y"] + [f"{name}_{q}" for q in COVARIANCE]


def _upward(values: np.ndarray, mean: float) -> np.ndarray:
    """Indices i >= 1 with ``values[i - 1] < mean <= values[i]`` (NaN never crosses)."""
    return np.flatnonzero((values[:-1] < mean) & (values[1:] >= mean)) + 1


def _crossing_blocks(source: Source, column: str, mean: float) -> list[tuple[int, int, int]]:
    """``(start, length, upward crossings)`` of every block of the column, a crossing counted in the block of its sample."""
    found, start, previous = [], 0, np.nan
    for block in source.blocks([column]):
        values = block[column]
        found.append((start, values.size, _upward(np.concatenate([[previous], values]), mean).size))
        start += values.size
        previous = values[-1]
    return found


def _crossing(source: Source, column: str, mean: float, blocks: list[tuple[int, int, int]], rank: int) -> int:
    """Sample index of the ``rank``-th upward crossing (from 0), re-reading only the block that holds it."""
    before = 0
    for start, length, count in blocks:
        if rank < before + count:
            first = max(start - 1, 0)  # the sample before the block, for a crossing at its first sample
            values = source.rows([column], first, start + length)[column]
            return first + int(_upward(values, mean)[rank - before])
        before += count
    raise ValueError(f"no upward crossing number {rank}")  # unreachable: rank < the total count


def streamed_span(source: Source, column: str, reference: ReferenceX | None, cycles: int = PATH_CYCLES) -> slice:
    """:func:`cycle_span` of a column of ``source``, read block by block (None: no finite value, the whole log).

    Two bounded passes: the upward crossings of the mean are counted block by
    block, then the two blocks holding the span's ends are read again.
    """
    if reference is None:
        return slice(0, source.samples)
    blocks = _crossing_blocks(source, column, reference.mean)
    total = sum(count for _, _, count in blocks)
    if total < cycles + 1:
        return slice(0, source.samples)
    first = (total - 1 - cycles) // 2
    return slice(_crossing(source, column, reference.mean, blocks, first),
                 _crossing(source, column, reference.mean, blocks, first + cycles) + 1)


def _pose_targets(reference: ReferenceX, count: int) -> np.ndarray:
    """The x values :func:`spread_poses` looks for [m]."""
    inset = POSE_INSET * (reference.high - reference.low)
    return np.linspace(reference.low + inset, reference.high - inset, count)


def view_of_rows(t: np.ndarray, columns: Mapping[str, np.ndarray], estimates: Sequence[str], count: int,
                 buckets: int) -> PathView:
    """The path view of rows held in memory (a span of a few periods), the reference first in ``estimates``."""
    axis = time_buckets(t, buckets)
    samples = spread_poses(columns[f"{estimates[0]}_x"], count)
    paths, poses, covariances = {}, {}, {}
    for name in estimates:
        x, y = columns[f"{name}_x"], columns[f"{name}_y"]
        kept = np.union1d(envelope_indices(axis, x), envelope_indices(axis, y))
        paths[name] = (x[kept].astype(float), y[kept].astype(float))
        poses[name] = (x[samples].astype(float), y[samples].astype(float))
        covariances[name] = tuple(columns[f"{name}_{q}"][samples].astype(float) for q in COVARIANCE)
    return PathView(False, (float(t[0]), float(t[-1])), paths, poses, covariances)


class _Nearest:
    """Per target, the first sample nearest to it so far (:func:`spread_poses` block by block)."""

    def __init__(self, targets: np.ndarray) -> None:
        self.targets = targets
        self.distance = np.full(targets.size, np.inf)
        self.index = np.zeros(targets.size, dtype=np.int64)

    def add(self, offset: int, values: np.ndarray) -> None:
        finite = np.isfinite(values)
        for k, target in enumerate(self.targets):  # a pass per pose, as spread_poses
            distance = np.where(finite, np.abs(values - target), np.inf)
            j = int(np.argmin(distance))
            if distance[j] < self.distance[k]:  # ties keep the earlier sample
                self.distance[k], self.index[k] = distance[j], offset + j


@dataclass(frozen=True)
class _Rows:
    """Rows ``start`` to ``stop - 1`` of a source as a source of their own, read in slices of ``block_rows``."""

    source: Source
    start: int
    stop: int
    block_rows: int

    @property
    def samples(self) -> int:
        return self.stop - self.start

    def blocks(self, columns: Sequence[str]) -> Iterator[dict[str, np.ndarray]]:
        for first in range(self.start, self.stop, self.block_rows):
            yield self.source.rows(columns, first, min(first + self.block_rows, self.stop))

    def rows(self, columns: Sequence[str], start: int, stop: int) -> dict[str, np.ndarray]:
        return self.source.rows(columns, self.start + start, self.start + stop)


def _reference_of(source: Source, column: str) -> ReferenceX | None:
    """Mean and extremes of the finite values of a column, in one pass (None if it has none)."""
    sums = FiniteSums()
    for block in source.blocks([column]):
        sums = sums.add(block[column])
    return sums.reference()


def _streamed_view(source: Source, estimates: Sequence[str], reference: ReferenceX | None, count: int,
                   grid: BucketGrid, whole: bool) -> PathView:
    """The path view of every row of ``source``, read block by block: envelopes of x and y, poses by nearest x."""
    envelopes = {name: (EnvelopeBuilder(grid, ["other"]), EnvelopeBuilder(grid, ["other"])) for name in estimates}
    nearest = _Nearest(_pose_targets(reference, count) if reference is not None and count >= 1 else np.zeros(0))
    cursor = BlockCursor(grid)
    for block in source.blocks(["t", *[c for name in estimates for c in (f"{name}_x", f"{name}_y")]]):
        buckets = cursor.block(block["t"])
        nearest.add(buckets.offset, block[f"{estimates[0]}_x"])
        for name, (by_x, by_y) in envelopes.items():
            x, y = block[f"{name}_x"], block[f"{name}_y"]
            by_x.add(buckets, x, {"other": y})
            by_y.add(buckets, y, {"other": x})
    cursor.close()
    samples = np.unique(nearest.index)
    rows = [source.rows([c for name in estimates for c in path_columns(name)], int(i), int(i) + 1) for i in samples]
    paths, poses, covariances = {}, {}, {}
    for name, (by_x, by_y) in envelopes.items():
        of_x, of_y = by_x.result(), by_y.result()
        index, first = np.unique(np.concatenate([of_x.index, of_y.index]), return_index=True)
        paths[name] = (np.concatenate([of_x.values, of_y.extra["other"]])[first],
                       np.concatenate([of_x.extra["other"], of_y.values])[first])
        poses[name] = tuple(np.array([row[f"{name}_{q}"][0] for row in rows], dtype=float) for q in "xy")
        covariances[name] = tuple(np.array([row[f"{name}_{q}"][0] for row in rows], dtype=float) for q in COVARIANCE)
    return PathView(whole, (grid.t_first, grid.t_last), paths, poses, covariances)


def streamed_path_view(source: Source, estimates: Sequence[str], reference: ReferenceX | None, grid: BucketGrid,
                       count: int, cycles: int = PATH_CYCLES, slice_rows: int = SLICE_ROWS) -> PathView:
    """The path figure's view of a log read block by block, in memory bounded by ``slice_rows`` and the buckets.

    Parameters
    ----------
    source : Source
        Columns ``t`` and :func:`path_columns` of every estimate.
    estimates : sequence of str
        Every system and the MLE, the reference first (its x chooses the span and the poses).
    reference : ReferenceX or None
        Mean and extremes of the reference's finite x over the whole log (None: it has none).
    grid : BucketGrid
        The log's display buckets.
    count : int
        Ellipse poses wanted.
    cycles : int
        Periods of the motion drawn.
    slice_rows : int
        Longest span read into memory in one piece; a longer one (the whole
        log, or periods of a slow motion) is read in blocks of this size.

    Returns
    -------
    PathView
        What :func:`cycle_span`, :func:`spread_poses` and the min/max
        envelopes give on the whole columns.
    """
    span = streamed_span(source, f"{estimates[0]}_x", reference, cycles)
    length = span.stop - span.start
    if length == source.samples:
        return _streamed_view(source, estimates, reference, count, grid, whole=True)
    if length > slice_rows:
        part = _Rows(source, span.start, span.stop, slice_rows)
        ends = (part.rows(["t"], 0, 1)["t"][0], part.rows(["t"], length - 1, length)["t"][0])
        span_grid = BucketGrid(float(ends[0]), float(ends[1]), length, grid.buckets)
        return _streamed_view(part, estimates, _reference_of(part, f"{estimates[0]}_x"), count, span_grid, whole=False)
    columns = source.rows(["t", *[c for name in estimates for c in path_columns(name)]], span.start, span.stop)
    return view_of_rows(columns["t"], columns, estimates, count, grid.buckets)
