"""Read-ahead, write-behind, calls in order and one call in the background: every thread plpipe starts.

numpy's whole-column operations, the compiled RLS recursion, Arrow's readers
and its encoders release the GIL, so one background thread genuinely runs
while the main thread computes. Each helper keeps exactly one item in
flight, so memory stays bounded by a block or two, and an error of the
background work is raised in the main thread, at the item it belongs to.
Where each is used, and what it saves, is listed in docs/performance.md.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from types import TracebackType
from typing import Any, TypeVar

Item = TypeVar("Item")
_END = object()  # sentinel: the producer is exhausted


def read_ahead(items: Iterable[Item]) -> Iterator[Item]:
    """Iterate ``items`` while the next item is produced in a background thread.

    Items arrive in order and each is produced exactly once; an exception of
    the producer is raised here, at the item it failed on. If the consumer
    stops early, the item in flight is finished and dropped.
    """
    iterator = iter(items)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="read-ahead") as background:
        pending = background.submit(next, iterator, _END)
        while True:
            item = pending.result()
            if item is _END:
                return
            pending = background.submit(next, iterator, _END)  # the next item while the consumer works on this one
            yield item


class WriteBehind:
    """Run writes in a background thread, one at a time, while the caller computes the next.

    Use as a context manager. :meth:`submit` first waits for the previous
    write (raising its error), so at most one write is in flight; leaving the
    block waits for the last one. When the block is left by an exception, the
    write in flight is finished (its own error dropped) before the caller
    closes what it writes to.
    """

    def __init__(self, name: str) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self._pending: Future | None = None

    def submit(self, write: Callable[..., Any], *args: Any) -> None:
        """Start ``write(*args)`` in the background once the previous write is done."""
        self.wait()
        self._pending = self._pool.submit(write, *args)

    def wait(self) -> None:
        """Wait for the write in flight, raising its error."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def __enter__(self) -> WriteBehind:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> None:
        try:
            if kind is None:
                self.wait()
            elif self._pending is not None:
                self._pending.exception()  # let the write in flight finish; the caller's error is the one raised
        finally:
            self._pool.shutdown(wait=True)


class InOrder:
    """Calls run one after the other, in the order given, in a background thread; the caller goes on at once.

    For work on data the caller hands over and never changes (the bytes of a
    file to hash). Use as a context manager: leaving the block waits until
    every call has run, and :meth:`call` raises the error of an earlier one.
    At most ``waiting`` calls wait in line (beyond, :meth:`call` waits too),
    so what they hold stays bounded. After a call has failed the later ones
    are dropped.
    """

    def __init__(self, name: str, waiting: int = 64) -> None:
        self._line: queue.Queue[tuple[Callable[..., Any], tuple[Any, ...]] | None] = queue.Queue(maxsize=waiting)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
        self._thread.start()

    def call(self, work: Callable[..., Any], *args: Any) -> None:
        """Queue ``work(*args)``."""
        self._raise()
        self._line.put((work, args))

    def _serve(self) -> None:
        while (item := self._line.get()) is not None:
            if self._error is None:
                try:
                    item[0](*item[1])
                except BaseException as error:  # raised in the caller's thread
                    self._error = error

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def __enter__(self) -> InOrder:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> None:
        self._line.put(None)
        self._thread.join()
        if kind is None:
            self._raise()


class Background:
    """One call running in a background thread from the moment it is made.

    :meth:`result` waits for it and returns its value, or raises its error;
    it may be called any number of times. The interpreter does not wait for
    the call at exit unless ``finish_at_exit`` is set.
    """

    def __init__(self, call: Callable[..., Item], *args: Any, finish_at_exit: bool = False) -> None:
        self._value: Any = None
        self._error: BaseException | None = None
        name = f"background-{getattr(call, '__name__', 'call')}"
        self._thread = threading.Thread(target=self._run, args=(call, args), name=name, daemon=not finish_at_exit)
        self._thread.start()

    def _run(self, call: Callable[..., Any], args: tuple[Any, ...]) -> None:
        try:
            self._value = call(*args)
        except BaseException as error:  # handed to the caller of result()
            self._error = error

    def result(self) -> Any:
        """The call's value once it has returned (its error raised here)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value
