"""Cache-sized tiles of samples for the long whole-column computations (issue 7).

A computation of a dozen numpy steps on a column of a million samples
streams every temporary through main memory once per step. Taken a tile at
a time, every step still runs on whole columns (of the tile), and the
tile's temporaries stay in the CPU's L2 cache. Element-wise results do not
depend on the tiling.
"""

from __future__ import annotations

from collections.abc import Iterator

TILE_SAMPLES = 16_384  # [1] samples per tile: some twenty float64 temporaries of a tile fit a 1-2 MB L2 cache


def tiles(samples: int, size: int = TILE_SAMPLES) -> Iterator[slice]:
    """Consecutive slices of ``size`` samples covering ``range(samples)``, the last one shorter.

    Parameters
    ----------
    samples : int
        Number of samples n [1].
    size : int
        Samples per tile [1].

    Yields
    ------
    slice
        ``slice(start, start + size)`` for start = 0, size, 2 size, ... < n.
    """
    for start in range(0, samples, size):
        yield slice(start, start + size)
