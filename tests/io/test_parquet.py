"""Parquet writer: chunks written in the background, atomically, errors surfacing."""

import os

import numpy as np
import pyarrow.parquet as pq
import pytest
from plpipe.errors import OutputError
from plpipe.io import atomic
from plpipe.io.parquet import iter_chunks, read_metadata, write_chunks
from plpipe.io.provenance import file_sha256

ROWS = 1000


def _chunks(count, fail_at=None):
    rng = np.random.default_rng(0)
    for k in range(count):
        if k == fail_at:
            raise RuntimeError("producer failed")
        yield {"t": np.arange(k * ROWS, (k + 1) * ROWS) * 1e-3, "mle_x": rng.normal(size=ROWS), "mle_y": rng.normal(size=ROWS)}


def test_chunks_arrive_in_order_with_units_and_metadata(tmp_path):
    target = tmp_path / "fused.parquet"
    write_chunks(target, _chunks(5), "fused", lambda: {"samples": 5 * ROWS})
    expected = {name: np.concatenate([c[name] for c in _chunks(5)]) for name in ("t", "mle_x", "mle_y")}
    got = next(iter_chunks(target, ["t", "mle_x", "mle_y"], 10 * ROWS))
    for name, values in expected.items():
        np.testing.assert_array_equal(got[name], values)
    assert pq.ParquetFile(target).metadata.num_row_groups == 5
    assert pq.read_schema(target).field("mle_x").metadata[b"unit"] == b"m"
    assert read_metadata(target) == {"samples": 5 * ROWS}


@pytest.mark.parametrize("old_chunks", [2, 60])
def test_a_table_written_over_its_discarded_version_reads_back_whole(tmp_path, monkeypatch, old_chunks):
    monkeypatch.setattr(atomic, "DISCARD_BEHIND_BYTES", 1)  # set aside whatever its size
    target = tmp_path / "fused.parquet"
    write_chunks(target, _chunks(old_chunks), "fused", {"samples": old_chunks * ROWS})
    old_inode = os.stat(target).st_ino
    atomic.discard([target])
    write_chunks(target, _chunks(5), "fused", {"samples": 5 * ROWS})  # shorter or longer than the old version
    assert os.stat(target).st_ino == old_inode
    got = next(iter_chunks(target, ["t", "mle_x"], 100 * ROWS))
    np.testing.assert_array_equal(got["mle_x"], np.concatenate([c["mle_x"] for c in _chunks(5)]))
    assert read_metadata(target) == {"samples": 5 * ROWS}
    assert file_sha256(target, fresh=True) == file_sha256(target)  # the hash remembered as written is the file's
    atomic.discards_done()


def test_columns_are_required_and_nan_survives(tmp_path):
    """No column holds nulls (missing values are NaN), so Parquet stores them without definition levels."""
    target = tmp_path / "fused.parquet"
    values = np.array([0.5, np.nan, -np.inf, 2.0])
    write_chunks(target, [{"t": np.arange(4.0), "mle_x": values, "mle_y": values}], "fused", {})
    schema = pq.read_schema(target)
    assert not any(schema.field(name).nullable for name in schema.names)
    column = pq.ParquetFile(target).metadata.row_group(0).column(1)
    assert column.path_in_schema == "mle_x" and column.statistics.null_count == 0
    np.testing.assert_array_equal(next(iter_chunks(target, ["mle_x"], 10))["mle_x"], values)
    assert pq.ParquetFile(target).schema.column(1).max_definition_level == 0


@pytest.mark.parametrize("fail_at", [0, 1, 3])
def test_failing_producer_keeps_the_previous_file(tmp_path, fail_at):
    target = tmp_path / "fused.parquet"
    write_chunks(target, _chunks(2), "fused", {"run": "previous"})
    before = target.read_bytes()
    with pytest.raises(RuntimeError, match="producer failed"):
        write_chunks(target, _chunks(5, fail_at=fail_at), "fused", {"run": "new"})
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fused.parquet"]  # no temporary file left


def test_a_chunk_that_does_not_match_the_first_is_an_error(tmp_path):
    target = tmp_path / "fused.parquet"

    def chunks():
        yield {"t": np.zeros(3), "mle_x": np.zeros(3)}
        yield {"t": np.zeros(3)}  # mle_x missing

    with pytest.raises(KeyError, match="mle_x"):
        write_chunks(target, chunks(), "fused", {})
    assert not target.exists()


def test_a_failing_background_write_is_raised(tmp_path, monkeypatch):
    target = tmp_path / "fused.parquet"
    calls = []

    def failing_write(self, batch, *args, **kwargs):
        calls.append(batch.num_rows)
        raise OSError("disk full")

    monkeypatch.setattr(pq.ParquetWriter, "write_batch", failing_write)
    with pytest.raises(OutputError, match="fused.parquet: cannot write: disk full"):
        write_chunks(target, _chunks(4), "fused", {})
    assert calls and len(calls) <= 2  # stopped at the first failed write (at most one more in flight)
    assert not target.exists()


def test_every_row_group_is_flushed_by_its_own_thread_before_the_rename(tmp_path, monkeypatch):
    import threading

    target = tmp_path / "fused.parquet"
    events, real_fdatasync, real_fsync, real_replace = [], os.fdatasync, os.fsync, os.replace
    monkeypatch.setattr(os, "fdatasync", lambda fd: (events.append(("fdatasync", threading.current_thread().name)), real_fdatasync(fd))[1])
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append(("fsync", threading.current_thread().name)), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda *a, **k: (events.append(("replace", "")), real_replace(*a, **k))[1])
    write_chunks(target, _chunks(5), "fused", {})
    kinds = [kind for kind, _ in events]
    assert kinds == ["fdatasync"] * 5 + ["fsync", "replace"]  # one per row group, all before the final fsync and the rename
    assert {name for kind, name in events if kind == "fdatasync"} == {"fdatasync"}  # not the writer's thread


def test_a_failing_flush_is_raised_and_leaves_no_file(tmp_path, monkeypatch):
    target = tmp_path / "fused.parquet"

    def refuse(fd):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "fdatasync", refuse)
    with pytest.raises(OutputError, match="fused.parquet: cannot write: Input/output error"):
        write_chunks(target, _chunks(4), "fused", {})
    assert not target.exists() and list(tmp_path.iterdir()) == []
