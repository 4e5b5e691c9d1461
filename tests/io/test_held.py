"""Tables held in memory after they are written: the same values as the file, bounded, never stale."""

import os

import numpy as np
import pytest
from plpipe.errors import InputError
from plpipe.io import held
from plpipe.io.held import holding
from plpipe.io.parquet import iter_chunks, write_chunks

COLUMNS = ["t", "mle_x", "mle_y"]


def _blocks(sizes, seed=0):
    rng = np.random.default_rng(seed)
    start = 0
    for size in sizes:
        values = rng.normal(size=(2, size))
        values[0, ::7] = np.nan  # NaN survives both ways
        yield {"t": np.arange(start, start + size) * 1e-3, "mle_x": values[0], "mle_y": values[1]}
        start += size


def _write(path, sizes, seed=0, rows=None):
    """write_chunks with the rows announced (as the stages announce them)."""
    write_chunks(path, _blocks(sizes, seed), "fused", {}, rows=sum(sizes) if rows is None else rows)


def _read_all(path, columns, rows):
    return list(iter_chunks(path, columns, rows))


def _from_disk(path, columns, rows):
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("plpipe.io.parquet.held_chunks", lambda *args: None)
        return _read_all(path, columns, rows)


def _assert_same_chunks(got, expected):
    assert [len(c["t"]) for c in got] == [len(c["t"]) for c in expected]
    for mine, theirs in zip(got, expected):
        assert mine.keys() == theirs.keys()
        for name in mine:
            np.testing.assert_array_equal(mine[name], theirs[name], strict=True)


@pytest.mark.parametrize("rows", [1, 250, 1000, 1024, 3000, 10_000])
@pytest.mark.parametrize("columns", [COLUMNS, ["mle_y", "t"]])
def test_held_chunks_are_the_files_chunks(tmp_path, rows, columns):
    """Any block size, aligned with the written blocks or not: the same rows, values and block lengths as the file."""
    target = tmp_path / "fused.parquet"
    with holding():
        _write(target, [1000, 1000, 600, 1400])
        served = held.held_chunks(target, columns, rows)
        assert served is not None
        got = list(served)
    _assert_same_chunks(got, _from_disk(target, columns, rows))
    assert all(not values.flags.writeable for chunk in got for values in chunk.values())


def test_nothing_is_held_outside_a_run_and_everything_goes_at_its_end(tmp_path):
    target = tmp_path / "fused.parquet"
    _write(target, [100])
    assert held.held_chunks(target, COLUMNS, 10) is None
    with holding():
        _write(target, [100])
        assert held.held_chunks(target, COLUMNS, 10) is not None
    assert held.held_chunks(target, COLUMNS, 10) is None


def test_a_table_let_go_is_read_from_disk_and_the_others_stay(tmp_path):
    first, second = tmp_path / "fused.parquet", tmp_path / "other.parquet"
    with holding():
        _write(first, [100])
        _write(second, [100], seed=1)
        held.let_go([first, tmp_path / "never-held.parquet"])
        assert held.held_chunks(first, COLUMNS, 10) is None
        assert held.held_chunks(second, COLUMNS, 10) is not None
        _assert_same_chunks(_read_all(first, COLUMNS, 10), _from_disk(first, COLUMNS, 10))


def test_a_file_changed_since_it_was_written_is_read_from_disk(tmp_path):
    target = tmp_path / "fused.parquet"
    other = tmp_path / "other.parquet"
    with holding():
        _write(target, [100])
        _write(other, [100], seed=1)
        os.replace(other, target)  # another file in its place
        assert held.held_chunks(target, COLUMNS, 10) is None
        _assert_same_chunks(_read_all(target, COLUMNS, 10), _from_disk(target, COLUMNS, 10))
        stat = target.stat()
        _write(target, [100])
        os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1))  # touched
        assert held.held_chunks(target, COLUMNS, 10) is None
        target.unlink()
        assert held.held_chunks(target, COLUMNS, 10) is None


def test_a_missing_column_is_reported_as_it_is_from_disk(tmp_path):
    target = tmp_path / "fused.parquet"
    with holding():
        _write(target, [100])
        assert held.held_chunks(target, ["t", "nope"], 10) is None
        with pytest.raises(InputError, match="column missing") as raised:
            _read_all(target, ["t", "nope"], 10)
    assert raised.value.where == "nope"


def test_memory_is_bounded_oldest_table_first(tmp_path, monkeypatch):
    one_table = 3 * 8 * 1000  # [B] three float64 columns of 1000 rows
    monkeypatch.setattr(held, "HELD_BYTES", 2 * one_table)
    first, second, third, large = (tmp_path / f"{name}.parquet" for name in ("a", "b", "c", "large"))
    with holding():
        for path in (first, second):
            _write(path, [500, 500])
        assert all(held.held_chunks(p, COLUMNS, 10) is not None for p in (first, second))
        _write(third, [1000])
        assert held.held_chunks(first, COLUMNS, 10) is None  # let go to make room
        assert all(held.held_chunks(p, COLUMNS, 10) is not None for p in (second, third))
        _write(large, [1000, 1000, 1])
        assert held.held_chunks(large, COLUMNS, 10) is None  # larger than the budget: never held
        _write(large, [1000, 1000, 1], rows=10)
        assert held.held_chunks(large, COLUMNS, 10) is None  # more rows than announced: given up on the way
        assert sum(t.nbytes for t in held._held.values()) <= held.HELD_BYTES
        _assert_same_chunks(_read_all(large, COLUMNS, 700), _from_disk(large, COLUMNS, 700))


def test_a_failed_write_holds_nothing_and_lets_the_old_table_go(tmp_path):
    target = tmp_path / "fused.parquet"

    def failing():
        yield from _blocks([100])
        raise RuntimeError("producer failed")

    with holding():
        _write(target, [100])
        with pytest.raises(RuntimeError):
            write_chunks(target, failing(), "fused", {}, rows=200)
        assert held.held_chunks(target, COLUMNS, 10) is None  # the previous file is intact and read from disk
        assert len(_read_all(target, COLUMNS, 10)) == 10


def test_nested_runs_hold_until_the_outer_one_ends(tmp_path):
    target = tmp_path / "fused.parquet"
    with holding():
        with holding():
            _write(target, [100])
        assert held.held_chunks(target, COLUMNS, 10) is not None
    assert held.held_chunks(target, COLUMNS, 10) is None


def test_a_table_known_not_to_fit_is_not_even_collected(tmp_path, monkeypatch):
    """A long log costs no memory here: the announced rows decide before the first block is kept."""
    monkeypatch.setattr(held, "HELD_BYTES", 3 * 8 * 1000)
    with holding():
        collector = held.Collector(tmp_path / "fused.parquet", rows=1001)
        collector.add(next(_blocks([10])))
        assert collector.blocks == [] and not collector.enabled
        fits = held.Collector(tmp_path / "fused.parquet", rows=1000)
        fits.add(next(_blocks([10])))
        assert len(fits.blocks) == 1


def test_unknown_rows_or_no_later_reader_means_not_held(tmp_path):
    target = tmp_path / "fused.parquet"
    with holding():
        write_chunks(target, _blocks([100]), "fused", {})  # rows unknown (a CSV log's ingest)
        assert held.held_chunks(target, COLUMNS, 10) is None
        with held.keeping_writes(False):  # the last stage of the run: nothing reads its output
            _write(target, [100])
        assert held.held_chunks(target, COLUMNS, 10) is None
        _write(target, [100])
        assert held.held_chunks(target, COLUMNS, 10) is not None
