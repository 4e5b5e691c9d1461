"""A forward window over a log read in blocks: the samples a block of the timeline needs, and no more.

Ingest puts a log on its own clock onto the reference timeline by
interpolation. For a block of the timeline it needs the log's samples from
the last one at or before the block's first time to the first one at or
after its last; the window reads blocks forward until it holds them, and
forgets what earlier blocks needed. Memory stays bounded by a block or two
of the log however long it is.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

TIME = "t"  # the key of a window block's time column [s]


class LogWindow:
    """Consecutive samples of a log, read forward from its blocks.

    Parameters
    ----------
    blocks : iterator of dict of str to ndarray, shape (m,)
        The log's consecutive blocks, each with the strictly increasing
        time :data:`TIME` [s] and any other columns.

    Attributes
    ----------
    first : float
        The log's first time, once a block has been read [s].
    done : bool
        True once the log has been read to its end.
    """

    def __init__(self, blocks: Iterator[dict[str, np.ndarray]]) -> None:
        self._blocks = blocks
        self._held: dict[str, np.ndarray] = {}
        self.first = np.nan
        self.done = False

    def _pull(self) -> None:
        """Read one more block onto the end (or find the log ended)."""
        block = next(self._blocks, None)
        if block is None:
            self.done = True
            return
        if not self._held:
            self.first = float(block[TIME][0])
            self._held = block
        else:
            self._held = {key: np.concatenate((self._held[key], block[key])) for key in block}

    def reach(self, t: float) -> None:
        """Read on until the window holds a sample at or after ``t``, or the log ends."""
        while not self.done and (not self._held or self._held[TIME][-1] < t):
            self._pull()

    @property
    def last(self) -> float:
        """The log's last time once it is read to the end, else +inf (it lasts at least until the window's end) [s]."""
        return float(self._held[TIME][-1]) if self.done else np.inf

    def __getitem__(self, key: str) -> np.ndarray:
        """A column of the samples held."""
        return self._held[key]

    def forget_before(self, t: float) -> None:
        """Drop the samples before the last one at or before ``t`` (no later time needs them)."""
        keep = max(int(np.searchsorted(self._held[TIME], t, side="right")) - 1, 0)
        if keep:
            self._held = {key: values[keep:] for key, values in self._held.items()}

    def drain(self) -> None:
        """Read the rest of the log, holding only its last sample."""
        while True:
            if self._held:
                self.forget_before(np.inf)
            if self.done:
                return
            self._pull()
