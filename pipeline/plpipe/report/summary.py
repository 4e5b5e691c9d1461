"""The verdict and short Table III summary that ``plpipe run`` and ``plpipe check`` print."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

MM_PER_M = 1000.0


def _cell(value_m: float, inside: bool) -> str:
    return f"{MM_PER_M * value_m:12.2f}{'  in' if inside else ' out'}"


def format_check_summary(check: Mapping[str, Any], report: Path | None = None) -> str:
    """Verdict line, its reasons, Table III rows (mm, two decimals, inside or out) and the report's path if given."""
    lo, hi = (MM_PER_M * v for v in check["true_range_m"])
    lines = [f"{check['experiment']}: {check['verdict'].upper()} (true range {lo:.2f} .. {hi:.2f} mm, {check['samples']} samples)"]
    lines += [f"  - {reason}" for reason in check["reasons"]]
    lines.append(f"  {'':<14}{'before [mm]':>12}{'':>4}{'after [mm]':>12}")
    for system, entry in check["systems"].items():
        before = _cell(entry["mean_y_before_m"], entry["inside_before"])
        after = _cell(entry["mean_y_after_m"], entry["inside_after"])
        lines.append(f"  {system:<14}{before}{after}")
    if report is not None:
        lines.append(f"  report: {report}")
    return "\n".join(lines)
