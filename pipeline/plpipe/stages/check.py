"""Stage ``check``: means before and after bias removal against the laser (Table III).

Writes ``processed/<experiment>/check.json``; ``plpipe check EXP --json``
prints it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from plpipe.core.check import check_window, interval_statistics, true_range
from plpipe.core.resolution import resolution_at_pose
from plpipe.errors import InputError, PlpipeError
from plpipe.io.atomic import atomic_write_text
from plpipe.io.parquet import read_table
from plpipe.stages import bias, fuse, ingest, positions
from plpipe.stages.context import StageContext
from plpipe.stages.tables import upstream_provenance

NAME = "check"
OUTPUT = "check.json"
MLE = "mle"


def _series(ctx: StageContext) -> dict[str, np.ndarray]:
    """t, the laser interval and every y before/after, as whole columns."""
    names = [s.name for s in ctx.config.systems]
    folder = ctx.processed
    columns = read_table(folder / ingest.OUTPUT, ["t", "yr_lo", "yr_hi"])
    pose = read_table(folder / positions.OUTPUT, [f"{n}_{k}" for n in names for k in ("x", "y", "phi")])
    fused = read_table(folder / fuse.OUTPUT, ["mle_y"])
    corrected = read_table(folder / bias.OUTPUT, [f"{n}_y_corr" for n in [*names, MLE]])
    merged = {**columns, **pose, **fused, **corrected}
    return {name: np.asarray(values) for name, values in merged.items()}


def _statistics(series: dict[str, np.ndarray], mask: np.ndarray, name: str, limits: tuple[float, float]) -> dict[str, Any]:
    lo, hi = series["yr_lo"][mask], series["yr_hi"][mask]
    before = interval_statistics(series[f"{name}_y"][mask], lo, hi, limits)
    after = interval_statistics(series[f"{name}_y_corr"][mask], lo, hi, limits)
    return {
        "mean_y_before_m": before.mean_y_m,
        "mean_y_after_m": after.mean_y_m,
        "inside_before": before.inside,
        "inside_after": after.inside,
        "share_inside_before": before.share_inside,
        "share_inside_after": after.share_inside,
        "rms_outside_before_m": before.rms_outside_m,
        "rms_outside_after_m": after.rms_outside_m,
    }


def _resolution_at_mean_pose(ctx: StageContext, series: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, Any] | None:
    """Table II at the reference system's mean pose over the window (None if out of reach)."""
    ref = ctx.config.reference.name
    x, y, phi = (float(np.mean(series[f"{ref}_{k}"][mask])) for k in ("x", "y", "phi"))
    try:
        return resolution_at_pose([s.chain for s in ctx.config.systems], x, y, phi).to_dict()
    except PlpipeError as error:
        return {"error": error.message, "pose": {"x_m": x, "y_m": y, "phi_rad": phi}}


def compute(ctx: StageContext) -> dict[str, Any]:
    """The check document (see the module docstring)."""
    series = _series(ctx)
    t = series["t"]
    mask = check_window(t, series["yr_lo"], series["yr_hi"], ctx.config.check.t_start, ctx.config.check.t_end)
    if not mask.any():
        raise InputError(
            "no sample has a finite laser interval inside the check window", ctx.config.laser.file, "[check] window"
        )
    limits = true_range(series["yr_lo"][mask], series["yr_hi"][mask])
    names = [s.name for s in ctx.config.systems] + [MLE]
    systems = {name: _statistics(series, mask, name, limits) for name in names}
    rls = ctx.rls
    return {
        "experiment": ctx.config.name,
        "samples": int(mask.sum()),
        "window_s": [float(t[mask][0]), float(t[mask][-1])],
        "true_range_m": list(limits),
        "systems": systems,
        "passed": all(entry["inside_after"] for entry in systems.values()),
        "passed_before": all(entry["inside_before"] for entry in systems.values()),
        "rls": {"lambda": rls.forgetting_factor, "mode": rls.mode, "engine": rls.engine},
        "resolution": _resolution_at_mean_pose(ctx, series, mask),
        "provenance": upstream_provenance(ctx.processed / bias.OUTPUT),
    }


def inputs(ctx: StageContext) -> list[Path]:
    """The files this stage reads."""
    return [ctx.processed / stage.OUTPUT for stage in (ingest, positions, fuse, bias)]


def outputs(ctx: StageContext) -> list[Path]:
    """The files this stage writes."""
    return [ctx.processed / OUTPUT]


def params(ctx: StageContext) -> dict[str, Any]:
    """The settings of experiment.toml (and options) this stage uses."""
    check = ctx.config.check
    return {"window": [check.t_start, check.t_end], "rls": ctx.rls_params(), "geometry": ctx.geometry_params()}


def run(ctx: StageContext) -> Path:
    """Write check.json; return its path."""
    document = compute(ctx)
    target = ctx.processed / OUTPUT
    atomic_write_text(target, json.dumps(document, indent=2, allow_nan=False) + "\n")
    return target


def load(ctx: StageContext) -> dict[str, Any]:
    """Read check.json back."""
    return json.loads((ctx.processed / OUTPUT).read_text(encoding="utf-8"))
