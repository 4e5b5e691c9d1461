"""Coverage of the logs: how much of the experiment the timeline keeps (issue 12).

Ingest keeps the reference samples that lie inside every chain log's time
span (and the laser interval where the laser log reaches). A log that starts
late, ends early or pauses therefore shortens or thins what the check sees,
without any error. Per log this module measures its span, the share of the
reference log it covers, its samples outside the kept timeline (dropped)
and its gaps: steps longer than GAP_PERIODS of its median sample period.
``share_used`` is the kept timeline's span over the longest log's span.

A log's times may be given whole or as blocks read again for each pass
(:data:`Blocks`): every number is then the same, the median exactly, in
memory bounded by SELECT_BUFFER values however long the log.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

GAP_PERIODS = 5.0  # [1] a step between samples longer than this many median periods is a gap
LISTED_GAPS = 5  # [1] longest gaps listed per log (all are counted)
SELECT_BUFFER = 1 << 20  # [1] values a median is selected among at once (8 MB); a longer log takes a radix pass or two first
RADIX_BITS = 16  # [bit] bits of the values' patterns told apart per radix pass
KEY_BITS = 64  # [bit] a float64's pattern


@dataclass(frozen=True)
class Gap:
    """A pause in a log: no sample for ``length_s`` after ``t_s``."""

    t_s: float
    length_s: float


@dataclass(frozen=True)
class LogCoverage:
    """What one log contributes to the timeline.

    Attributes
    ----------
    file : str
        The log, relative to the experiment folder.
    samples : int
        Rows of the log [1].
    t_first_s, t_last_s : float
        Its first and last time [s].
    share_of_reference : float
        Share of the reference log's samples inside ``[t_first_s, t_last_s]`` [1].
    samples_dropped : int
        Its samples outside the kept timeline's span [1].
    median_period_s : float
        Median step between its samples (0 for a single sample) [s].
    gap_count : int
        Steps longer than GAP_PERIODS median periods [1].
    gaps : tuple of Gap
        The LISTED_GAPS longest of them, in time order.
    """

    file: str
    samples: int
    t_first_s: float
    t_last_s: float
    share_of_reference: float
    samples_dropped: int
    median_period_s: float
    gap_count: int
    gaps: tuple[Gap, ...]

    @property
    def span_s(self) -> float:
        """``t_last_s - t_first_s`` [s]."""
        return self.t_last_s - self.t_first_s

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON: every attribute, the span and the gaps as objects."""
        return {**asdict(self), "span_s": self.span_s, "gaps": [asdict(gap) for gap in self.gaps]}


Blocks = Callable[[], Iterable[np.ndarray]]  # a column read again at each call, as consecutive blocks (a spilled log)


def as_blocks(values: np.ndarray | Blocks) -> Blocks:
    """A column as :data:`Blocks`: a whole array is its own single block."""
    return (lambda: (values,)) if isinstance(values, np.ndarray) else values


def steps(t: Blocks) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """The steps between consecutive samples of a column, a block at a time, across block boundaries.

    Yields
    ------
    first : int
        Index i of the block's first step ``t[i + 1] - t[i]``.
    left : ndarray, shape (k,)
        ``t[i]`` of each step [s].
    step : ndarray, shape (k,)
        ``t[i + 1] - t[i]`` [s].
    """
    before, seen = None, 0
    for block in t():
        if block.size == 0:
            continue
        left = block[:-1] if before is None else np.concatenate(([before], block[:-1]))
        yield max(seen - 1, 0), left, np.diff(block) if before is None else np.diff(block, prepend=before)
        before, seen = block[-1], seen + block.size


def _step_blocks(t: Blocks) -> Blocks:
    """Only the steps of :func:`steps`, as :data:`Blocks`."""
    return lambda: (step for _, _, step in steps(t))


def select(values: Blocks, ranks: list[int], n: int) -> dict[int, float]:
    """The ``ranks``-th smallest (0-based) of n positive floats held in blocks, exactly, in bounded memory.

    A radix selection on the bit patterns (which order positive floats as
    their values): while more than SELECT_BUFFER values share the bits
    found so far, one pass counts the next RADIX_BITS bits of those values
    and keeps the bucket holding each rank; then one pass collects the
    bucket and partitions it. A column of up to SELECT_BUFFER values is
    thus one pass and one :func:`numpy.partition`.

    Parameters
    ----------
    values : Blocks
        The column, n positive finite values.
    ranks : list of int
        Ranks wanted, each in [0, n).
    n : int
        Values in the column [1].

    Returns
    -------
    dict of int to float
        Each rank's value.
    """
    return _select(values, ranks, _Bucket(prefix=0, shift=KEY_BITS, below=0, size=n))


@dataclass(frozen=True)
class _Bucket:
    """The values whose bit patterns above bit ``shift`` are ``prefix``: ``size`` of them, ``below`` values smaller than all."""

    prefix: int
    shift: int
    below: int
    size: int

    def keys(self, block: np.ndarray) -> np.ndarray:
        """The bit patterns (uint64) of a block's values inside the bucket."""
        keys = np.ascontiguousarray(block, dtype=np.float64).view(np.uint64)
        return keys if self.shift >= KEY_BITS else keys[(keys >> np.uint64(self.shift)) == np.uint64(self.prefix)]


def _select(values: Blocks, ranks: list[int], bucket: _Bucket) -> dict[int, float]:
    """:func:`select` inside one bucket holding every rank."""
    if bucket.shift == 0:  # every value of the bucket has this bit pattern
        return dict.fromkeys(ranks, float(np.array([bucket.prefix], dtype=np.uint64).view(np.float64)[0]))
    if bucket.size <= SELECT_BUFFER:
        held = np.concatenate([bucket.keys(block) for block in values()]).view(np.float64)
        parted = np.partition(held, sorted({rank - bucket.below for rank in ranks}))
        return {rank: float(parted[rank - bucket.below]) for rank in ranks}
    shift = bucket.shift - RADIX_BITS
    digit_mask = np.uint64((1 << RADIX_BITS) - 1)
    counts = np.zeros(1 << RADIX_BITS, dtype=np.int64)
    for block in values():
        digits = (bucket.keys(block) >> np.uint64(shift)) & digit_mask
        counts += np.bincount(digits.astype(np.intp), minlength=1 << RADIX_BITS)
    ends = bucket.below + np.cumsum(counts)
    digit_of = {rank: int(np.searchsorted(ends, rank, side="right")) for rank in ranks}
    found: dict[int, float] = {}
    for digit in sorted(set(digit_of.values())):
        inner = _Bucket((bucket.prefix << RADIX_BITS) | digit, shift, int(ends[digit] - counts[digit]), int(counts[digit]))
        found.update(_select(values, [rank for rank in ranks if digit_of[rank] == digit], inner))
    return found


def median(values: Blocks, n: int) -> float:
    """The median of n positive floats held in blocks, as :func:`numpy.median` of them all gives it (0 when n = 0)."""
    if n == 0:
        return 0.0
    middle = select(values, sorted({(n - 1) // 2, n // 2}), n)
    return float(np.median(np.array([middle[(n - 1) // 2], middle[n // 2]])))


def find_gaps(t: np.ndarray | Blocks, samples: int | None = None) -> tuple[float, int, list[Gap]]:
    """Median sample period, number of gaps and the LISTED_GAPS longest gaps of a log.

    Parameters
    ----------
    t : ndarray, shape (n,), or Blocks
        Strictly increasing times [s].
    samples : int, optional
        n, when known (else counted in a pass over ``t``) [1].

    Returns
    -------
    period : float
        Median of ``diff(t)`` (0 when n < 2) [s].
    count : int
        Steps i with ``t[i + 1] - t[i] > GAP_PERIODS * period`` [1].
    gaps : list of Gap
        The LISTED_GAPS longest of them (the earliest first among equal
        lengths), in time order.
    """
    t = as_blocks(t)
    n = max((sum(block.size for block in t()) if samples is None else samples) - 1, 0)  # steps
    period = median(_step_blocks(t), n)
    count, first, left, length = 0, np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    for start, lefts, step in steps(t) if n else ():
        starts = np.flatnonzero(step > GAP_PERIODS * period)
        count += starts.size
        first, left, length = np.concatenate((first, start + starts)), np.concatenate((left, lefts[starts])), np.concatenate((length, step[starts]))
        longest = np.lexsort((first, -length))[:LISTED_GAPS]  # longest first, the earliest first among equal lengths
        first, left, length = first[longest], left[longest], length[longest]
    order = np.argsort(first)
    return period, count, [Gap(float(left[i]), float(length[i])) for i in order]


@dataclass(frozen=True)
class _Pass:
    """One pass over a column: its first and last value, its size and how many values lie in a range."""

    first: float
    last: float
    total: int
    inside: int


def _count_between(t: Blocks, low: float, high: float) -> _Pass:
    """The column's ends and size, and its values in [low, high], in one pass."""
    ends: list[float] = []
    inside = total = 0
    for block in t():
        if block.size:
            ends = [ends[0] if ends else float(block[0]), float(block[-1])]
            inside += int(np.count_nonzero((block >= low) & (block <= high)))
            total += block.size
    return _Pass(ends[0], ends[1], total, inside)


def log_coverage(file: str, t: np.ndarray | Blocks, reference_t: np.ndarray | Blocks, kept_s: tuple[float, float]) -> LogCoverage:
    """Coverage of one log, from its times whole or in blocks (the same numbers either way).

    Parameters
    ----------
    file : str
        Name of the log (as the reports show it).
    t : ndarray, shape (n,), n >= 1, or Blocks
        The log's strictly increasing times [s].
    reference_t : ndarray, shape (m,), m >= 1, or Blocks
        The reference log's times, before anything is dropped [s].
    kept_s : (float, float)
        First and last time of the kept timeline [s].

    Returns
    -------
    LogCoverage
    """
    t, reference_t = as_blocks(t), as_blocks(reference_t)
    log = _count_between(t, *kept_s)
    period, count, gaps = find_gaps(t, log.total)
    reference = _count_between(reference_t, log.first, log.last)
    return LogCoverage(
        file=file,
        samples=log.total,
        t_first_s=log.first,
        t_last_s=log.last,
        share_of_reference=reference.inside / reference.total,
        samples_dropped=log.total - log.inside,
        median_period_s=period,
        gap_count=count,
        gaps=tuple(gaps),
    )


def share_used(kept_s: tuple[float, float], logs: list[LogCoverage]) -> float:
    """The kept timeline's span over the longest log's span [1] (1 when every log is a single instant)."""
    longest = max(log.span_s for log in logs)
    return 1.0 if longest <= 0.0 else min((kept_s[1] - kept_s[0]) / longest, 1.0)


def coverage_document(kept_s: tuple[float, float], logs: list[LogCoverage]) -> dict[str, Any]:
    """What ingest stores: the kept span, ``share_used`` and one entry per log."""
    return {"timeline_s": list(kept_s), "share_used": share_used(kept_s, logs), "logs": [log.to_dict() for log in logs]}
