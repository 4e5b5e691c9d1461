"""Stage ``check``: means before and after bias removal against the laser (Table III).

Writes ``processed/<experiment>/check.json``; ``plpipe check EXP --json``
prints it.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.check import IntervalStatistics, IntervalSums, check_window
from plpipe.core.resolution import resolution_at_pose
from plpipe.errors import InputError, PlpipeError
from plpipe.io.atomic import atomic_write_text
from plpipe.io.columns import CHUNK_ROWS, upstream_provenance
from plpipe.io.experiment import StageContext
from plpipe.io.overlap import read_ahead
from plpipe.io.parquet import iter_chunks
from plpipe.stages import bias, fuse, ingest, positions

NAME = "check"
OUTPUT = "check.json"
MLE = "mle"


def _blocks(ctx: StageContext) -> Iterator[dict[str, np.ndarray]]:
    """Chunks of t, the laser interval, the reference pose and every y before/after, in step."""
    names = [s.name for s in ctx.config.systems]
    folder = ctx.processed
    reference = ctx.config.reference.name
    sources = [
        (folder / ingest.OUTPUT, ["t", "yr_lo", "yr_hi"]),
        (folder / positions.OUTPUT, [f"{reference}_x", f"{reference}_phi"] + [f"{n}_y" for n in names]),
        (folder / fuse.OUTPUT, ["mle_y"]),
        (folder / bias.OUTPUT, [f"{n}_y_corr" for n in [*names, MLE]]),
    ]
    streams = [iter_chunks(path, columns, CHUNK_ROWS) for path, columns in sources]
    for parts in zip(*streams, strict=True):
        yield {name: values for part in parts for name, values in part.items()}


@dataclass
class _Accumulator:
    """Sums over the check window, chunk by chunk."""

    names: list[str]
    reference: str
    samples: int = 0
    window: list[float] = field(default_factory=list)
    sum_lo: float = 0.0
    sum_hi: float = 0.0
    pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    before: dict[str, IntervalSums] = field(default_factory=dict)
    after: dict[str, IntervalSums] = field(default_factory=dict)

    def add(self, block: dict[str, np.ndarray], mask: np.ndarray) -> None:
        if not mask.any():
            return
        t = block["t"][mask]
        self.window = [self.window[0] if self.window else float(t[0]), float(t[-1])]
        lo, hi = block["yr_lo"][mask], block["yr_hi"][mask]
        self.samples += int(t.size)
        self.sum_lo += float(lo.sum())
        self.sum_hi += float(hi.sum())
        ref = self.reference
        self.pose += [block[f"{ref}_{k}"][mask].sum() for k in ("x", "y", "phi")]
        for name in self.names:
            self.before[name] = self.before.get(name, IntervalSums()).add(block[f"{name}_y"][mask], lo, hi)
            self.after[name] = self.after.get(name, IntervalSums()).add(block[f"{name}_y_corr"][mask], lo, hi)


def _statistics(before: IntervalStatistics, after: IntervalStatistics) -> dict[str, Any]:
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


def _resolution_at_mean_pose(ctx: StageContext, pose: np.ndarray) -> dict[str, Any] | None:
    """Table II at the reference system's mean pose over the window (the reason when out of reach)."""
    x, y, phi = (float(v) for v in pose)
    try:
        return resolution_at_pose([s.chain for s in ctx.config.systems], x, y, phi).to_dict()
    except PlpipeError as error:
        return {"error": error.message, "pose": {"x_m": x, "y_m": y, "phi_rad": phi}}


def compute(ctx: StageContext) -> dict[str, Any]:
    """The check document (see the module docstring), reading the tables chunk by chunk."""
    names = [s.name for s in ctx.config.systems] + [MLE]
    sums = _Accumulator(names, ctx.config.reference.name)
    window = ctx.config.check
    for block in read_ahead(_blocks(ctx)):  # the next chunks are read while these are summed
        sums.add(block, check_window(block["t"], block["yr_lo"], block["yr_hi"], window.t_start, window.t_end))
    if sums.samples == 0:
        raise InputError(
            "no sample has a finite laser interval inside the check window", ctx.config.laser.file, "[check] window"
        )
    limits = (sums.sum_lo / sums.samples, sums.sum_hi / sums.samples)
    systems = {name: _statistics(sums.before[name].statistics(limits), sums.after[name].statistics(limits)) for name in names}
    return {
        "experiment": ctx.label,
        "samples": sums.samples,
        "window_s": sums.window,
        "true_range_m": list(limits),
        "systems": systems,
        "passed": all(entry["inside_after"] for entry in systems.values()),
        "passed_before": all(entry["inside_before"] for entry in systems.values()),
        "rls": bias.recorded_rls(ctx),
        "resolution": _resolution_at_mean_pose(ctx, sums.pose / sums.samples),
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
