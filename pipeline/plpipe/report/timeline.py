"""The report's time axis without the time column: its length, ends and the times of the samples it names."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Timeline:
    """What the report knows of the sample times of a log.

    Attributes
    ----------
    samples : int
        Number of samples n.
    first, last : float
        Time of the first and the last sample [s].
    picked : mapping of int to float
        Time of every sample the report names (settling times, RLS traces) [s].
    """

    samples: int
    first: float
    last: float
    picked: Mapping[int, float] = field(default_factory=dict)

    def at(self, sample: float) -> float:
        """Time of a sample [s], the index clipped to the log (it must be one of ``picked`` once clipped)."""
        return self.picked[clipped_index(sample, self.samples)]


def clipped_index(sample: float, samples: int) -> int:
    """``sample`` as an index into a log of ``samples`` samples (clipped to ``[0, samples - 1]``)."""
    return int(min(max(sample, 0), samples - 1))
