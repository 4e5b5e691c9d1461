"""The floor the machine allows each stage (issue 16): a probe of one core, and per-stage bytes and flops.

The probe (``python -m benchmarks.floor`` prints it as one JSON line; the
suite runs it with the BLAS limited to one thread, THREAD_ENV) measures,
best of ``repeats``:

- **memory bandwidth**: ``numpy.copyto`` of a large float64 array (bytes read
  plus written per second) and ``numpy.sum`` of it (bytes read per second),
  arrays much larger than the caches. The floor uses the larger: the rate at
  which one core streams memory.
- **one core's flop rate**: a single-threaded float64 matmul, 2 n^3 flops:
  the vector units kept full (fused multiply-adds), the most a core does.
- **a dependent multiply-add chain**: ``scipy.signal.lfilter`` of order one,
  ``y[i] = x[i] + c y[i-1]``, each step waiting for the one before (no
  vectorisation, no overlap): the rate of a latency-bound recursion such as
  the RLS's per-sample update, far below the matmul's. It is reported beside
  the floor, not used in it.
- **the Parquet codec**: writing a float64 table (a smooth signal with noise
  in its last digits, like a processed column) with the stages' own options
  (``plpipe.io.parquet.WRITE_OPTIONS``: byte-stream split, compressed) to memory,
  and reading it back, in decoded bytes per second. Not part of the floor
  either (encoding is neither a flop nor a plain memory stream): it says how
  much of a stage's time its Parquet files cost at the least.

Per stage (:func:`stage_io`, read from the files of a run): the bytes of the
files it reads and writes (``inputs(ctx)`` and ``outputs(ctx)`` of the stage
module) and their decoded size (for Parquet, rows x the width of every
column; other files count their size). Whole input files are counted, so the
check and the report, which read a subset of the columns, are charged a
little more than they read. The floor of a stage is
``max(bytes moved / bandwidth, flops / flop rate)`` with bytes moved = file
and decoded bytes read + decoded and file bytes written (each crosses memory
at least once), and flops = FLOPS_PER_SAMPLE x samples. Beside it, the least time of the
stage's Parquet encoding and decoding: decoded bytes read / the codec's read
rate + decoded bytes written / its write rate.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

BANDWIDTH_BYTES = 256 * 2**20  # [B] of the probe's array: far larger than the caches
MATMUL_N = 1024  # matmul of n x n: 2 n^3 = 2.1e9 flops
CHAIN_STEPS = 2_000_000  # dependent multiply-add steps
REPEATS = 5
CODEC_ROWS = 1_000_000  # rows of the probe's Parquet table
CODEC_COLUMNS = 4
CHAIN_FACTOR = 0.5  # c of y[i] = x[i] + c y[i-1]: keeps the chain bounded
THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}  # one core's matmul
TRIG_FLOPS = 20  # a vectorised sin or cos (libm's polynomial), counted as flops
FLOPS_PER_SAMPLE = {  # [flop] per sample of the paper's set-up: three chains of three joints, two lasers
    # counts -> angles (9 x 2), unwrap of 6 PL counters (6 x 3), PL interpolation onto the timeline (3 + 6 x 3),
    # laser readings to the interval with interpolation (about 15)
    "ingest": 72,
    # per chain: cumulative angles (2), 3 sin + 3 cos (6 x TRIG_FLOPS), x and y (12), Jacobian (12),
    # Sigma_i = r^2 J J^T (18): 164; three chains
    "positions": 3 * (2 + 6 * TRIG_FLOPS + 12 + 12 + 18),
    # per chain: inverse of Sigma_i and the weighting (10), information sums (3), information x position (6): 19;
    # then the summed information's inverse (7) and the product (6) (Eq. 11-12)
    "fuse": 3 * 19 + 13,
    # the RLS recursion, about 600 for nine unknowns (issue 16), regressors of Eq. 32 (20), corrected angles (9),
    # the corrected positions and Sigma_i of three chains (3 x 164) and their MLE (70) (Eq. 33-35)
    "bias": 600 + 20 + 9 + 3 * (2 + 6 * TRIG_FLOPS + 12 + 12 + 18) + 70,
    # per estimate (3 chains, MLE) before and after: distance to the interval, sums (7); laser and pose sums (5);
    # 3 chain pairs before and after: difference, summed Sigma, Mahalanobis distance (17)
    "check": 8 * 7 + 5 + 6 * 17,
    # min/max envelopes of about 20 drawn curves (2 each) and the errors against the truth (20); drawing is per figure
    "report": 20 * 2 + 20,
}


def _best(call: Callable[[], Any], repeats: int) -> float:
    """Shortest wall time of ``repeats`` calls [s]."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return min(times)


def _codec(rows: int, repeats: int) -> tuple[float, float]:
    """Decoded bytes per second [B/s] of writing and of reading a Parquet table as the stages write theirs."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from plpipe.io.parquet import WRITE_OPTIONS

    rng = np.random.default_rng(1)
    signal = np.sin(np.linspace(0.0, 200.0, rows)) * 0.05 + rng.normal(0.0, 1e-7, rows)  # [m] smooth, noisy last digits
    table = pa.table({f"c{i}": signal + i for i in range(CODEC_COLUMNS)})

    def write() -> pa.Buffer:
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink, **WRITE_OPTIONS)
        return sink.getvalue()

    encoded = write()
    write_s = _best(write, repeats)
    read_s = _best(lambda: pq.read_table(pa.BufferReader(encoded), use_threads=False), repeats)  # one core
    return table.nbytes / write_s, table.nbytes / read_s


def probe(
    bandwidth_bytes: int = BANDWIDTH_BYTES, matmul_n: int = MATMUL_N, chain_steps: int = CHAIN_STEPS, repeats: int = REPEATS, codec_rows: int = CODEC_ROWS
) -> dict[str, float]:
    """Memory bandwidth, one core's flop rate, a dependent chain's rate and the Parquet codec's, best of ``repeats`` (module docstring).

    Returns
    -------
    dict
        ``copy_bytes_per_s``, ``sum_bytes_per_s``, ``bandwidth_bytes_per_s``
        (the larger) [B/s]; ``matmul_flops_per_s`` [flop/s];
        ``chain_flops_per_s`` [flop/s] and ``chain_step_s`` [s per dependent
        step]; ``parquet_write_bytes_per_s``, ``parquet_read_bytes_per_s``
        [decoded B/s]; the sizes used.
    """
    from scipy.signal import lfilter

    source = np.ones(bandwidth_bytes // 8)
    target = np.empty_like(source)
    copy_s = _best(lambda: np.copyto(target, source), repeats)
    sum_s = _best(lambda: source.sum(), repeats)
    del source, target
    rng = np.random.default_rng(0)
    a, b = rng.random((matmul_n, matmul_n)), rng.random((matmul_n, matmul_n))
    matmul_s = _best(lambda: a @ b, repeats)
    x = rng.random(chain_steps)
    chain_s = _best(lambda: lfilter([1.0], [1.0, -CHAIN_FACTOR], x), repeats)
    copy, total = 2 * bandwidth_bytes / copy_s, bandwidth_bytes / sum_s
    parquet_write, parquet_read = _codec(codec_rows, repeats)
    return {
        "copy_bytes_per_s": copy,
        "sum_bytes_per_s": total,
        "bandwidth_bytes_per_s": max(copy, total),
        "matmul_flops_per_s": 2.0 * matmul_n**3 / matmul_s,
        "chain_flops_per_s": 2.0 * chain_steps / chain_s,
        "chain_step_s": chain_s / chain_steps,
        "parquet_write_bytes_per_s": parquet_write,
        "parquet_read_bytes_per_s": parquet_read,
        "bandwidth_bytes": bandwidth_bytes,
        "matmul_n": matmul_n,
        "chain_steps": chain_steps,
        "codec_rows": codec_rows,
        "repeats": repeats,
    }


def decoded_bytes(path: Path) -> int:
    """Bytes of a file's values in memory: Parquet rows x column widths; any other file its size."""
    if path.suffix != ".parquet":
        return path.stat().st_size
    import pyarrow.parquet as pq

    handle = pq.ParquetFile(path)
    width = sum(field.type.bit_width // 8 for field in handle.schema_arrow)
    return handle.metadata.num_rows * width


def _sizes(paths: list[Path]) -> tuple[int, int]:
    present = [p for p in paths if p.is_file()]
    return sum(p.stat().st_size for p in present), sum(decoded_bytes(p) for p in present)


def stage_io(experiment: Path, processed_root: Path, reports_root: Path) -> dict[str, dict[str, int]]:
    """File and decoded bytes each stage reads and writes, from the outputs of a run (module docstring)."""
    from plpipe.io.config import load_config
    from plpipe.io.experiment import RunOptions, StageContext
    from plpipe.runner.pipeline import STAGES

    ctx = StageContext(load_config(experiment), RunOptions(processed_root=processed_root, reports_root=reports_root))
    result = {}
    for stage in STAGES:
        read_file, read_decoded = _sizes(stage.inputs(ctx))
        written_file, written_decoded = _sizes(stage.outputs(ctx))
        result[stage.NAME] = {"read_file_bytes": read_file, "read_decoded_bytes": read_decoded, "written_file_bytes": written_file, "written_decoded_bytes": written_decoded}
    return result


def moved_bytes(io: dict[str, int]) -> int:
    """Bytes a stage moves through memory at least: its files and their decoded values, read and written."""
    return io["read_file_bytes"] + io["read_decoded_bytes"] + io["written_decoded_bytes"] + io["written_file_bytes"]


def floor_rows(samples: int, io: dict[str, dict[str, int]], seconds: dict[str, float], machine: dict[str, float]) -> list[dict[str, Any]]:
    """Per stage: bytes, flops, measured time, the floor and measured / floor.

    Parameters
    ----------
    samples : int
        Samples of the run.
    io : dict
        :func:`stage_io` of the run.
    seconds : dict
        Measured time of each stage [s].
    machine : dict
        :func:`probe`'s result.

    Returns
    -------
    list of dict
        One per stage of ``io`` that has a time, in order.
    """
    rows = []
    for stage, counts in io.items():
        if stage not in seconds:
            continue
        flops = FLOPS_PER_SAMPLE[stage] * samples
        memory_s = moved_bytes(counts) / machine["bandwidth_bytes_per_s"]
        compute_s = flops / machine["matmul_flops_per_s"]
        floor_s = max(memory_s, compute_s)
        codec_s = counts["read_decoded_bytes"] / machine["parquet_read_bytes_per_s"] + counts["written_decoded_bytes"] / machine["parquet_write_bytes_per_s"]
        rows.append({
            "stage": stage, "samples": samples, **counts, "moved_bytes": moved_bytes(counts),
            "flops_per_sample": FLOPS_PER_SAMPLE[stage], "flops": flops, "measured_s": seconds[stage],
            "memory_floor_s": memory_s, "flop_floor_s": compute_s, "floor_s": floor_s, "ratio": seconds[stage] / floor_s,
            "codec_s": codec_s,
        })
    return rows


FLOOR_COLUMNS = (
    "stage", "read [MB] file / decoded", "written [MB] file / decoded", "flops/sample", "Gflop", "measured [s]",
    "floor [s] memory / flops", "measured / floor", "Parquet codec [s]",
)


def floor_table_rows(rows: list[dict[str, Any]]) -> list[tuple[str, ...]]:
    """The rows of :func:`floor_rows` as table cells."""
    mb = lambda value: f"{value / 1e6:.0f}"  # noqa: E731
    return [
        (r["stage"], f"{mb(r['read_file_bytes'])} / {mb(r['read_decoded_bytes'])}", f"{mb(r['written_file_bytes'])} / {mb(r['written_decoded_bytes'])}",
         str(r["flops_per_sample"]), f"{r['flops'] / 1e9:.2f}", f"{r['measured_s']:.2f}", f"{r['memory_floor_s']:.3f} / {r['flop_floor_s']:.3f}",
         f"{r['ratio']:.1f}x", f"{r['codec_s']:.2f}")
        for r in rows
    ]


def probe_line(machine: dict[str, float]) -> str:
    """One line: what the probe measured."""
    return (f"floor probe (one core): memory {machine['copy_bytes_per_s'] / 1e9:.1f} GB/s copy (read + write), "
            f"{machine['sum_bytes_per_s'] / 1e9:.1f} GB/s sum; matmul {machine['matmul_flops_per_s'] / 1e9:.1f} Gflop/s; "
            f"dependent multiply-add chain {machine['chain_step_s'] * 1e9:.2f} ns/step ({machine['chain_flops_per_s'] / 1e9:.2f} Gflop/s); "
            f"Parquet (the stages' options) write {machine['parquet_write_bytes_per_s'] / 1e9:.2f} GB/s, read {machine['parquet_read_bytes_per_s'] / 1e9:.2f} GB/s decoded")


def main(argv: list[str] | None = None) -> None:
    """Command line: run the probe, print one JSON line."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmarks.floor", description=__doc__.splitlines()[0])
    parser.add_argument("--bandwidth-mb", type=int, default=BANDWIDTH_BYTES // 2**20, help="size of the copied array [MiB]")
    parser.add_argument("--matmul-n", type=int, default=MATMUL_N)
    parser.add_argument("--chain-steps", type=int, default=CHAIN_STEPS)
    parser.add_argument("--codec-rows", type=int, default=CODEC_ROWS)
    parser.add_argument("--repeats", type=int, default=REPEATS)
    args = parser.parse_args(argv)
    print(json.dumps(probe(args.bandwidth_mb * 2**20, args.matmul_n, args.chain_steps, args.repeats, args.codec_rows)))


if __name__ == "__main__":
    main()
