"""Table III recomputed from the tables, block by block and whole: equal to check.json and to each other."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from plpipe.report.means import MEANS_REL, means_differences, streamed_means_table, whole_column_means_table
from plpipe.report.tables import means_table
from plpipe.stages.report import processed_files


def test_streamed_means_with_the_check_blocks_are_check_json_to_the_bit(demo_processed):
    files = processed_files(demo_processed)
    check = json.loads(files.check.read_text())
    assert streamed_means_table(files) == means_table([check])


@pytest.mark.parametrize("rows", [1, 333, 4999, 100_000])
def test_streamed_and_whole_column_means_agree_within_the_stated_tolerance(demo_processed, rows):
    files = processed_files(demo_processed)
    streamed, whole = streamed_means_table(files, block_rows=rows), whole_column_means_table(files)
    assert means_differences(streamed, whole) == []
    assert means_differences(streamed, means_table([json.loads(files.check.read_text())])) == []


def test_a_changed_mean_is_found(demo_processed, tmp_path):
    """The comparison can fail: one y sample moved by a micrometre shifts one mean by 2e-10 m."""
    folder = tmp_path / demo_processed.name
    shutil.copytree(demo_processed, folder)
    bias = folder / "bias.parquet"
    table = pq.read_table(bias)
    column = table.column("pl2_y_corr").to_numpy().copy()
    column[2500] += 1e-6
    pq.write_table(table.set_column(table.schema.get_field_index("pl2_y_corr"), "pl2_y_corr", pa.array(column)), bias)
    files = processed_files(folder)
    differences = means_differences(streamed_means_table(files), means_table([json.loads(files.check.read_text())]))
    assert differences == [differences[0]] and differences[0].startswith("pl2 mean_y_after_mm:")
    assert means_differences(streamed_means_table(files), whole_column_means_table(files)) == []


def test_differences_name_the_cell_and_respect_the_tolerance(demo_processed):
    table = whole_column_means_table(processed_files(demo_processed))
    row = list(table.rows[0])
    row[2] *= 1.0 + 0.5 * MEANS_REL  # within the tolerance
    close = type(table)(table.columns, (tuple(row), *table.rows[1:]))
    assert means_differences(table, close) == [] and means_differences(table, close, rel=0.0) != []
    row[6] = not row[6]  # an inside flag
    flipped = type(table)(table.columns, (tuple(row), *table.rows[1:]))
    assert means_differences(table, flipped) == [f"manipulator inside_before: {table.rows[0][6]!r} != {row[6]!r}"]
    assert means_differences(table, type(table)(table.columns, table.rows[1:]))[0].startswith("tables of different shape")
    assert np.isfinite(row[2])
