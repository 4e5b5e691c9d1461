"""Arrow <-> numpy through the data buffers (plpipe.io.arrow_numpy): pyarrow's own conversions as the reference."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.io.arrow_numpy import column_values, float_array, numpy_dtype

NUMERIC_TYPES = [pa.int8(), pa.int16(), pa.int32(), pa.int64(), pa.uint8(), pa.uint16(), pa.uint32(), pa.uint64(), pa.float16(), pa.float32(), pa.float64()]


@pytest.mark.parametrize("kind", NUMERIC_TYPES, ids=str)
def test_dtype_matches_pyarrow(kind):
    assert numpy_dtype(kind) == np.dtype(kind.to_pandas_dtype())


@pytest.mark.parametrize("kind", [pa.bool_(), pa.string(), pa.timestamp("s"), pa.decimal128(5, 2)], ids=str)
def test_other_types_are_refused(kind):
    with pytest.raises(TypeError, match="not a plain numeric"):
        numpy_dtype(kind)


@settings(max_examples=50, deadline=None)
@given(
    kind=st.sampled_from(NUMERIC_TYPES),
    chunks=st.lists(st.lists(st.integers(0, 100), max_size=20), min_size=1, max_size=4),
    start=st.integers(0, 5),
)
def test_chunked_and_sliced_columns_equal_pyarrow_to_numpy(kind, chunks, start):
    column = pa.chunked_array([pa.array(chunk, kind) for chunk in chunks], type=kind).slice(start)  # offsets inside chunks
    expected = column.to_numpy().astype(np.float64) if len(column) else np.empty(0)
    values = column_values(column)
    assert values.dtype == np.float64
    np.testing.assert_array_equal(values, expected)
    np.testing.assert_array_equal(column_values(column, np.int64), expected.astype(np.int64))


def test_large_integers_cast_as_numpy_casts():
    big = [2**62 + 1, -(2**53) - 1, 2**63 - 1]
    np.testing.assert_array_equal(column_values(pa.array(big, pa.int64())), np.array(big, dtype=np.int64).astype(np.float64))


def test_nulls_are_refused():
    with pytest.raises(ValueError, match="1 nulls"):
        column_values(pa.array([1.0, None]))


@pytest.mark.parametrize("values", [np.arange(6.0), np.arange(12.0)[::2], np.arange(6), np.arange(6.0, dtype=np.float32)], ids=["contiguous", "strided", "integers", "float32"])
def test_float_array_round_trip(values):
    array = float_array(values)
    assert array.type == pa.float64() and array.null_count == 0
    np.testing.assert_array_equal(array.to_numpy(), values.astype(np.float64))
    np.testing.assert_array_equal(column_values(array), values)


def test_memory_is_shared_both_ways_when_the_type_matches():
    values = np.arange(4.0)
    array = float_array(values)
    assert array.buffers()[1].address == values.ctypes.data  # no copy on the way in
    view = column_values(array)
    assert np.shares_memory(view, values) and not view.flags.writeable  # nor on the way out
    sliced = column_values(array.slice(1))
    np.testing.assert_array_equal(sliced, [1.0, 2.0, 3.0])
    assert np.shares_memory(sliced, values)


@pytest.mark.parametrize(
    "column, dtype",
    [(pa.chunked_array([[1.0], [2.0]]), np.float64), (pa.array([1, 2]), np.float64), (pa.array([1.0, 2.0]), np.float32)],
    ids=["two chunks", "integers to float", "float to float32"],
)
def test_a_new_writable_array_otherwise(column, dtype):
    values = column_values(column, dtype)
    assert values.dtype == dtype and values.flags.writeable
    values[0] = 99.0
    assert column[0].as_py() == 1.0


def test_float_array_refuses_a_table():
    with pytest.raises(ValueError, match="one-dimensional"):
        float_array(np.zeros((2, 2)))


def test_no_pandas_import():
    # the point of the module: a fresh interpreter converts both ways without loading pandas
    code = (
        "import sys, numpy as np, pyarrow as pa\n"
        "from plpipe.io.arrow_numpy import column_values, float_array\n"
        "column_values(pa.chunked_array([float_array(np.arange(3.0))]))\n"
        "print('pandas' in sys.modules)\n"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
