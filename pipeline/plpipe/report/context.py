"""What the report template shows, as plain strings and rows (formatting done here, escaping by Jinja2)."""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any

from plpipe.report.numbers import MISSING, MM_PER_M, Scientific, format_fixed, is_missing, scientific_parts
from plpipe.report.style import display_name
from plpipe.report.tables import field, means_table, resolution_table

MEANS_DECIMALS = 2  # Table III prints mm with two decimals
RESOLUTION_DECIMALS = 2  # Table II mantissas: three significant digits
RATIO_DECIMALS = 3  # R_x, R_y as Eq. 27-28 print them
RMS_DECIMALS = 3  # RMS distance outside the laser range [mm]
PERCENT = 100.0  # [%] per share
PROVENANCE_KEYS = ("plpipe_version", "config_hash", "lambda", "mode", "engine", "created_utc")
PRECISE_DIGITS = 12  # provenance numbers such as lambda = 1 - 1e-6 must not round to 1


def value_text(value: Any, digits: int = 4) -> str:
    """Short readable text of any JSON value (``digits`` significant digits for floats)."""
    if is_missing(value):
        return MISSING
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return f"{float(value):.{digits}g}"
    if isinstance(value, Mapping):
        return ", ".join(f"{key}: {value_text(item, digits)}" for key, item in value.items())
    if isinstance(value, (list, tuple)):
        return ", ".join(value_text(item, digits) for item in value)
    return str(value)


def verdict(check: Mapping[str, Any]) -> dict[str, Any]:
    """Pass/fail of the truth-interval check and which estimates lie outside, before and after."""
    systems = field(check, "systems", "check")
    outside = {
        when: [display_name(n) for n, entry in systems.items() if not field(entry, f"inside_{when}", f"systems.{n}")]
        for when in ("before", "after")
    }
    return {"passed": bool(field(check, "passed", "check")), "outside_before": outside["before"],
            "outside_after": outside["after"], "count": len(systems)}


def _share_text(entry: Mapping[str, Any], key: str) -> str:
    return format_fixed(entry[key] * PERCENT, 1) if key in entry and not is_missing(entry[key]) else MISSING


def _rms_text(entry: Mapping[str, Any], key: str) -> str:
    return format_fixed(entry[key] * MM_PER_M, RMS_DECIMALS) if key in entry and not is_missing(entry[key]) else MISSING


def means_rows(check: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Table III rows: means in mm with two decimals, inside flags, share inside and RMS outside."""
    rows = []
    for row in means_table([check]).itertuples(index=False):
        entry = check["systems"][row.system]
        rows.append(
            {
                "system": display_name(row.system),
                "before": format_fixed(row.mean_y_before_mm, MEANS_DECIMALS),
                "after": format_fixed(row.mean_y_after_mm, MEANS_DECIMALS),
                "inside_before": row.inside_before,
                "inside_after": row.inside_after,
                "share_before": _share_text(entry, "share_inside_before"),
                "share_after": _share_text(entry, "share_inside_after"),
                "rms_before": _rms_text(entry, "rms_outside_before_m"),
                "rms_after": _rms_text(entry, "rms_outside_after_m"),
            }
        )
    return rows


def true_range_text(check: Mapping[str, Any]) -> tuple[str, str]:
    """Bounds of the true range in mm with two decimals (Table III's last row)."""
    lo, hi = field(check, "true_range_m", "check")
    return format_fixed(lo * MM_PER_M, MEANS_DECIMALS), format_fixed(hi * MM_PER_M, MEANS_DECIMALS)


def _scientific_or_none(value: float) -> Scientific | None:
    return None if is_missing(value) else scientific_parts(value, RESOLUTION_DECIMALS)


def resolution_rows(check: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Table II rows: resolutions as mantissa/exponent pairs in mm (None if unknown), ratios to the reference."""
    return [
        {
            "system": display_name(row.system),
            "x": _scientific_or_none(row.res_x_mm),
            "y": _scientific_or_none(row.res_y_mm),
            "ratio_x": format_fixed(row.ratio_x, RATIO_DECIMALS),
            "ratio_y": format_fixed(row.ratio_y, RATIO_DECIMALS),
        }
        for row in resolution_table([check]).itertuples(index=False)
    ]


def resolution_note(check: Mapping[str, Any]) -> dict[str, str] | None:
    """Mean pose of Table II (x, y in mm, phi in rad) and why the analysis is missing, if it is."""
    resolution = check.get("resolution")
    if not isinstance(resolution, Mapping):
        return None
    pose = resolution.get("pose") or {}
    return {
        "x_mm": format_fixed(pose["x_m"] * MM_PER_M, 2) if "x_m" in pose else MISSING,
        "y_mm": format_fixed(pose["y_m"] * MM_PER_M, 2) if "y_m" in pose else MISSING,
        "phi_rad": format_fixed(pose["phi_rad"], 4) if "phi_rad" in pose else MISSING,
        "error": value_text(resolution.get("error")) if "error" in resolution else "",
    }


def _is_scalar(value: Any) -> bool:
    return not isinstance(value, (Mapping, list, tuple))


def _record_table(key: str, records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    columns = list(dict.fromkeys(column for record in records for column in record))
    rows = [[value_text(record.get(column)) for column in columns] for record in records]
    return {"key": key, "columns": columns, "rows": rows}


def diagnostics_view(diagnostics: Mapping[str, Any]) -> dict[str, Any]:
    """RLS diagnostics sorted for display: warnings, scalars (dotted keys), lists, lists of records.

    Unknown keys are shown as well as known ones; nothing is required.
    """
    warnings = diagnostics.get("warnings") or []
    view: dict[str, Any] = {
        "warnings": [value_text(w) for w in (warnings if isinstance(warnings, (list, tuple)) else [warnings])],
        "windup": diagnostics.get("windup") is True,
        "scalars": [],
        "lists": [],
        "records": [],
    }

    def visit(key: str, value: Any) -> None:
        if isinstance(value, Mapping):
            for child, item in value.items():
                visit(f"{key}.{child}", item)
        elif _is_scalar(value):
            view["scalars"].append((key, value_text(value)))
        elif value and all(isinstance(item, Mapping) for item in value):
            view["records"].append(_record_table(key, value))
        else:
            view["lists"].append((key, [value_text(item) for item in value]))

    for key, value in diagnostics.items():
        if key != "warnings":
            visit(str(key), value)
    return view


def provenance_view(provenance: Mapping[str, Any]) -> dict[str, Any]:
    """Provenance: the known keys first, input files as rows, any other key after."""
    inputs = provenance.get("inputs") or []
    known = [(key, value_text(provenance[key], PRECISE_DIGITS)) for key in PROVENANCE_KEYS if key in provenance]
    other = [
        (key, value_text(value, PRECISE_DIGITS)) for key, value in provenance.items()
        if key not in PROVENANCE_KEYS + ("inputs",)
    ]
    fields = ("path", "sha256", "bytes")
    files = [{key: value_text(item.get(key)) for key in fields} for item in inputs if isinstance(item, Mapping)]
    return {"entries": known + other, "inputs": files}


def metadata_view(metadata: Mapping[str, Any], experiment: str) -> dict[str, str]:
    """Title, description and date of the experiment (untrusted text; escaped by the template)."""
    return {
        "id": value_text(metadata.get("id") or experiment),
        "description": value_text(metadata["description"]) if metadata.get("description") else "",
        "date": value_text(metadata["date"]) if metadata.get("date") else "",
    }
