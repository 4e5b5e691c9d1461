"""Small experiment folders written from plain dicts, for the tests."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

TWO_LINK = [0.4, 0.3]


class TomlText(str):
    """A value written into experiment.toml exactly as given (any TOML literal, or something that is none)."""


def toml_value(value: Any) -> str:
    """A TOML literal for the simple values experiment.toml holds."""
    if isinstance(value, TomlText):
        return str(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)


def to_toml(document: dict[str, Any]) -> str:
    """Serialise a config dict (top-level scalars, tables and arrays of tables)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in document.items() if not isinstance(v, (dict, list)) or (isinstance(v, list) and not (v and isinstance(v[0], dict)))]
    for key, value in document.items():
        if isinstance(value, dict):
            lines.append(f"[{key}]")
            scalars = {k: v for k, v in value.items() if not (isinstance(v, list) and v and isinstance(v[0], dict))}
            lines += [f"{k} = {toml_value(v)}" for k, v in scalars.items()]
            for sub, items in value.items():
                if sub not in scalars:
                    for item in items:
                        lines.append(f"[[{key}.{sub}]]")
                        lines += [f"{k} = {toml_value(v)}" for k, v in item.items()]
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for item in value:
                lines.append(f"[[{key}]]")
                lines += [f"{k} = {toml_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


def base_config() -> dict[str, Any]:
    """Two 2-link systems in one file plus a laser log."""
    system = {
        "file": "enc.csv",
        "links_m": TWO_LINK,
        "home_rad": [0.5, -1.0],
        "pulses_per_rev": 1000,
        "quadrature": 4,
        "gear_ratio": 10,
    }
    return {
        "schema_version": 1,
        "experiment": {"description": "test"},
        "system": [
            {"name": "manipulator", "columns": ["m1", "m2"], "weight": 0.5, **system},
            {"name": "pl1", "columns": ["p1", "p2"], **system},
        ],
        "laser": {"file": "laser.csv", "unit": "mm", "sensor": [{"column": "L1", "y_at_zero_m": 0.1}, {"column": "L2", "y_at_zero_m": 0.1, "sign": -1}]},
        "rls": {"lambda": 1.0, "p0": 0.15, "mode": "online"},
    }


def write_experiment(
    folder: Path,
    config: dict[str, Any] | None = None,
    samples: int = 50,
    logs: dict[str, pd.DataFrame] | None = None,
) -> Path:
    """Write experiment.toml and its logs; return the folder.

    Default logs: ``enc.csv`` with counts ``m1 = i``, ``m2 = -2 i``, ``p1 = 3 i``,
    ``p2 = 7`` at t = 0.01 i, and ``laser.csv`` with L1 = 1 mm, L2 = 2 mm.
    """
    folder.mkdir(parents=True, exist_ok=True)
    config = copy.deepcopy(config or base_config())
    i = np.arange(samples)
    if logs is None:
        logs = {
            "enc.csv": pd.DataFrame({"t": 0.01 * i, "m1": i, "m2": -2 * i, "p1": 3 * i, "p2": np.full(samples, 7)}),
            "laser.csv": pd.DataFrame({"t": 0.01 * i, "L1": np.full(samples, 1.0), "L2": np.full(samples, 2.0)}),
        }
    for name, frame in logs.items():
        path = folder / name
        if name.endswith(".parquet"):
            frame.to_parquet(path, index=False)
        else:
            frame.to_csv(path, index=False)
    (folder / "experiment.toml").write_text(to_toml(config), encoding="utf-8")
    return folder


TABLE_I = {  # paper Table I: links [m], base [m], tool angle offset [rad] (phi_i - phi_manipulator)
    "manipulator": ([0.335, 0.4395, 0.25], [0.0, 0.0], 0.0, 0.5),
    "pl1": ([0.246, 0.681, 0.223], [0.008, -0.025], -0.180, 1.0),
    "pl2": ([0.538, 0.364, 0.248], [0.032, 0.0], 0.008, 1.0),
}


def table_i_config() -> dict[str, Any]:
    """The paper's three chains with 9.0e-4 deg encoders on all (Section III-C)."""
    config = base_config()
    config["system"] = [
        {
            "name": name, "file": "enc.csv", "columns": [f"{name}{j}" for j in (1, 2, 3)], "links_m": links,
            "base_m": base, "tool_angle_offset_rad": offset, "weight": weight, "home_rad": [0.0, 0.0, 0.0],
            "pulses_per_rev": 1000, "quadrature": 4, "gear_ratio": 100,
        }
        for name, (links, base, offset, weight) in TABLE_I.items()
    ]
    return config


def fill_in(template: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """A parsed ``plpipe init`` template with ``values`` written over it, as a user fills it in.

    Tables are merged key by key, arrays of tables entry by entry (entries
    beyond the template's blocks are appended, as a user copies a block).
    """
    merged = copy.deepcopy(template)
    for key, value in values.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = fill_in(merged[key], value)
        elif isinstance(value, list) and value and isinstance(value[0], dict) and isinstance(merged.get(key), list):
            blocks = merged[key]
            merged[key] = [fill_in(blocks[i], entry) if i < len(blocks) else copy.deepcopy(entry) for i, entry in enumerate(value)]
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def two_link_by_hand(t1, t2, l1, l2, r1, r2):
    """Sigma of a 2-link arm written out: J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]], R = diag(r1, r2)."""
    s1, c1 = math.sin(t1), math.cos(t1)
    s12, c12 = math.sin(t1 + t2), math.cos(t1 + t2)
    a, b = l1 * s1 + l2 * s12, l1 * c1 + l2 * c12  # -dx/dtheta1, dy/dtheta1
    sxx = r1**2 * a**2 + r2**2 * (l2 * s12) ** 2
    sxy = -(r1**2) * a * b - r2**2 * (l2 * s12) * (l2 * c12)
    syy = r1**2 * b**2 + r2**2 * (l2 * c12) ** 2
    return sxx, sxy, syy
