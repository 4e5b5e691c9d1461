"""A CSV whose last line was cut off by a logger that stopped mid-write: dropped with a warning; anywhere else an error."""

import numpy as np
import pytest
from plpipe.errors import InputError
from plpipe.io.logs import partial_last_line, read_columns

COMPLETE = "t,a,b\n0.0,1,10\n0.1,2,20\n0.2,3,30\n"  # header (line 1) and data lines 2-4


def write(tmp_path, text, name="log.csv"):
    path = tmp_path / name
    path.write_bytes(text.encode())
    return path


@pytest.mark.parametrize(
    "tail",
    ["0.3,4", "0.3,4,", "0.3,", "0", "0.3,4,4e", "0.3,4,-", "0.3,4,40,5"],
    ids=["two of three", "empty last field", "one field", "cut in the first number", "cut in an exponent", "only a sign", "one field too many"],
)
@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_partial_last_line_is_dropped_with_a_warning(tmp_path, tail, newline):
    path = write(tmp_path, COMPLETE.replace("\n", newline) + tail)
    warnings = []
    values = read_columns(path, ["t", "a", "b"], warnings)
    np.testing.assert_array_equal(values["t"], [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(values["b"], [10.0, 20.0, 30.0])
    assert warnings == [f"{path}: line 5 is incomplete (the log ends in the middle of a line, as when the logger is stopped while writing) and was dropped"]


def test_complete_last_line_without_newline_is_kept(tmp_path):
    path = write(tmp_path, COMPLETE + "0.3,4,40")
    warnings = []
    assert read_columns(path, ["t", "b"], warnings)["b"].tolist() == [10.0, 20.0, 30.0, 40.0]
    assert warnings == [] and partial_last_line(path) is None


def test_terminated_malformed_last_line_stays_an_error(tmp_path):
    path = write(tmp_path, COMPLETE + "0.3,4,\n")
    with pytest.raises(InputError) as caught:
        read_columns(path, ["t", "a", "b"], [])
    assert caught.value.where == "line 5, column b" and "missing value" in caught.value.message


@pytest.mark.parametrize(("bad", "where"), [("0.1,x,20", "line 3, column a"), ("0.1,2,", "line 3, column b"), ("0.1,2,inf", "line 3, column b")])
def test_malformed_line_before_a_partial_last_line_is_an_error(tmp_path, bad, where):
    path = write(tmp_path, COMPLETE.replace("0.1,2,20", bad) + "0.3,4")
    with pytest.raises(InputError) as caught:
        read_columns(path, ["t", "a", "b"], [])
    assert caught.value.where == where


def test_line_number_counts_past_the_tail_block(tmp_path, monkeypatch):
    monkeypatch.setattr("plpipe.io.logs.TAIL_BLOCK_BYTES", 7)  # the last newline is found several blocks back
    monkeypatch.setattr("plpipe.io.logs.COUNT_BLOCK_BYTES", 5)
    rows = "".join(f"{i / 10},{i},{10 * i}\n" for i in range(300))
    path = write(tmp_path, "t,a,b\n" + rows + "30.0,300,")
    assert partial_last_line(path).line == 302
    warnings = []
    values = read_columns(path, ["a"], warnings)
    assert values["a"].size == 300 and "line 302" in warnings[0]


def test_only_a_partial_line_after_the_header_leaves_no_data(tmp_path):
    path = write(tmp_path, "t,a,b\n0.0,1")
    with pytest.raises(InputError, match="no data rows"):
        read_columns(path, ["t", "a"], [])


@pytest.mark.parametrize("text", ["", "t,a,b", "t,a,b\n"])
def test_no_partial_line_in_a_header_only_file(tmp_path, text):
    assert partial_last_line(write(tmp_path, text)) is None
