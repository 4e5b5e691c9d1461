"""Table III from whole columns, against the streamed one of a run (issue 16's check at long logs).

plpipe's check stage sums Table III block by block and its report exports
it (``reports/<experiment>/tables/table3_means.csv``). Here the same table is
computed the plain way, in a separate process: the needed columns of
ingest, positions, fused and bias.parquet are each read whole into numpy,
the samples of the check (a finite laser interval, t inside check.json's
``window_s``, bounds included) selected with one mask, and every mean taken
with ``numpy.mean``. Both streamed copies, check.json and the report's CSV,
must hold the same means (the true range and each estimate's mean y before
and after bias removal) within TOLERANCE_M, the same inside flags and the
same number of samples::

    python -m benchmarks.table3 PROCESSED_DIR REPORT_DIR    # prints one JSON line

Memory: one whole column at a time (8 bytes a sample, its Arrow copy while
it is converted and its masked copy) and the mask: about 2.5 GB at 100M
samples (0.5 GB measured at 10M). It is a check, not a measurement.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
from plpipe.io.arrow_numpy import column_values
from plpipe.report.layout import TABLES_DIR
from plpipe.stages import bias, check, fuse, ingest, positions

from benchmarks.targets import TABLE3_TOLERANCE_M

TOLERANCE_M = TABLE3_TOLERANCE_M  # [m]
MEANS_CSV = "table3_means.csv"
MM_PER_M = 1000.0
MLE = "mle"
MEANS = ("mean_y_before_m", "mean_y_after_m")
FLAGS = ("inside_before", "inside_after")


def _column(path: Path, name: str) -> np.ndarray:
    """One column of a processed table, whole, as float64."""
    return column_values(pq.read_table(path, columns=[name]).column(0))


def whole_column_table3(processed: Path, window_s: tuple[float, float], systems: list[str]) -> dict[str, Any]:
    """Table III of one experiment from its processed tables' whole columns.

    Parameters
    ----------
    processed : Path
        ``processed/<experiment>/``.
    window_s : (float, float)
        First and last time of the check's samples [s], both included.
    systems : list of str
        The chains' names and ``"mle"``.

    Returns
    -------
    dict
        ``samples``, ``true_range_m`` [m] and per system ``mean_y_before_m``,
        ``mean_y_after_m`` [m], ``inside_before``, ``inside_after``.
    """
    laser = processed / ingest.OUTPUT
    t = _column(laser, "t")
    mask = (t >= window_s[0]) & (t <= window_s[1])
    del t  # one whole column at a time
    for name in ("yr_lo", "yr_hi"):
        mask &= np.isfinite(_column(laser, name))
    true_range = tuple(float(np.mean(_column(laser, name)[mask])) for name in ("yr_lo", "yr_hi"))
    table: dict[str, Any] = {"samples": int(np.count_nonzero(mask)), "true_range_m": list(true_range), "systems": {}}
    for name in systems:
        before_file = processed / (fuse.OUTPUT if name == MLE else positions.OUTPUT)
        before = float(np.mean(_column(before_file, f"{name}_y")[mask]))
        after = float(np.mean(_column(processed / bias.OUTPUT, f"{name}_y_corr")[mask]))
        table["systems"][name] = {
            "mean_y_before_m": before,
            "mean_y_after_m": after,
            "inside_before": true_range[0] <= before <= true_range[1],
            "inside_after": true_range[0] <= after <= true_range[1],
        }
    return table


def _check_table(document: dict[str, Any]) -> dict[str, Any]:
    """Table III as check.json holds it."""
    systems = {name: {key: entry[key] for key in (*MEANS, *FLAGS)} for name, entry in document["systems"].items()}
    return {"samples": document["samples"], "true_range_m": list(document["true_range_m"]), "systems": systems}


def _csv_table(path: Path) -> dict[str, Any]:
    """Table III as the report exported it (lengths in mm, flags as true/false); no sample count."""
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        raise ValueError(f"{path}: no rows")
    metres = lambda row, key: float(row[key]) / MM_PER_M  # noqa: E731
    systems = {
        row["system"]: {
            "mean_y_before_m": metres(row, "mean_y_before_mm"),
            "mean_y_after_m": metres(row, "mean_y_after_mm"),
            "inside_before": row["inside_before"] == "true",
            "inside_after": row["inside_after"] == "true",
        }
        for row in rows
    }
    return {"samples": None, "true_range_m": [metres(rows[0], "true_lo_mm"), metres(rows[0], "true_hi_mm")], "systems": systems}


def compare(streamed: dict[str, Any], whole: dict[str, Any]) -> dict[str, Any]:
    """How one streamed Table III differs from the whole-column one.

    Returns
    -------
    dict
        ``max_abs_difference_m`` [m] over the true range and every mean,
        ``flags_equal``, ``same_systems``, ``same_samples`` (True when the
        streamed copy has no count) and ``ok`` (all of them, the difference
        within TOLERANCE_M).
    """
    same_systems = list(streamed["systems"]) == list(whole["systems"])
    differences = [abs(a - b) for a, b in zip(streamed["true_range_m"], whole["true_range_m"], strict=True)]
    flags_equal = same_systems
    for name, entry in whole["systems"].items():
        mine = streamed["systems"].get(name)
        if mine is None:
            continue
        differences += [abs(mine[key] - entry[key]) for key in MEANS]
        flags_equal &= all(mine[key] == entry[key] for key in FLAGS)
    largest = max(differences)
    same_samples = streamed["samples"] is None or streamed["samples"] == whole["samples"]
    ok = bool(largest <= TOLERANCE_M and flags_equal and same_systems and same_samples)
    return {"max_abs_difference_m": largest, "flags_equal": flags_equal, "same_systems": same_systems, "same_samples": same_samples, "ok": ok}


def check_table3(processed: Path, report: Path) -> dict[str, Any]:
    """Compare check.json's and the report's Table III with the whole-column one (see the module docstring).

    Parameters
    ----------
    processed : Path
        ``processed/<experiment>/`` of the run.
    report : Path
        ``reports/<experiment>/`` of the run.

    Returns
    -------
    dict
        ``ok``, ``max_abs_difference_m`` [m] and ``flags_equal`` over both
        copies, ``tolerance_m``, ``samples``, and each copy's comparison.
    """
    document = json.loads((processed / check.OUTPUT).read_text(encoding="utf-8"))
    whole = whole_column_table3(processed, tuple(document["window_s"]), list(document["systems"]))
    copies = {"check.json": compare(_check_table(document), whole), MEANS_CSV: compare(_csv_table(report / TABLES_DIR / MEANS_CSV), whole)}
    return {
        "ok": all(c["ok"] for c in copies.values()),
        "max_abs_difference_m": max(c["max_abs_difference_m"] for c in copies.values()),
        "flags_equal": all(c["flags_equal"] for c in copies.values()),
        "tolerance_m": TOLERANCE_M,
        "samples": whole["samples"],
        "copies": copies,
        "whole": whole,
    }


def main(argv: list[str] | None = None) -> None:
    """Command line: compare, print one JSON line."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.table3", description=__doc__.splitlines()[0])
    parser.add_argument("processed", type=Path, help="processed/<experiment>/ of the run")
    parser.add_argument("report", type=Path, help="reports/<experiment>/ of the run")
    args = parser.parse_args(argv)
    print(json.dumps(check_table3(args.processed, args.report)))


if __name__ == "__main__":
    main()
