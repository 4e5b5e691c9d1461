"""``reports/index.html``: one table of every experiment of a batch."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path, PurePosixPath
from typing import Any

import plpipe
from plpipe.io.atomic import atomic_write_text
from plpipe.report.pages import environment, relative_url
from plpipe.report.numbers import format_fixed

MM_PER_M = 1000.0
INDEX_TEMPLATE = "index.html"


def _row(result: Mapping[str, Any], reports_root: Path) -> dict[str, Any]:
    """One experiment's line of the index (named by its last path part: the group names the folder)."""
    row = {"experiment": PurePosixPath(result["experiment"]).name, "error": result.get("error")}
    check = result.get("check")
    if row["error"] or check is None:
        return row
    lo, hi = (MM_PER_M * v for v in check["true_range_m"])
    row.update(
        verdict=check["verdict"],
        passed=check["passed"],
        reasons=check["reasons"],
        warnings=check["warnings"],
        true_range=f"{format_fixed(lo, 2)} .. {format_fixed(hi, 2)}",
        link=relative_url(*Path(result["report"]).relative_to(reports_root.absolute()).parts),
        systems=[
            {
                "name": name,
                "before": format_fixed(MM_PER_M * e["mean_y_before_m"], 2),
                "after": format_fixed(MM_PER_M * e["mean_y_after_m"], 2),
                "inside_after": e["inside_after"],
            }
            for name, e in check["systems"].items()
        ],
    )
    return row


def _groups(results: Sequence[Mapping[str, Any]], reports_root: Path) -> list[dict[str, Any]]:
    """The rows grouped by the folder holding each experiment below the raw root ("" for the root), in order of folder."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for result in results:
        folder = PurePosixPath(result["experiment"]).parent.as_posix()
        groups.setdefault("" if folder == "." else folder, []).append(_row(result, reports_root))
    return [{"folder": folder, "rows": groups[folder]} for folder in sorted(groups)]


def write_index(summary: Mapping[str, Any], reports_root: Path) -> Path:
    """Render the batch index from the batch summary document; return its path."""
    results: Sequence[Mapping[str, Any]] = summary["results"]
    page = environment().get_template(INDEX_TEMPLATE).render(
        raw_root=summary["raw_root"],
        version=plpipe.__version__,
        finished=summary["finished_utc"],
        seconds=summary["seconds"],
        total=summary["experiments"],
        passed=sum(1 for r in results if r.get("check") and r["check"]["passed"]),
        checks_failed=summary["checks_failed"],
        verdicts=summary["verdicts"],
        failed=summary["failed"],
        groups=_groups(results, reports_root),
    )
    target = reports_root / "index.html"
    atomic_write_text(target, page)
    return target
