"""Table III recomputed from a processed folder: block by block, or from whole columns.

The report shows Table III as check.json states it (the check stage sums the
window block by block). These two functions recompute it from the tables
themselves over check.json's window, so a long log's streamed means can be
compared with the means of the whole columns in memory (the benchmark does
at 100 M samples): :func:`streamed_means_table` reads blocks of
``block_rows`` rows (with the check stage's block size its sums are the
check stage's, bit for bit), :func:`whole_column_means_table` reads every
column whole. They differ only by the order of the sums: relative
:data:`MEANS_REL` at most (:func:`means_differences`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from plpipe.core.check import IntervalSums, check_window
from plpipe.io.columns import CHUNK_ROWS
from plpipe.io.parquet import read_table_columns
from plpipe.report.export import read_check
from plpipe.report.load import ProcessedFiles, TableSource, column_files, logged_samples
from plpipe.report.style import MLE
from plpipe.report.tables import Table, field, means_table

MEANS_REL = 1e-12  # relative difference allowed between means summed in another order [1]
WHEN = (("before", ""), ("after", "_corr"))  # column suffix of y before and after bias removal (Eq. 35)


def _estimates(check: Mapping[str, Any]) -> tuple[str, ...]:
    names = [name for name in field(check, "systems", "check") if name != MLE]
    return (*names, MLE)


def _window(check: Mapping[str, Any]) -> tuple[float, float]:
    """check.json's window: its first and last sample, so the same samples are selected again [s]."""
    first, last = field(check, "window_s", "check")
    return float(first), float(last)


def _columns(estimates: Sequence[str]) -> list[str]:
    return ["t", "yr_lo", "yr_hi"] + [f"{name}_y{suffix}" for _, suffix in WHEN for name in estimates]


def _table(check: Mapping[str, Any], limits: tuple[float, float], sums: Mapping[str, Mapping[str, IntervalSums]]) -> Table:
    """Table III of the sums (the true range ``limits`` [m])."""
    systems = {}
    for name in sums["before"]:
        entry = {}
        for when, _ in WHEN:
            statistics = sums[when][name].statistics(limits)
            entry.update({f"mean_y_{when}_m": statistics.mean_y_m, f"inside_{when}": statistics.inside})
        systems[name] = entry
    return means_table([{"experiment": check["experiment"], "true_range_m": list(limits), "systems": systems}])


def streamed_means_table(files: ProcessedFiles, block_rows: int = CHUNK_ROWS) -> Table:
    """Table III of a processed folder over check.json's window, reading blocks of ``block_rows`` rows.

    Returns
    -------
    Table
        :func:`plpipe.report.tables.means_table` of the recomputed means
        (before and after bias removal, inside flags, true range).
    """
    check = read_check(files.check)
    estimates = _estimates(check)
    source = TableSource(column_files(files, estimates[:-1], ()), logged_samples(files), None, block_rows)
    window = _window(check)
    samples, sum_lo, sum_hi = 0, 0.0, 0.0
    sums = {when: {name: IntervalSums() for name in estimates} for when, _ in WHEN}
    for block in source.blocks(_columns(estimates)):
        mask = check_window(block["t"], block["yr_lo"], block["yr_hi"], *window)
        selected = slice(None) if mask.all() else mask  # as the check stage: a view when every sample counts
        lo, hi = block["yr_lo"][selected], block["yr_hi"][selected]
        samples, sum_lo, sum_hi = samples + lo.size, sum_lo + float(lo.sum()), sum_hi + float(hi.sum())
        for when, suffix in WHEN:
            for name in estimates:
                sums[when][name] = sums[when][name].add(block[f"{name}_y{suffix}"][selected], lo, hi)
    return _table(check, (sum_lo / samples, sum_hi / samples), sums)


def whole_column_means_table(files: ProcessedFiles) -> Table:
    """Table III of a processed folder over check.json's window, from whole columns in memory (the reference).

    The laser interval is held whole, each y column whole in turn: at most
    four whole float64 columns at once (3.2 GB at 100 M samples).
    """
    check = read_check(files.check)
    estimates = _estimates(check)
    located = column_files(files, estimates[:-1], ())
    rows = logged_samples(files)

    def whole(name: str) -> np.ndarray:
        path, column = located[name]
        return read_table_columns(path, [column], rows)[column]

    t = whole("t")
    lo, hi = whole("yr_lo"), whole("yr_hi")
    mask = check_window(t, lo, hi, *_window(check))
    del t
    lo, hi = lo[mask], hi[mask]
    sums = {when: {name: IntervalSums().add(whole(f"{name}_y{suffix}")[mask], lo, hi) for name in estimates}
            for when, suffix in WHEN}
    return _table(check, (float(np.mean(lo)), float(np.mean(hi))), sums)


def means_differences(a: Table, b: Table, rel: float = MEANS_REL) -> list[str]:
    """Where two Table IIIs disagree: a number beyond ``rel`` relative, or any other cell; empty if they agree."""
    if a.columns != b.columns or len(a.rows) != len(b.rows):
        return [f"tables of different shape: {a.columns} x {len(a.rows)} and {b.columns} x {len(b.rows)}"]
    return [f"{row_a[1]} {column}: {x!r} != {y!r}" for row_a, row_b in zip(a.rows, b.rows)
            for column, x, y in zip(a.columns, row_a, row_b) if not _same(x, y, rel)]


def _same(x: Any, y: Any, rel: float) -> bool:
    if isinstance(x, float) and isinstance(y, float):
        return math.isclose(x, y, rel_tol=rel, abs_tol=0.0)
    return x == y

