"""read_rows: a slice of rows from only the row groups that hold it."""

from __future__ import annotations

import numpy as np
import pytest
from plpipe.errors import InputError
from plpipe.io.parquet import read_rows, write_chunks

GROUPS = (4, 4, 2)  # rows per row group


@pytest.fixture
def table(tmp_path):
    values = {"t": np.arange(10.0), "yr_lo": np.arange(10.0) * 2}
    path = tmp_path / "ingest.parquet"
    ends = np.cumsum(GROUPS)
    write_chunks(path, [{k: v[e - g:e] for k, v in values.items()} for g, e in zip(GROUPS, ends)], "ingest", {})
    return path, values


@pytest.mark.parametrize(("start", "stop"), [(0, 1), (3, 5), (2, 10), (9, 10), (4, 8), (0, 10), (7, 9)])
def test_any_slice_within_or_across_row_groups(table, start, stop):
    path, values = table
    rows = read_rows(path, ["yr_lo", "t"], start, stop)
    np.testing.assert_array_equal(rows["yr_lo"], values["yr_lo"][start:stop])
    np.testing.assert_array_equal(rows["t"], values["t"][start:stop])


@pytest.mark.parametrize(("start", "stop"), [(5, 11), (-1, 2), (3, 3), (6, 4)])
def test_rows_outside_the_table_are_refused(table, start, stop):
    with pytest.raises(InputError, match="not all in the table"):
        read_rows(table[0], ["t"], start, stop)


def test_a_missing_column_or_file_is_named(table, tmp_path):
    with pytest.raises(InputError, match="column missing") as caught:
        read_rows(table[0], ["yr_hi"], 0, 1)
    assert caught.value.where == "yr_hi"
    with pytest.raises(InputError, match="cannot read processed table"):
        read_rows(tmp_path / "absent.parquet", ["t"], 0, 1)
