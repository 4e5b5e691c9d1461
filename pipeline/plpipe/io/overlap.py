"""Overlap a stage's sequential parts on the machine's cores.

numpy's whole-column operations, the compiled RLS recursion and Arrow's
encoders release the GIL, so a producer running in a thread (the RLS
estimates of the next block) genuinely runs while the main thread works on
the previous block (corrected positions) and the Parquet writer compresses
the one before.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

Item = TypeVar("Item")
_END = object()  # sentinel: the producer is exhausted


def prefetched(items: Iterable[Item]) -> Iterator[Item]:
    """Iterate ``items`` with the next item computed in a background thread meanwhile.

    Items arrive in order and each is computed exactly once; an exception of
    the producer is raised here, at the item it failed on. If the consumer
    stops early, the item in flight is finished and dropped.
    """
    iterator = iter(items)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="prefetch") as background:
        pending = background.submit(next, iterator, _END)
        while True:
            item = pending.result()
            if item is _END:
                return
            pending = background.submit(next, iterator, _END)  # the next item while the consumer works on this one
            yield item
