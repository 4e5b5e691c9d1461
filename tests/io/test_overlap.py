"""read_ahead and WriteBehind: one background item or write in flight, in order, errors surfacing in the caller."""

import threading

import pytest
from plpipe.io.overlap import Background, InOrder, WriteBehind, read_ahead


def test_items_arrive_in_order_each_computed_once():
    produced = []

    def items():
        for k in range(50):
            produced.append(k)
            yield k

    assert list(read_ahead(items())) == list(range(50))
    assert produced == list(range(50))


def test_the_producer_runs_in_another_thread_ahead_of_the_consumer():
    threads, ready = [], threading.Event()

    def items():
        threads.append(threading.get_ident())
        yield 0
        threads.append(threading.get_ident())
        ready.set()  # produced while the consumer still holds item 0
        yield 1

    consumer = read_ahead(items())
    assert next(consumer) == 0
    assert ready.wait(timeout=10)
    assert list(consumer) == [1]
    assert threading.get_ident() not in threads


def test_a_producer_error_is_raised_at_its_item():
    def items():
        yield 1
        raise ValueError("bad block")

    consumer = read_ahead(items())
    assert next(consumer) == 1
    with pytest.raises(ValueError, match="bad block"):
        next(consumer)


def test_empty_and_early_stop():
    assert list(read_ahead(iter(()))) == []
    consumer = read_ahead(iter(range(10)))
    assert next(consumer) == 0
    consumer.close()  # the item in flight is finished and dropped, no thread left waiting


def test_write_behind_runs_writes_in_order_in_another_thread():
    done, threads = [], []

    def write(k):
        threads.append(threading.get_ident())
        done.append(k)

    with WriteBehind("test") as behind:
        for k in range(20):
            behind.submit(write, k)
    assert done == list(range(20))
    assert threading.get_ident() not in threads


def test_write_behind_keeps_one_write_in_flight():
    in_flight, most = [0], [0]
    lock = threading.Lock()

    def write(_):
        with lock:
            in_flight[0] += 1
            most[0] = max(most[0], in_flight[0])
        threading.Event().wait(0.002)
        with lock:
            in_flight[0] -= 1

    with WriteBehind("test") as behind:
        for k in range(10):
            behind.submit(write, k)
    assert most[0] == 1


def test_a_write_error_is_raised_at_the_next_submit():
    def write(k):
        if k == 1:
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"), WriteBehind("test") as behind:
        behind.submit(write, 0)
        behind.submit(write, 1)
        behind.submit(write, 2)  # waits for write 1 and raises its error


def test_a_write_error_is_raised_when_the_block_ends():
    def write(_):
        raise OSError("read-only file system")

    with pytest.raises(OSError, match="read-only"), WriteBehind("test") as behind:
        behind.submit(write, 0)


def test_the_callers_error_wins_and_the_write_in_flight_finishes():
    finished = threading.Event()

    def write(_):
        threading.Event().wait(0.05)
        finished.set()

    with pytest.raises(KeyError), WriteBehind("test") as behind:
        behind.submit(write, 0)
        raise KeyError("producer failed")
    assert finished.is_set()


def test_in_order_runs_every_call_in_order_in_one_other_thread_and_the_block_waits_for_them():
    seen, threads, release = [], set(), threading.Event()

    def work(item):
        release.wait(5)
        seen.append(item)
        threads.add(threading.get_ident())

    with InOrder("test", waiting=100) as line:
        for item in range(50):
            line.call(work, item)  # returns at once: nothing has run yet
        assert seen == []
        release.set()
    assert seen == list(range(50))  # all of them, in order, once the block is left
    assert threads and threading.get_ident() not in threads and len(threads) == 1


def test_in_order_holds_at_most_its_waiting_calls():
    release, calls = threading.Event(), []
    line = InOrder("test", waiting=2)
    queued = Background(lambda: [line.call(lambda i: (release.wait(5), calls.append(i)), i) for i in range(6)])
    assert not release.wait(0.2)
    assert calls == [] and queued._thread.is_alive()  # the caller waits: one call running, two in line
    release.set()
    queued.result()
    line.__exit__(None, None, None)
    assert calls == list(range(6))


def test_in_order_raises_an_error_at_the_next_call_or_when_the_block_ends_and_drops_the_rest():
    ran = []

    def fail():
        raise ValueError("hash failed")

    with pytest.raises(ValueError, match="hash failed"):
        with InOrder("test") as line:
            line.call(fail)
            line.call(ran.append, 1)  # dropped once an earlier call failed
    assert ran == []
    line = InOrder("test")
    line.call(fail)
    with pytest.raises(ValueError, match="hash failed"):
        for _ in range(1000):  # the failure is seen at a later call
            line.call(ran.append, 2)
    line.__exit__(ValueError, None, None)  # the caller's own error: nothing more raised


def test_background_runs_at_once_in_another_thread_and_returns_its_value():
    started, release, threads = threading.Event(), threading.Event(), []

    def call(a, b):
        threads.append(threading.get_ident())
        started.set()
        release.wait(10)
        return a + b

    pending = Background(call, 2, 3)
    assert started.wait(10)  # running before anyone asks for the result
    release.set()
    assert pending.result() == 5
    assert pending.result() == 5  # asked again: the same value, no second call
    assert threads[0] != threading.get_ident() and len(threads) == 1


def test_background_error_is_raised_by_result():
    def call():
        raise OSError("no such file")

    pending = Background(call)
    with pytest.raises(OSError, match="no such file"):
        pending.result()


@pytest.mark.parametrize("finish_at_exit", [True, False])
def test_the_interpreter_waits_at_exit_only_for_a_call_that_must_finish(tmp_path, finish_at_exit):
    import subprocess
    import sys

    marker = tmp_path / "done"
    script = (
        "import time\nfrom pathlib import Path\nfrom plpipe.io.overlap import Background\n"
        f"Background(lambda: (time.sleep(0.5), Path({str(marker)!r}).write_text('x')), finish_at_exit={finish_at_exit})\n"
    )
    subprocess.run([sys.executable, "-c", script], check=True, timeout=60)
    assert marker.exists() is finish_at_exit
