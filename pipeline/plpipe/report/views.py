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
MEASURED_DIGITS = 4  # significant digits of a computed float
EXACT_DIGITS = 8  # a float with at most this many digits is a setting: shown exactly (lambda = 0.999999)
LIST_HEAD, LIST_TAIL = 8, 2  # items shown of a long list, the rest elided


def number_text(value: float) -> str:
    """A setting exactly (``0.999999``, ``1e-06``), a computed value to 4 significant digits."""
    exact = f"{value:.{EXACT_DIGITS}g}"
    return exact if float(exact) == value else f"{value:.{MEASURED_DIGITS}g}"


def _list_text(values: Sequence[Any]) -> str:
    """Comma-separated items, a long list cut to its head and tail with its length; ``none`` if empty."""
    if not values:
        return "none"
    if len(values) <= LIST_HEAD + LIST_TAIL + 1:
        return ", ".join(_item_text(v) for v in values)
    head = ", ".join(_item_text(v) for v in values[:LIST_HEAD])
    tail = ", ".join(_item_text(v) for v in values[-LIST_TAIL:])
    return f"{head}, …, {tail} ({len(values)} values)"


def _item_text(value: Any) -> str:
    """An item of a list: nested lists in brackets."""
    return f"[{_list_text(value)}]" if isinstance(value, (list, tuple)) else value_text(value)


def value_text(value: Any) -> str:
    """Short readable text of any JSON value."""
    if is_missing(value):
        return MISSING
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return number_text(float(value))
    if isinstance(value, Mapping):
        return ", ".join(f"{key}: {value_text(item)}" for key, item in value.items())
    if isinstance(value, (list, tuple)):
        return _list_text(value)
    return str(value)


def verdict(check: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Pass/fail of the truth-interval check and which estimates lie outside, before and after."""
    systems = field(check, "systems", "check")
    outside = {
        when: [display_name(n, labels) for n, entry in systems.items() if not field(entry, f"inside_{when}", f"systems.{n}")]
        for when in ("before", "after")
    }
    return {"passed": bool(field(check, "passed", "check")), "outside_before": outside["before"],
            "outside_after": outside["after"], "count": len(systems)}


def _share_text(entry: Mapping[str, Any], key: str) -> str:
    return format_fixed(entry[key] * PERCENT, 1) if key in entry and not is_missing(entry[key]) else MISSING


def _rms_text(entry: Mapping[str, Any], key: str) -> str:
    return format_fixed(entry[key] * MM_PER_M, RMS_DECIMALS) if key in entry and not is_missing(entry[key]) else MISSING


def means_rows(check: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> list[dict[str, Any]]:
    """Table III rows: means in mm with two decimals, inside flags, share inside and RMS outside."""
    rows = []
    for row in means_table([check]).records():
        entry = check["systems"][row["system"]]
        rows.append(
            {
                "system": display_name(row["system"], labels),
                "before": format_fixed(row["mean_y_before_mm"], MEANS_DECIMALS),
                "after": format_fixed(row["mean_y_after_mm"], MEANS_DECIMALS),
                "inside_before": row["inside_before"],
                "inside_after": row["inside_after"],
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


def resolution_rows(check: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> list[dict[str, Any]]:
    """Table II rows: resolutions as mantissa/exponent pairs in mm (None if unknown), ratios to the reference."""
    return [
        {
            "system": display_name(row["system"], labels),
            "x": _scientific_or_none(row["res_x_mm"]),
            "y": _scientific_or_none(row["res_y_mm"]),
            "ratio_x": format_fixed(row["ratio_x"], RATIO_DECIMALS),
            "ratio_y": format_fixed(row["ratio_y"], RATIO_DECIMALS),
        }
        for row in resolution_table([check]).records()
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


def provenance_view(provenance: Mapping[str, Any]) -> dict[str, Any]:
    """Provenance: the known keys first, input files as rows, any other key after."""
    inputs = provenance.get("inputs") or []
    known = [(key, value_text(provenance[key])) for key in PROVENANCE_KEYS if key in provenance]
    other = [(key, value_text(value)) for key, value in provenance.items() if key not in (*PROVENANCE_KEYS, "inputs")]
    fields = ("path", "sha256", "bytes")
    files = [{key: value_text(item.get(key)) for key in fields} for item in inputs if isinstance(item, Mapping)]
    return {"entries": known + other, "inputs": files}


def metadata_view(metadata: Mapping[str, Any], experiment: str) -> dict[str, str]:
    """Title, description and date of the experiment (untrusted text; escaped by the template).

    The title is the experiment's output name (its folder, ``experiment``);
    ``id`` is ``[experiment] id`` when that differs from it (a copied
    folder keeps the id of its original), else empty.
    """
    declared = value_text(metadata["id"]) if metadata.get("id") else ""
    return {
        "title": experiment,
        "id": declared if declared != experiment else "",
        "description": value_text(metadata["description"]) if metadata.get("description") else "",
        "date": value_text(metadata["date"]) if metadata.get("date") else "",
    }
