"""The forward window over a log (plpipe.io.log_window): it holds what a block of the timeline needs, and forgets the rest."""

from __future__ import annotations

import numpy as np
from plpipe.io.log_window import TIME, LogWindow


def blocks(t: np.ndarray, size: int):
    for start in range(0, t.size, size):
        yield {TIME: t[start : start + size], "v": 10 * t[start : start + size]}


def test_reach_reads_until_a_sample_at_or_after_the_time():
    t = np.arange(20.0)
    window = LogWindow(blocks(t, 3))
    window.reach(4.0)
    assert window[TIME].tolist() == [0, 1, 2, 3, 4, 5] and window.first == 0.0 and window.last == np.inf
    window.forget_before(4.5)  # keep the last sample at or before 4.5
    assert window[TIME].tolist() == [4, 5] and window["v"].tolist() == [40, 50]
    window.forget_before(-1.0)  # nothing before the first held sample: all kept
    assert window[TIME].tolist() == [4, 5]


def test_the_end_of_the_log_is_known_once_it_is_read():
    window = LogWindow(blocks(np.arange(7.0), 4))
    window.reach(100.0)
    assert window.done and window.last == 6.0 and window[TIME].size == 7
    window.drain()
    assert window.done and window[TIME].tolist() == [6.0]


def test_drain_reads_everything_and_holds_only_the_last_sample():
    seen = []

    def counted():
        for block in blocks(np.arange(11.0), 2):
            seen.append(block[TIME].size)
            yield block

    window = LogWindow(counted())
    window.reach(0.0)
    window.drain()
    assert sum(seen) == 11 and window[TIME].tolist() == [10.0] and window.first == 0.0 and window.last == 10.0
