"""Paper tables, one row per experiment and system (the MLE last).

``means_table`` is Table III (mean y before and after bias removal against
the laser's true range, Section IV-D); ``resolution_table`` is Table II
(end-effector resolution at the mean pose, Section III-C, Eq. 27-28). Both
read check dicts (``processed/<experiment>/check.json``) and give lengths in
[mm].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from plpipe.errors import InputError
from plpipe.report.numbers import MM_PER_M
from plpipe.report.style import MLE

MEANS_COLUMNS = (
    "experiment",
    "system",
    "mean_y_before_mm",
    "mean_y_after_mm",
    "true_lo_mm",
    "true_hi_mm",
    "inside_before",
    "inside_after",
)
RESOLUTION_COLUMNS = ("experiment", "system", "res_x_mm", "res_y_mm", "ratio_x", "ratio_y")
RESOLUTION_SCIENTIFIC = ("res_x_mm", "res_y_mm")  # Table II prints 6.01 x 10^-3


@dataclass(frozen=True)
class Table:
    """A small table of cells (text, bool, int or float; NaN where missing), row by row.

    Attributes
    ----------
    columns : tuple of str
        Column names, the header.
    rows : tuple of tuple
        One tuple of cells per row, in column order.
    """

    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]

    @classmethod
    def from_records(cls, columns: Sequence[str], records: Sequence[Mapping[str, Any]]) -> Table:
        """The table of dicts keyed by column name."""
        return cls(tuple(columns), tuple(tuple(record[name] for name in columns) for record in records))

    def records(self) -> list[dict[str, Any]]:
        """Every row as a dict keyed by column name."""
        return [dict(zip(self.columns, row)) for row in self.rows]

    def column(self, name: str) -> list[Any]:
        """The cells of one column, top to bottom."""
        index = self.columns.index(name)
        return [row[index] for row in self.rows]


def field(mapping: Any, key: str, where: str) -> Any:
    """``mapping[key]``, or an InputError naming the dotted path ``where.key``."""
    if not isinstance(mapping, Mapping) or key not in mapping:
        raise InputError(f"missing key {key!r}", where=f"{where}.{key}" if where else key)
    return mapping[key]


def systems_mle_last(systems: Mapping[str, Any]) -> list[str]:
    """Names of a check's systems in config order, the MLE moved last."""
    return [name for name in systems if name != MLE] + [name for name in systems if name == MLE]


def means_table(checks: Sequence[Mapping[str, Any]]) -> Table:
    """Table III across experiments.

    Parameters
    ----------
    checks : sequence of dict
        Check dicts (``check.json``), one per experiment.

    Returns
    -------
    Table
        Columns ``experiment, system, mean_y_before_mm, mean_y_after_mm,
        true_lo_mm, true_hi_mm, inside_before, inside_after``: mean y over
        the check window [mm], the true range ``[mean(yr_lo), mean(yr_hi)]``
        [mm] (Eq. 31) and whether each mean lies inside it (bounds included).
    """
    rows = []
    for check in checks:
        experiment = field(check, "experiment", "")
        true_lo, true_hi = field(check, "true_range_m", experiment)
        systems = field(check, "systems", experiment)
        for name in systems_mle_last(systems):
            where = f"{experiment}.systems.{name}"
            entry = systems[name]
            rows.append(
                {
                    "experiment": experiment,
                    "system": name,
                    "mean_y_before_mm": float(field(entry, "mean_y_before_m", where)) * MM_PER_M,
                    "mean_y_after_mm": float(field(entry, "mean_y_after_m", where)) * MM_PER_M,
                    "true_lo_mm": float(true_lo) * MM_PER_M,
                    "true_hi_mm": float(true_hi) * MM_PER_M,
                    "inside_before": bool(field(entry, "inside_before", where)),
                    "inside_after": bool(field(entry, "inside_after", where)),
                }
            )
    return Table.from_records(MEANS_COLUMNS, rows)


def _resolution_mm(entry: Mapping[str, Any], where: str) -> tuple[float, float]:
    """(x, y) resolution of one resolution-dict entry [mm]."""
    resolution = field(entry, "resolution_m", where)
    return (
        float(field(resolution, "x", f"{where}.resolution_m")) * MM_PER_M,
        float(field(resolution, "y", f"{where}.resolution_m")) * MM_PER_M,
    )


def resolution_available(check: Mapping[str, Any]) -> bool:
    """Whether a check holds a resolution analysis (the check stage stores None, or an
    ``error`` entry, when the mean pose is out of reach of a chain)."""
    resolution = check.get("resolution") if isinstance(check, Mapping) else None
    return isinstance(resolution, Mapping) and "error" not in resolution


def _resolution_rows(experiment: str, resolution: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Rows of one experiment's resolution dict, the MLE last."""
    systems = field(resolution, "systems", f"{experiment}.resolution")
    entries = {name: _resolution_mm(systems[name], f"{experiment}.resolution.systems.{name}") for name in systems}
    if not entries:
        raise InputError("resolution dict lists no system", where=f"{experiment}.resolution.systems")
    entries[MLE] = _resolution_mm(field(resolution, "mle", f"{experiment}.resolution"), f"{experiment}.resolution.mle")
    reference_x, reference_y = next(iter(entries.values()))
    return [
        {
            "experiment": experiment,
            "system": name,
            "res_x_mm": res_x,
            "res_y_mm": res_y,
            "ratio_x": res_x / reference_x,  # R_x (Eq. 27)
            "ratio_y": res_y / reference_y,  # R_y (Eq. 28)
        }
        for name, (res_x, res_y) in entries.items()
    ]


def resolution_table(checks: Sequence[Mapping[str, Any]]) -> Table:
    """Table II across experiments, at each experiment's mean pose.

    Parameters
    ----------
    checks : sequence of dict
        Check dicts holding a ``resolution`` dict (the ``plpipe resolution
        --json`` structure).

    Returns
    -------
    Table
        Columns ``experiment, system, res_x_mm, res_y_mm, ratio_x, ratio_y``:
        the projections of the resolution ellipse on x and y [mm] (Fig. 6)
        of every system and of the MLE, and their ratios to the reference
        system, the first one in config order (``R_x``, ``R_y``, Eq. 27-28;
        1 for the reference itself). An experiment without a resolution
        analysis (mean pose out of reach) gets NaN values for the systems of
        its check.
    """
    rows = []
    for check in checks:
        experiment = field(check, "experiment", "")
        if resolution_available(check):
            rows += _resolution_rows(experiment, check["resolution"])
        else:
            names = systems_mle_last(field(check, "systems", experiment))
            rows += [dict(experiment=experiment, system=name, **dict.fromkeys(RESOLUTION_COLUMNS[2:], np.nan))
                     for name in names]
    return Table.from_records(RESOLUTION_COLUMNS, rows)
