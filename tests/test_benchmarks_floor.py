"""The floor probe and each stage's floor (benchmarks.floor)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from plpipe.runner.pipeline import STAGES

from benchmarks import floor
from benchmarks.measure import python_command, run_measured
from tests.helpers.bench import processed_run, tiny_parquet_experiment

SMALL = {"bandwidth_bytes": 16 * 2**20, "matmul_n": 192, "chain_steps": 200_000, "repeats": 2, "codec_rows": 50_000}


def test_probe_gives_positive_sane_rates():
    result = floor.probe(**SMALL)
    assert 1e8 < result["copy_bytes_per_s"] < 1e12 and 1e8 < result["sum_bytes_per_s"] < 1e12  # [B/s]
    assert result["bandwidth_bytes_per_s"] == max(result["copy_bytes_per_s"], result["sum_bytes_per_s"])
    assert 1e8 < result["matmul_flops_per_s"] < 1e13  # [flop/s] a core: 0.1 to 10000 Gflop/s
    assert 1e-10 < result["chain_step_s"] < 1e-5  # [s] a dependent step: 0.1 ns to 10 us
    assert result["chain_flops_per_s"] == pytest.approx(2.0 / result["chain_step_s"])
    assert result["chain_flops_per_s"] < result["matmul_flops_per_s"]  # a latency-bound chain is far slower
    assert 1e6 < result["parquet_write_bytes_per_s"] < result["bandwidth_bytes_per_s"]  # encoding is slower than copying
    assert 1e6 < result["parquet_read_bytes_per_s"] < 1e12


def test_probe_command_prints_one_json_line_with_one_blas_thread():
    arguments = ["--bandwidth-mb", "16", "--matmul-n", "128", "--chain-steps", "100000", "--codec-rows", "20000", "--repeats", "1"]
    measured = run_measured(python_command("-m", "benchmarks.floor", *arguments), extra_env=floor.THREAD_ENV)
    result = measured.json_line()
    assert result["matmul_n"] == 128 and result["bandwidth_bytes"] == 16 * 2**20 and result["repeats"] == 1
    assert result["codec_rows"] == 20000
    assert all(result[key] > 0 for key in ("bandwidth_bytes_per_s", "matmul_flops_per_s", "chain_flops_per_s", "parquet_write_bytes_per_s"))


def test_every_stage_has_a_flop_count():
    assert set(floor.FLOPS_PER_SAMPLE) == {stage.NAME for stage in STAGES}
    assert floor.FLOPS_PER_SAMPLE["bias"] > 600  # the RLS alone is about 600 for nine unknowns (issue 16)
    assert floor.FLOPS_PER_SAMPLE["positions"] == 3 * 164


def test_decoded_bytes_are_rows_times_column_widths(tmp_path):
    path = tmp_path / "t.parquet"
    table = pa.table({"a": np.arange(1000, dtype=np.int64), "b": np.ones(1000), "c": np.ones(1000, dtype=np.float32)})
    pq.write_table(table, path, compression="zstd")
    assert floor.decoded_bytes(path) == 1000 * (8 + 8 + 4)
    (tmp_path / "x.json").write_text("{}\n")
    assert floor.decoded_bytes(tmp_path / "x.json") == 3


def test_stage_io_counts_each_stage_files(tmp_path):
    folder = tiny_parquet_experiment(tmp_path)
    processed, report = processed_run(folder, tmp_path / "work", until="check")
    io = floor.stage_io(folder, tmp_path / "work" / "processed", tmp_path / "work" / "reports")
    raw = sum((folder / name).stat().st_size for name in ("encoders.parquet", "pl.parquet", "laser.parquet"))
    assert io["ingest"]["read_file_bytes"] == raw
    assert io["ingest"]["written_file_bytes"] == io["positions"]["read_file_bytes"] == (processed / "ingest.parquet").stat().st_size
    rows = pq.ParquetFile(processed / "ingest.parquet")
    assert io["positions"]["read_decoded_bytes"] == rows.metadata.num_rows * 8 * len(rows.schema_arrow)
    assert io["check"]["written_file_bytes"] == io["check"]["written_decoded_bytes"] == (processed / "check.json").stat().st_size
    assert io["report"]["written_file_bytes"] == 0  # not run: nothing there yet


MACHINE = {"bandwidth_bytes_per_s": 1e10, "matmul_flops_per_s": 2e10, "parquet_read_bytes_per_s": 1e9, "parquet_write_bytes_per_s": 5e8}


@pytest.mark.parametrize(
    ("moved", "stage", "seconds", "floor_s", "bound"),
    [
        (4e9, "fuse", 1.2, 0.4, "memory"),  # 4e9 B / 1e10 B/s = 0.4 s > 70e6 flop / 2e10
        (1e6, "bias", 0.5, 1191 * 1e6 / 2e10, "flops"),
    ],
)
def test_floor_is_the_larger_of_memory_and_flops(moved, stage, seconds, floor_s, bound):
    io = {stage: {"read_file_bytes": moved / 4, "read_decoded_bytes": moved / 4, "written_file_bytes": moved / 4, "written_decoded_bytes": moved / 4}}
    (row,) = floor.floor_rows(1_000_000, io, {stage: seconds, "other": 1.0}, MACHINE)
    assert row["moved_bytes"] == moved and row["flops"] == floor.FLOPS_PER_SAMPLE[stage] * 1_000_000
    assert row["floor_s"] == pytest.approx(floor_s) and row["ratio"] == pytest.approx(seconds / floor_s)
    assert (row["memory_floor_s"] > row["flop_floor_s"]) is (bound == "memory")
    assert row["codec_s"] == pytest.approx(moved / 4 / 1e9 + moved / 4 / 5e8)  # decoded bytes read, then written
    (cells,) = floor.floor_table_rows([row])
    assert cells[0] == stage and cells[-2] == f"{seconds / floor_s:.1f}x" and len(cells) == len(floor.FLOOR_COLUMNS)


def test_a_stage_without_a_time_has_no_row():
    io = {"ingest": dict.fromkeys(("read_file_bytes", "read_decoded_bytes", "written_file_bytes", "written_decoded_bytes"), 1)}
    assert floor.floor_rows(10, io, {}, MACHINE) == []
