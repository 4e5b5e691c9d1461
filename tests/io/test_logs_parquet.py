"""Parquet logs (plpipe.io.logs): the Arrow shortcut reads what the pandas path reads, and leaves it every problem."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.errors import InputError
from plpipe.io.logs import read_columns


def write(path, columns: dict[str, pa.Array], row_group_size: int | None = None):
    pq.write_table(pa.table(columns), path, row_group_size=row_group_size)
    return path


def pandas_values(path, names: list[str]) -> dict[str, np.ndarray]:
    """Each column through pandas, as the reader did before the shortcut (an independent reading)."""
    frame = pd.read_parquet(path, columns=names)
    return {name: frame[name].to_numpy(dtype=float) for name in names}


@settings(max_examples=40, deadline=None)
@given(
    counts=st.lists(st.integers(-(2**62), 2**62), min_size=1, max_size=50),
    floats=st.data(),
    row_group_size=st.sampled_from([None, 1, 7]),
)
def test_integer_and_float_columns_read_as_pandas_reads_them(tmp_path_factory, counts, floats, row_group_size):
    # integers beyond 2^53 round to float64 exactly as numpy casts them; several row groups give several chunks
    size = len(counts)
    times = floats.draw(st.lists(st.floats(-1e9, 1e9), min_size=size, max_size=size))
    path = tmp_path_factory.mktemp("log") / "log.parquet"
    write(path, {"t": pa.array(times, pa.float64()), "count": pa.array(counts, pa.int64()), "small": pa.array([c % 100 for c in counts], pa.int16()), "f32": pa.array(times, pa.float32())}, row_group_size)
    names = ["t", "count", "small", "f32"]
    values = read_columns(path, names)
    for name, expected in pandas_values(path, names).items():
        assert values[name].dtype == np.float64
        np.testing.assert_array_equal(values[name], expected)


def test_only_the_asked_columns_in_the_asked_order(tmp_path):
    path = write(tmp_path / "log.parquet", {"a": pa.array([1, 2]), "b": pa.array([3.5, 4.5]), "c": pa.array(["x", "y"])})
    values = read_columns(path, ["b", "a"])
    assert list(values) == ["b", "a"]
    np.testing.assert_array_equal(values["a"], [1.0, 2.0])


@pytest.mark.parametrize(
    "column, where, message",
    [
        (pa.array([1.0, None, 3.0]), "row 2, column v", "not finite"),  # a null: NaN through pandas
        (pa.array([1.0, 2.0, float("inf")]), "row 3, column v", "not finite"),
        (pa.array([1, None, 3], pa.int64()), "row 2, column v", "not finite"),
        (pa.array(["1.5", "x", "2"]), "row 2, column v", "not a number: 'x'"),  # text: parsed by the pandas path
    ],
    ids=["null float", "infinite", "null integer", "text"],
)
def test_bad_values_are_named_as_without_the_shortcut(tmp_path, column, where, message):
    path = write(tmp_path / "log.parquet", {"t": pa.array([0.0, 1.0, 2.0]), "v": column})
    with pytest.raises(InputError, match=message) as caught:
        read_columns(path, ["t", "v"])
    assert caught.value.where == where


def test_text_numbers_and_booleans_still_read_through_pandas(tmp_path):
    path = write(tmp_path / "log.parquet", {"v": pa.array(["1.5", "2"]), "b": pa.array([True, False])})
    values = read_columns(path, ["v", "b"])
    np.testing.assert_array_equal(values["v"], [1.5, 2.0])
    np.testing.assert_array_equal(values["b"], [1.0, 0.0])


def test_missing_column_and_empty_log(tmp_path):
    path = write(tmp_path / "log.parquet", {"t": pa.array([0.0])})
    with pytest.raises(InputError, match="column not found") as caught:
        read_columns(path, ["t", "m1"])
    assert caught.value.where == "m1"
    empty = write(tmp_path / "empty.parquet", {"t": pa.array([], pa.float64())})
    with pytest.raises(InputError, match="no data rows"):
        read_columns(empty, ["t"])


def test_corrupt_file_is_named(tmp_path):
    path = tmp_path / "log.parquet"
    path.write_bytes(b"PAR1 not really")
    with pytest.raises(InputError, match="cannot read Parquet"):
        read_columns(path, ["t"])
