"""read_table_columns (the report's reader) and read_table: whole columns as numpy arrays filled chunk by chunk, single precision on request."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from plpipe.errors import InputError
from plpipe.io import parquet


@pytest.fixture
def table_file(tmp_path):
    rng = np.random.default_rng(0)
    columns = {"t": np.arange(2500) * 1e-3, "a": rng.normal(size=2500), "b": rng.normal(size=2500)}
    path = tmp_path / "table.parquet"
    pq.write_table(pa.table(columns), path, row_group_size=700)
    return path, columns


@pytest.mark.parametrize("chunk_rows", [1 << 20, 1000, 1])
def test_columns_come_back_whole_and_exact(table_file, monkeypatch, chunk_rows):
    path, columns = table_file
    monkeypatch.setattr(parquet, "READ_CHUNK_ROWS", chunk_rows)
    read = parquet.read_table_columns(path, ["b", "t"], 2500)
    assert list(read) == ["b", "t"]
    for name, values in read.items():
        assert values.dtype == np.float64 and values.flags.writeable
        np.testing.assert_array_equal(values, columns[name])


def test_single_precision_columns_are_float32_of_the_same_values(table_file):
    path, columns = table_file
    read = parquet.read_table_columns(path, ["t", "a"], 2500, single_precision=["a"])
    assert read["t"].dtype == np.float64 and read["a"].dtype == np.float32
    np.testing.assert_array_equal(read["a"], columns["a"].astype(np.float32))


def test_an_empty_table_gives_empty_columns(tmp_path):
    path = tmp_path / "empty.parquet"
    pq.write_table(pa.table({"t": pa.array([], pa.float64()), "a": pa.array([], pa.float64())}), path)
    read = parquet.read_table_columns(path, ["t", "a"], 0, single_precision=["a"])
    assert read["t"].shape == (0,) and read["a"].dtype == np.float32


def test_a_missing_column_is_an_input_error(table_file):
    path, _ = table_file
    with pytest.raises(InputError, match="column missing"):
        parquet.read_table_columns(path, ["t", "zz"], 2500)


@pytest.mark.parametrize(("rows", "message"), [(2499, "more than the 2499 rows"), (2501, "2500 rows, not the 2501")])
def test_a_table_that_does_not_line_up_is_an_input_error(table_file, rows, message):
    path, _ = table_file
    with pytest.raises(InputError, match=message) as caught:
        parquet.read_table_columns(path, ["t"], rows)
    assert caught.value.file == str(path)


def test_rows_default_to_the_table_and_read_table_wraps_them(table_file):
    path, columns = table_file
    read = parquet.read_table_columns(path, ["a"])
    np.testing.assert_array_equal(read["a"], columns["a"])
    frame = parquet.read_table(path)
    assert list(frame.columns) == ["t", "a", "b"]
    np.testing.assert_array_equal(frame["b"].to_numpy(), columns["b"])
