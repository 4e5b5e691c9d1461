"""``python -m benchmarks`` (``make bench``): the benchmark suite of issues 7, 13 and 16.

Examples::

    python -m benchmarks                                  # everything (about half an hour, 10M samples included)
    python -m benchmarks --sizes 10k,100k,1M --skip-batch
    python -m benchmarks --sizes 100M --formats parquet --skip-batch   # opt-in: 40 GB of free disk, about an hour
    python -m benchmarks --quick                          # 10k and 100k, batch of 10, short RLS subsample
"""

from __future__ import annotations

import argparse

from benchmarks.data import parse_size
from benchmarks.suite import (
    BATCH_EXPERIMENTS,
    DEFAULT_SIZES,
    FORMATS,
    QUICK_BATCH_EXPERIMENTS,
    QUICK_RLS_SAMPLES,
    QUICK_SIZES,
    REPEATS,
    RLS_SAMPLES,
    SuiteOptions,
    run_suite,
)


def _list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def options_from(argv: list[str] | None = None) -> SuiteOptions:
    """Parse the command line into SuiteOptions."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=lambda text: tuple(parse_size(s) for s in _list(text)), default=None, help="comma-separated sample counts, e.g. 10k,100k,1M,10M (default: these four); 100M (Parquet only) is opt-in")
    parser.add_argument("--formats", type=lambda text: tuple(_list(text)), default=FORMATS, help="csv,parquet (default: both)")
    parser.add_argument("--skip-batch", action="store_true", help="do not run the batch of experiments")
    parser.add_argument("--skip-dask", action="store_true", help="do not run the batch through a local Dask cluster")
    parser.add_argument("--skip-stages", action="store_true", help="only plpipe run end to end, not every stage alone")
    parser.add_argument("--skip-rls-core", action="store_true", help="do not run benchmarks/bench_rls.py")
    parser.add_argument("--skip-startup", action="store_true", help="do not measure the start-up of plpipe run")
    parser.add_argument("--skip-floor", action="store_true", help="do not run the floor probe (memory bandwidth, one core's flop rate)")
    parser.add_argument("--rls-samples", type=parse_size, default=None, help=f"samples of the baseline's filterpy loop on long logs (default {RLS_SAMPLES})")
    parser.add_argument("--repeats", type=int, default=None, help=f"measurements per size up to 1M, the fastest kept (default {REPEATS}, 1 with --quick)")
    parser.add_argument("--quick", action="store_true", help=f"sizes 10k,100k unless --sizes, batch of {QUICK_BATCH_EXPERIMENTS}, filterpy loop on {QUICK_RLS_SAMPLES} samples")
    args = parser.parse_args(argv)
    unknown = set(args.formats) - set(FORMATS)
    if unknown:
        parser.error(f"unknown format {sorted(unknown)[0]!r} (use csv, parquet)")
    sizes = args.sizes or (QUICK_SIZES if args.quick else DEFAULT_SIZES)
    batch = 0 if args.skip_batch else (QUICK_BATCH_EXPERIMENTS if args.quick else BATCH_EXPERIMENTS)
    rls = args.rls_samples or (QUICK_RLS_SAMPLES if args.quick else RLS_SAMPLES)
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else REPEATS)
    if repeats < 1:
        parser.error("--repeats must be at least 1")
    return SuiteOptions(
        sizes=sizes, formats=args.formats, rls_samples=rls, batch_experiments=batch, dask_batch=not args.skip_dask, stages=not args.skip_stages,
        rls_core=not args.skip_rls_core, repeats=repeats, startup=not args.skip_startup, floor=not args.skip_floor,
    )


def main(argv: list[str] | None = None) -> None:
    """Run the suite with the command-line options."""
    run_suite(options_from(argv))


if __name__ == "__main__":
    main()
