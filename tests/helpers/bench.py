"""Tiny simulated experiments for the benchmark suite's tests (Parquet logs, the paper's three chains)."""

from __future__ import annotations

from pathlib import Path

from plpipe.io.experiment import RunOptions
from plpipe.runner.pipeline import run_experiment
from plpipe.simulate.writer import simulate_experiment

from benchmarks import data

TINY_DURATION_S = 2.0  # [s] at 1 kHz: 2000 reference samples


def tiny_parquet_experiment(root: Path, name: str = "tiny", seed: int = 5, duration_s: float = TINY_DURATION_S) -> Path:
    """A simulated experiment ``root/<name>`` with Parquet logs (its CSV original beside it)."""
    csv_folder = simulate_experiment(root / f"{name}-csv", seed=seed, duration_s=duration_s, rate_hz=data.RATE_HZ)
    return data.parquet_experiment(csv_folder, root / name)


def processed_run(folder: Path, work: Path, until: str | None = None) -> tuple[Path, Path]:
    """Run plpipe on ``folder`` with outputs under ``work``; return its processed and report folders."""
    options = RunOptions(processed_root=work / "processed", reports_root=work / "reports")
    run_experiment(folder, options, until=until)
    return work / "processed" / folder.name, work / "reports" / folder.name
