"""Log readers a block at a time (issue 16): the blocks join to the whole read, and a bad value is named by its line or row in the file."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from plpipe.errors import InputError
from plpipe.io.logs import check_increasing, check_integral, open_log, read_columns

ROWS = 50
NAMES = ["t", "a", "b"]


def frame() -> pd.DataFrame:
    i = np.arange(ROWS)
    return pd.DataFrame({"t": 0.1 * i, "a": i * 1000 + 7, "b": np.sqrt(i + 0.5)})


def write_log(tmp_path, suffix: str, data: pd.DataFrame | None = None, tail: str = ""):
    data = frame() if data is None else data
    path = tmp_path / f"log.{suffix}"
    if suffix == "csv":
        path.write_text(data.to_csv(index=False) + tail)
    else:
        pq.write_table(pa.Table.from_pandas(data, preserve_index=False), path, row_group_size=16)
    return path


def blocks_of(monkeypatch, rows: int, csv_bytes: int) -> None:
    monkeypatch.setattr("plpipe.io.logs.LOG_BLOCK_ROWS", rows)
    monkeypatch.setattr("plpipe.io.logs.CSV_BLOCK_BYTES", csv_bytes)


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
@pytest.mark.parametrize(("rows", "csv_bytes"), [(1, 1), (7, 53), (16, 200), (1000, 1 << 20)])
def test_blocks_join_to_the_whole_log(tmp_path, monkeypatch, suffix, rows, csv_bytes):
    path = write_log(tmp_path, suffix, tail="5.0,5" if suffix == "csv" else "")  # CSV: a cut-off last line too
    whole_warnings: list[str] = []
    whole = read_columns(path, NAMES, whole_warnings)
    blocks_of(monkeypatch, rows, csv_bytes)
    warnings: list[str] = []
    blocks = list(open_log(path, NAMES, warnings))
    assert warnings == whole_warnings and len(warnings) == (suffix == "csv")
    assert [block.start for block in blocks] == list(np.cumsum([0] + [block.rows for block in blocks[:-1]]))
    assert all(block.rows >= 1 for block in blocks) and (len(blocks) > 1) == (rows < ROWS)
    for name in NAMES:
        joined = np.concatenate([block.values[name] for block in blocks])
        assert joined.dtype == np.float64 and np.array_equal(joined, whole[name])
    np.testing.assert_array_equal(whole["a"], frame()["a"])


@pytest.mark.parametrize("row", [0, 22, ROWS - 1], ids=["first", "middle", "last"])
@pytest.mark.parametrize(
    ("cell", "words"),
    [("x", "not a number: 'x'"), ("", "missing value"), ("inf", "value is not finite (inf)"), ("1e200", "value 1e+200 is out of range")],
)
def test_a_bad_csv_cell_in_any_block_is_named_by_its_line(tmp_path, monkeypatch, row, cell, words):
    data = frame().astype({"b": object})
    data.loc[row, "b"] = cell
    path = write_log(tmp_path, "csv", data)
    blocks_of(monkeypatch, 7, 61)
    with pytest.raises(InputError) as caught:
        list(open_log(path, NAMES))
    assert caught.value.where == f"line {row + 2}, column b" and words in caught.value.message


@pytest.mark.parametrize("line", range(3, ROWS + 2, 2))
@pytest.mark.parametrize("csv_bytes", [1, 61, 200])
def test_a_csv_line_with_too_many_fields_is_named_as_in_the_whole_file(tmp_path, monkeypatch, line, csv_bytes):
    # wherever the line falls in its block (first of a block too); the whole file's message comes from pandas
    lines = frame().to_csv(index=False).splitlines()
    lines[line - 1] += ",9"
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as whole:
        read_columns(path, NAMES)
    blocks_of(monkeypatch, 7, csv_bytes)
    with pytest.raises(InputError) as blocked:
        list(open_log(path, NAMES))
    assert f"Expected 3 fields in line {line}, saw 4" in whole.value.message and blocked.value.message == whole.value.message


@pytest.mark.parametrize("row", [0, 17, ROWS - 1])
def test_a_null_in_any_parquet_block_is_named_by_its_row(tmp_path, monkeypatch, row):
    values = frame()["b"].tolist()
    values[row] = None
    path = tmp_path / "log.parquet"
    pq.write_table(pa.table({"t": frame()["t"], "a": frame()["a"], "b": pa.array(values, pa.float64())}), path, row_group_size=16)
    blocks_of(monkeypatch, 7, 61)
    with pytest.raises(InputError) as caught:
        list(open_log(path, NAMES))
    assert caught.value.where == f"row {row + 1}, column b" and "not finite" in caught.value.message


def test_header_problems_are_found_before_the_first_block(tmp_path):
    path = write_log(tmp_path, "csv")
    with pytest.raises(InputError, match="column not found"):
        open_log(path, ["t", "zz"])  # no block asked for yet
    with pytest.raises(InputError, match="no data rows"):
        list(open_log(write_log(tmp_path, "parquet", frame().iloc[:0]), NAMES))


@pytest.mark.parametrize(("times", "start", "previous", "where"), [([0.3, 0.4], 10, 0.3, "line 12"), ([0.5, 0.5], 10, 0.4, "line 13"), ([0.5, 0.6], 0, None, None)])
def test_time_is_checked_across_the_block_boundary(tmp_path, times, start, previous, where):
    path = tmp_path / "l.csv"
    if where is None:
        check_increasing(path, "t", np.array(times), start, previous)
        return
    with pytest.raises(InputError, match="not strictly increasing") as caught:
        check_increasing(path, "t", np.array(times), start, previous)
    assert caught.value.where == f"{where}, column t"


def test_counts_are_named_by_their_row_in_the_log(tmp_path):
    with pytest.raises(InputError) as caught:
        check_integral(tmp_path / "e.parquet", "m1", np.array([1.0, 2.5]), start=40)
    assert caught.value.where == "row 42, column m1"
