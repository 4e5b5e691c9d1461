"""Coverage of the logs: how much of the experiment the timeline keeps (issue 12).

Ingest keeps the reference samples that lie inside every chain log's time
span (and the laser interval where the laser log reaches). A log that starts
late, ends early or pauses therefore shortens or thins what the check sees,
without any error. Per log this module measures its span, the share of the
reference log it covers, its samples outside the kept timeline (dropped)
and its gaps: steps longer than GAP_PERIODS of its median sample period.
``share_used`` is the kept timeline's span over the longest log's span.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

GAP_PERIODS = 5.0  # [1] a step between samples longer than this many median periods is a gap
LISTED_GAPS = 5  # [1] longest gaps listed per log (all are counted)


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


def find_gaps(t: np.ndarray) -> tuple[float, np.ndarray]:
    """Median sample period and the indices of the steps that are gaps.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Strictly increasing times [s].

    Returns
    -------
    period : float
        Median of ``diff(t)`` (0 when n < 2) [s].
    starts : ndarray of int, shape (g,)
        Indices i with ``t[i + 1] - t[i] > GAP_PERIODS * period``.
    """
    if t.size < 2:
        return 0.0, np.zeros(0, dtype=int)
    steps = np.diff(t)
    period = float(np.median(steps))
    return period, np.flatnonzero(steps > GAP_PERIODS * period)


def log_coverage(file: str, t: np.ndarray, reference_t: np.ndarray, kept_s: tuple[float, float]) -> LogCoverage:
    """Coverage of one log.

    Parameters
    ----------
    file : str
        Name of the log (as the reports show it).
    t : ndarray, shape (n,), n >= 1
        The log's strictly increasing times [s].
    reference_t : ndarray, shape (m,), m >= 1
        The reference log's times, before anything is dropped [s].
    kept_s : (float, float)
        First and last time of the kept timeline [s].

    Returns
    -------
    LogCoverage
    """
    period, starts = find_gaps(t)
    lengths = np.diff(t)[starts] if starts.size else np.zeros(0)
    longest = np.sort(starts[np.argsort(-lengths, kind="stable")[:LISTED_GAPS]])
    inside = np.count_nonzero((reference_t >= t[0]) & (reference_t <= t[-1]))
    kept = np.count_nonzero((t >= kept_s[0]) & (t <= kept_s[1]))
    return LogCoverage(
        file=file,
        samples=int(t.size),
        t_first_s=float(t[0]),
        t_last_s=float(t[-1]),
        share_of_reference=inside / reference_t.size,
        samples_dropped=int(t.size - kept),
        median_period_s=period,
        gap_count=int(starts.size),
        gaps=tuple(Gap(float(t[i]), float(t[i + 1] - t[i])) for i in longest),
    )


def share_used(kept_s: tuple[float, float], logs: list[LogCoverage]) -> float:
    """The kept timeline's span over the longest log's span [1] (1 when every log is a single instant)."""
    longest = max(log.span_s for log in logs)
    return 1.0 if longest <= 0.0 else min((kept_s[1] - kept_s[0]) / longest, 1.0)


def coverage_document(kept_s: tuple[float, float], logs: list[LogCoverage]) -> dict[str, Any]:
    """What ingest stores: the kept span, ``share_used`` and one entry per log."""
    return {"timeline_s": list(kept_s), "share_used": share_used(kept_s, logs), "logs": [log.to_dict() for log in logs]}
