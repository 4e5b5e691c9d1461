"""Log readers: stripped CSV headers, ambiguous columns, values out of range, counts float64 cannot hold, non-files."""

import os

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from plpipe.errors import InputError
from plpipe.io.logs import MAX_EXACT_COUNT, check_increasing, check_integral, read_columns


def csv(tmp_path, text, name="log.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("header", ["t, m1,m2", " t ,m1 , m2", "t,\tm1,m2  ", "\ufefft, m1, m2"])
@pytest.mark.parametrize("rows", ["0,1,2\n0.5,3,4\n", "0,1,2\n0.5,x,4\n"])
def test_blanks_around_header_names_are_ignored(tmp_path, header, rows):
    path = csv(tmp_path, f"{header}\n{rows}")
    if "x" in rows:  # the slow path names the bad cell under the stripped name
        with pytest.raises(InputError) as caught:
            read_columns(path, ["t", "m1"])
        assert caught.value.where == "line 3, column m1"
        return
    values = read_columns(path, ["t", "m1", "m2"])
    np.testing.assert_array_equal(values["m1"], [1.0, 3.0])
    np.testing.assert_array_equal(values["t"], [0.0, 0.5])


@pytest.mark.parametrize("header", ["t,m1,m1", "t,m1, m1"])
def test_csv_column_named_twice_is_ambiguous(tmp_path, header):
    path = csv(tmp_path, f"{header}\n0,1,2\n")
    with pytest.raises(InputError) as caught:
        read_columns(path, ["t", "m1"])
    assert caught.value.where == "m1" and "2 columns of this name" in caught.value.message


def test_csv_duplicate_that_is_not_asked_for_is_harmless(tmp_path):
    path = csv(tmp_path, "t,m1,x,x\n0,1,2,3\n1,2,3,4\n")
    np.testing.assert_array_equal(read_columns(path, ["t", "m1"])["m1"], [1.0, 2.0])


def test_parquet_column_named_twice_is_ambiguous(tmp_path):
    path = tmp_path / "log.parquet"
    pq.write_table(pa.Table.from_arrays([pa.array([0.0, 1.0]), pa.array([1, 2]), pa.array([3, 4])], names=["t", "m1", "m1"]), path)
    with pytest.raises(InputError) as caught:
        read_columns(path, ["t", "m1"])
    assert (caught.value.where, caught.value.file) == ("m1", str(path))


@pytest.mark.parametrize(("cell", "shown"), [("1e300", "1e+300"), ("-1e151", "-1e+151"), ("1.7976931348623157e308", "1.7976931348623157e+308")])
def test_values_beyond_the_magnitude_limit_name_the_cell(tmp_path, cell, shown):
    path = csv(tmp_path, f"t,L1\n0,1\n1,{cell}\n")
    with pytest.raises(InputError) as caught:
        read_columns(path, ["t", "L1"])
    assert caught.value.where == "line 3, column L1"
    assert caught.value.message == f"value {shown} is out of range (at most 1e+150 in magnitude)"


def test_value_at_the_magnitude_limit_is_read(tmp_path):
    path = csv(tmp_path, "t,L1\n0,1e150\n1,-1e150\n")
    np.testing.assert_array_equal(read_columns(path, ["t", "L1"])["L1"], [1e150, -1e150])


@pytest.mark.parametrize(
    ("counts", "index"),
    [
        ([0.0, 1e29], 1),
        ([float(2**53), 0.0], 0),  # 2^53 + 1 rounds to it: refused
        ([0.0, -float(2**53)], 1),
        ([0.0, float(np.iinfo(np.uint64).max)], 1),
    ],
)
def test_counts_float64_cannot_hold_exactly(tmp_path, counts, index):
    with pytest.raises(InputError) as caught:
        check_integral(tmp_path / "e.csv", "m1", np.array(counts))
    assert caught.value.where == f"line {index + 2}, column m1"
    assert "outside the exact integer range of float64" in caught.value.message


def test_counts_up_to_the_exact_limit_pass(tmp_path):
    check_integral(tmp_path / "e.csv", "m1", np.array([MAX_EXACT_COUNT, -MAX_EXACT_COUNT, 0.0]))


@pytest.mark.parametrize("kind", [pa.uint64(), pa.int64()])
def test_parquet_integer_beyond_2_53_is_refused_at_its_row(tmp_path, kind):
    values = np.array([0, 1, np.iinfo(kind.to_pandas_dtype()).max], dtype=kind.to_pandas_dtype())
    path = tmp_path / "e.parquet"
    pq.write_table(pa.table({"t": [0.0, 1.0, 2.0], "m1": pa.array(values, type=kind)}), path)
    counts = read_columns(path, ["t", "m1"])["m1"]
    with pytest.raises(InputError) as caught:
        check_integral(path, "m1", counts)
    assert caught.value.where == "row 3, column m1"


def test_messages_print_plain_numbers(tmp_path):
    with pytest.raises(InputError) as caught:
        check_increasing(tmp_path / "l.csv", "t", np.array([3.8, 3.9, 3.9]))
    assert caught.value.message == "time is not strictly increasing (3.9 after 3.9)"
    with pytest.raises(InputError) as caught:
        check_integral(tmp_path / "l.csv", "m1", np.array([0.0, 0.055]))
    assert caught.value.message == "encoder count is not an integer (0.055)"


@pytest.mark.parametrize(("make", "message"), [(os.mkfifo, "is a named pipe (FIFO), not a regular file"), (os.mkdir, "is a directory, not a regular file")])
@pytest.mark.parametrize("name", ["log.csv", "log.parquet"])
def test_non_regular_files_are_refused_before_opening(tmp_path, make, message, name):
    make(tmp_path / name)
    with pytest.raises(InputError) as caught:
        read_columns(tmp_path / name, ["t"])
    assert (caught.value.file, caught.value.message) == (str(tmp_path / name), message)


def test_missing_and_nul_names(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        read_columns(tmp_path / "none.csv", ["t"])
    with pytest.raises(InputError) as caught:
        read_columns(str(tmp_path / "a\0b.csv"), ["t"])
    assert caught.value.message == "the file name contains a NUL character"
    assert "\\x00" in str(caught.value) and "\0" not in str(caught.value)

