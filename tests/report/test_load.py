"""Reading a processed folder block by block: the digest of the files is that of their whole columns."""

from __future__ import annotations

import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from plpipe.errors import InputError
from plpipe.io.parquet import read_table_columns, write_chunks
from plpipe.report.digest import TRUE_X, TRUE_Y, build_digest, digest_of_inputs, with_documents
from plpipe.report.inputs import ReportInputs
from plpipe.report.load import (
    Stopped,
    TableSource,
    column_files,
    inputs_from_processed,
    logged_samples,
    read_digest,
    read_tables,
    truth_file,
)
from plpipe.report.truth import truth_on_samples
from plpipe.stages.report import processed_files

from tests.helpers.report_fixtures import assert_same

DEMO_TRUTH = Path(__file__).resolve().parents[2] / "raw" / "demo-weaving" / "truth.parquet"


def whole_columns(folder: Path) -> ReportInputs:
    """The processed folder as whole columns in memory, with the documents the export reads."""
    files = processed_files(folder)
    digest = inputs_from_processed(files)
    tables = {}
    for key in ("ingest", "positions", "fused", "bias"):
        path = getattr(files, key)
        tables[key] = read_table_columns(path, pq.read_schema(path).names)
    truth = read_table_columns(DEMO_TRUTH, ["t", "x", "y"])
    return ReportInputs(**digest.documents(), **tables, truth=truth)


def test_the_digest_of_the_files_is_that_of_their_whole_columns(demo_processed):
    files = processed_files(demo_processed)
    inputs = whole_columns(demo_processed)
    samples = logged_samples(files)
    source = TableSource(column_files(files, inputs.systems, inputs.bias_columns()), samples,
                         truth_file(DEMO_TRUTH, samples), block_rows=777)
    assert source.truth.aligned
    streamed = build_digest(source, inputs, inputs.bias_columns(), truth=True)
    assert_same(streamed, digest_of_inputs(inputs, block_rows=samples))


def test_the_tables_read_before_the_documents_make_the_same_digest(demo_processed):
    """What the report stage reads while check.json is computed, joined with the documents afterwards."""
    files = processed_files(demo_processed)
    inputs = whole_columns(demo_processed)
    truth = truth_file(DEMO_TRUTH, logged_samples(files))
    tables = read_tables(files, inputs.systems, inputs.rls_diagnostics, inputs.bias_columns(), truth)
    assert_same(with_documents(inputs, tables), read_digest(files, inputs, inputs.bias_columns(), truth))
    other = read_tables(files, inputs.systems[:-1], inputs.rls_diagnostics, inputs.bias_columns(), truth)
    with pytest.raises(ValueError, match="other systems"):
        with_documents(inputs, other)


def test_a_source_told_to_stop_raises_at_its_next_block(tmp_path):
    columns = {"t": np.arange(10.0), "yr_lo": np.zeros(10), "yr_hi": np.ones(10)}
    path = tmp_path / "ingest.parquet"
    write_chunks(path, [columns], "ingest", {})
    stop = threading.Event()
    blocks = TableSource({"t": (path, "t")}, 10, block_rows=3, stop=stop).blocks(["t"])
    assert next(blocks)["t"].size == 3
    stop.set()
    with pytest.raises(Stopped):
        next(blocks)


@pytest.mark.parametrize(("step", "shift"), [(3, 1e-4), (1, 0.0), (1, 2e-3)])
def test_truth_on_other_times_is_interpolated(demo_processed, tmp_path, step, shift):
    """Another length (every third row, shifted); the same rows on the same times; the same length, shifted."""
    files = processed_files(demo_processed)
    inputs = whole_columns(demo_processed)
    t = inputs.positions["t"]
    truth = {"t": t[::step] + shift, "x": inputs.truth["x"][::step], "y": inputs.truth["y"][::step]}
    path = tmp_path / "truth.parquet"
    pq.write_table(pa.table(truth), path)
    x, y = truth_on_samples(t, truth["t"], truth["x"], truth["y"])
    found = truth_file(path, t.size)
    assert found.aligned == (step == 1)
    source = TableSource(column_files(files, inputs.systems, ()), t.size, replace(found, block_rows=333), block_rows=1000)
    blocks = list(source.blocks(["t", TRUE_X, TRUE_Y]))
    np.testing.assert_array_equal(np.concatenate([b[TRUE_X] for b in blocks]), x)
    np.testing.assert_array_equal(np.concatenate([b[TRUE_Y] for b in blocks]), y)
    assert truth_file(tmp_path / "none.parquet", t.size) is None


def test_blocks_of_another_size_than_the_row_groups_and_rows_named_as_asked(tmp_path):
    columns = {"t": np.arange(10.0), "yr_lo": np.arange(10.0) * 2, "yr_hi": np.arange(10.0) * 3}
    path = tmp_path / "ingest.parquet"
    write_chunks(path, [{k: v[a:a + 4] for k, v in columns.items()} for a in (0, 4, 8)], "ingest", {})  # groups 4, 4, 2
    source = TableSource({"low": (path, "yr_lo"), "t": (path, "t")}, 10, block_rows=3)
    blocks = list(source.blocks(["low", "t"]))
    assert [b["t"].size for b in blocks] == [3, 3, 3, 1] and all(list(b) == ["low", "t"] for b in blocks)
    np.testing.assert_array_equal(np.concatenate([b["low"] for b in blocks]), columns["yr_lo"])
    np.testing.assert_array_equal(source.rows(["low"], 3, 9)["low"], columns["yr_lo"][3:9])


def test_tables_of_different_length_are_refused(tmp_path):
    short, long = tmp_path / "short.parquet", tmp_path / "long.parquet"
    write_chunks(short, [{"t": np.arange(5.0)}], "ingest", {})
    write_chunks(long, [{"yr_lo": np.arange(6.0)}], "ingest", {})
    source = TableSource({"t": (short, "t"), "yr_lo": (long, "yr_lo")}, 6, block_rows=4)
    with pytest.raises(InputError, match="differ in length"):
        list(source.blocks(["t", "yr_lo"]))


def test_the_export_reads_the_folder_without_config(demo_processed):
    digest = inputs_from_processed(processed_files(demo_processed))
    assert digest.truth is None and digest.labels == {} and digest.systems == ("manipulator", "pl1", "pl2")
    assert {system: list(columns) for system, columns in digest.biases.items()} == {
        system: [f"{system}_bias{j}" for j in (1, 2, 3)] for system in ("manipulator", "pl1", "pl2")}
    assert digest.timeline.samples == 5000
    assert not digest.path.whole and digest.path.span_s == (9.002, 11.002)  # two periods of the 1 Hz weave


def test_truth_whose_times_do_not_increase_is_refused_naming_the_file(demo_processed, tmp_path):
    path = tmp_path / "truth.parquet"
    pq.write_table(pa.table({"t": [0.0, 2.0, 1.0], "x": [0.0, 0.0, 0.0], "y": [0.0, 0.0, 0.0]}), path)
    files = processed_files(demo_processed)
    source = TableSource(column_files(files, ("manipulator",), ()), logged_samples(files), truth_file(path, 5000))
    with pytest.raises(InputError, match="strictly increasing") as caught:
        next(source.blocks(["t", TRUE_X, TRUE_Y]))
    assert caught.value.file == str(path) and caught.value.where == "t"
