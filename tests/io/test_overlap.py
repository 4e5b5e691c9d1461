"""prefetched: the next item is produced in a background thread, in order, errors surfacing."""

import threading

import pytest
from plpipe.io.overlap import prefetched


def test_items_arrive_in_order_each_computed_once():
    produced = []

    def items():
        for k in range(50):
            produced.append(k)
            yield k

    assert list(prefetched(items())) == list(range(50))
    assert produced == list(range(50))


def test_the_producer_runs_in_another_thread_ahead_of_the_consumer():
    threads, ready = [], threading.Event()

    def items():
        threads.append(threading.get_ident())
        yield 0
        threads.append(threading.get_ident())
        ready.set()  # produced while the consumer still holds item 0
        yield 1

    consumer = prefetched(items())
    assert next(consumer) == 0
    assert ready.wait(timeout=10)
    assert list(consumer) == [1]
    assert threading.get_ident() not in threads


def test_a_producer_error_is_raised_at_its_item():
    def items():
        yield 1
        raise ValueError("bad block")

    consumer = prefetched(items())
    assert next(consumer) == 1
    with pytest.raises(ValueError, match="bad block"):
        next(consumer)


def test_empty_and_early_stop():
    assert list(prefetched(iter(()))) == []
    consumer = prefetched(iter(range(10)))
    assert next(consumer) == 0
    consumer.close()  # the item in flight is finished and dropped, no thread left waiting
