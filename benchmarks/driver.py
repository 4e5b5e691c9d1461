"""What the suite runs in a fresh process: one plpipe stage, or the baseline.

A fresh process per measurement makes each peak resident set its own.
Each command prints one JSON line (its timings and its peak RSS, VmHWM, see
:mod:`benchmarks.peak`)::

    python -m benchmarks.driver stage bias EXP PROCESSED_ROOT REPORTS_ROOT
    python -m benchmarks.driver baseline EXP PROCESSED_DIR [--rls-samples M]

The baseline command then compares its numbers with plpipe's outputs in
PROCESSED_DIR (after its peak RSS is taken, so the comparison does not
count).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from benchmarks.peak import peak_rss_mb


def run_stage(name: str, experiment: Path, processed_root: Path, reports_root: Path) -> dict:
    """Run one plpipe stage on its up-to-date inputs, as ``plpipe run --force`` would."""
    from plpipe.io.config import load_config
    from plpipe.io.experiment import RunOptions, StageContext
    from plpipe.runner.pipeline import STAGES

    stages = {stage.NAME: stage for stage in STAGES}
    ctx = StageContext(load_config(experiment), RunOptions(processed_root=processed_root, reports_root=reports_root, force=True))
    start = time.perf_counter()
    stages[name].run(ctx)
    return {"stage": name, "seconds": time.perf_counter() - start, "peak_rss_mb": peak_rss_mb()}


def run_baseline_checked(experiment: Path, processed: Path, rls_samples: int | None) -> dict:
    """Run the baseline, take its peak RSS, then compare its numbers with plpipe's."""
    from benchmarks.baseline import run_baseline
    from benchmarks.compare import agreement_summary, compare_with_plpipe

    run = run_baseline(experiment, rls_samples)
    peak = peak_rss_mb()
    return {
        "samples": run.samples,
        "seconds": run.seconds,
        "total_seconds": run.total_seconds,
        "rls_samples": run.rls_samples,
        "rls_note": run.rls_note,
        "peak_rss_mb": peak,
        "means": run.means,
        "agreement": agreement_summary(compare_with_plpipe(run, experiment, processed)),
    }


def main(argv: list[str] | None = None) -> None:
    """Parse the command line, run, print the JSON line."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.driver", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    stage = commands.add_parser("stage")
    stage.add_argument("name")
    stage.add_argument("experiment", type=Path)
    stage.add_argument("processed_root", type=Path)
    stage.add_argument("reports_root", type=Path)
    baseline = commands.add_parser("baseline")
    baseline.add_argument("experiment", type=Path)
    baseline.add_argument("processed", type=Path)
    baseline.add_argument("--rls-samples", type=int, default=None)
    args = parser.parse_args(argv)
    if args.command == "stage":
        result = run_stage(args.name, args.experiment, args.processed_root, args.reports_root)
    else:
        result = run_baseline_checked(args.experiment, args.processed, args.rls_samples)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
