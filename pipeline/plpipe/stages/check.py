"""Stage ``check``: Table III, the chains' consistency, coverage and one verdict.

Writes ``processed/<experiment>/check.json``: the means before and after
bias removal against the laser (Table III), the pairwise disagreement of the
chains (:mod:`plpipe.core.consistency`, with leave-one-out suspects when they
disagree), the coverage of every log (stored by ingest, completed here with
the laser's share of the window), the verdict with its reasons
(:mod:`plpipe.core.verdict`) and every RLS and coverage warning, so a cached
rerun reports what the first run did. ``plpipe check EXP --json`` prints it.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.check import IntervalStatistics, IntervalSums, check_window, time_window
from plpipe.core.consistency import (
    PairDisagreement,
    PairSums,
    add_pairs,
    all_consistent,
    chain_pairs,
    disagreements,
    leave_one_out_suspects,
)
from plpipe.core.resolution import resolution_at_pose
from plpipe.core.verdict import (
    Verdict,
    coverage_reasons,
    coverage_warnings,
    decide,
    disagreement_reason,
    outside_reasons,
    suspects_reason,
)
from plpipe.errors import InputError, PlpipeError
from plpipe.io.atomic import atomic_write_text
from plpipe.io.columns import CHUNK_ROWS, COVARIANCE_KEYS, upstream_provenance
from plpipe.io.experiment import StageContext
from plpipe.io.parquet import iter_chunks, read_metadata
from plpipe.stages import bias, fuse, ingest, positions

NAME = "check"
OUTPUT = "check.json"
MLE = "mle"
RLS_PREFIX = "RLS: "  # the source of an RLS warning in check.json's warnings


def _chains(ctx: StageContext) -> list[str]:
    return [s.name for s in ctx.config.systems]


def _blocks(ctx: StageContext) -> Iterator[dict[str, np.ndarray]]:
    """Chunks of t, the laser interval, the reference pose, every position and Sigma_i before/after, in step."""
    names = _chains(ctx)
    folder = ctx.processed
    reference = ctx.config.reference.name
    measured = [f"{n}_{key}" for n in names for key in ("x", "y", *COVARIANCE_KEYS)]
    sources = [
        (folder / ingest.OUTPUT, ["t", "yr_lo", "yr_hi"]),
        (folder / positions.OUTPUT, [f"{reference}_phi", *measured]),
        (folder / fuse.OUTPUT, ["mle_y"]),
        (folder / bias.OUTPUT, [f"{n}_{q}_corr" for n in names for q in ("x", "y")] + ["mle_y_corr"]),
    ]
    streams = [iter_chunks(path, columns, CHUNK_ROWS) for path, columns in sources]
    for parts in zip(*streams, strict=True):
        yield {name: values for part in parts for name, values in part.items()}


def _positions(names: list[str], block: dict[str, np.ndarray], mask: np.ndarray | slice, suffix: str = "") -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(x, y) of every chain over the masked samples (``suffix="_corr"``: after bias removal)."""
    return {n: (block[f"{n}_x{suffix}"][mask], block[f"{n}_y{suffix}"][mask]) for n in names}


def _covariances(names: list[str], block: dict[str, np.ndarray], mask: np.ndarray | slice) -> dict[str, tuple[np.ndarray, ...]]:
    """Sigma_i entries (sxx, sxy, syy) of every chain over the masked samples."""
    return {n: tuple(block[f"{n}_{key}"][mask] for key in COVARIANCE_KEYS) for n in names}


def _selection(mask: np.ndarray) -> np.ndarray | slice:
    """``mask``, or every sample as a slice when it selects the whole block (views, not copies: the usual case)."""
    return slice(None) if mask.all() else mask


def _empty_pairs(names: list[str]) -> dict[tuple[str, str], PairSums]:
    return {pair: PairSums() for pair in chain_pairs(names)}


@dataclass
class _Accumulator:
    """Sums over the check window, chunk by chunk."""

    chains: list[str]
    reference: str
    window: tuple[float | None, float | None]
    samples: int = 0
    window_samples: int = 0
    span: list[float] = field(default_factory=list)
    sum_lo: float = 0.0
    sum_hi: float = 0.0
    pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    before: dict[str, IntervalSums] = field(default_factory=dict)
    after: dict[str, IntervalSums] = field(default_factory=dict)
    pairs_before: dict[tuple[str, str], PairSums] = field(init=False)
    pairs_after: dict[tuple[str, str], PairSums] = field(init=False)

    def __post_init__(self) -> None:
        self.pairs_before = _empty_pairs(self.chains)
        self.pairs_after = _empty_pairs(self.chains)

    def add(self, block: dict[str, np.ndarray]) -> None:
        t = block["t"]
        self.window_samples += int(np.count_nonzero(time_window(t, *self.window)))
        mask = check_window(t, block["yr_lo"], block["yr_hi"], *self.window)
        if not mask.any():
            return
        mask = _selection(mask)
        self.span = [self.span[0] if self.span else float(t[mask][0]), float(t[mask][-1])]
        lo, hi = block["yr_lo"][mask], block["yr_hi"][mask]
        self.samples += int(lo.size)
        self.sum_lo += float(lo.sum())
        self.sum_hi += float(hi.sum())
        ref = self.reference
        self.pose += [block[f"{ref}_{k}"][mask].sum() for k in ("x", "y", "phi")]
        for name in [*self.chains, MLE]:
            self.before[name] = self.before.get(name, IntervalSums()).add(block[f"{name}_y"][mask], lo, hi)
            self.after[name] = self.after.get(name, IntervalSums()).add(block[f"{name}_y_corr"][mask], lo, hi)
        sigma = _covariances(self.chains, block, mask)
        self.pairs_before = add_pairs(self.pairs_before, _positions(self.chains, block, mask), sigma)
        self.pairs_after = add_pairs(self.pairs_after, _positions(self.chains, block, mask, "_corr"), sigma)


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


def pairs_without(ctx: StageContext, left_out: str) -> list[PairDisagreement]:
    """The other chains' pairwise table over the window after a bias estimate made without ``left_out``.

    The bias stage's estimate and correction (:func:`plpipe.stages.bias.corrected_blocks`)
    run again, block by block, on a context without that chain.
    """
    systems = tuple(s for s in ctx.config.systems if s.name != left_out)
    names = [s.name for s in systems]
    reduced = StageContext(replace(ctx.config, systems=systems), ctx.options)
    laser = iter_chunks(ctx.processed / ingest.OUTPUT, ["yr_lo", "yr_hi"], bias.BLOCK_ROWS)
    sigmas = iter_chunks(ctx.processed / positions.OUTPUT, [f"{n}_{k}" for n in names for k in COVARIANCE_KEYS], bias.BLOCK_ROWS)
    window = ctx.config.check
    sums = _empty_pairs(names)
    for corrected, interval, sigma in zip(bias.corrected_blocks(reduced, bias.rls_stream(reduced)), laser, sigmas, strict=True):
        mask = _selection(check_window(corrected["t"], interval["yr_lo"], interval["yr_hi"], window.t_start, window.t_end))
        sums = add_pairs(sums, _positions(names, corrected, mask, "_corr"), _covariances(names, sigma, mask))
    return disagreements(sums, window.max_disagreement_m)


def _consistency(ctx: StageContext, sums: _Accumulator) -> tuple[dict[str, Any], list[str]]:
    """check.json's ``consistency`` and the reasons it gives (none when every pair agrees)."""
    tolerance = ctx.config.check.max_disagreement_m
    after = disagreements(sums.pairs_after, tolerance)
    suspects: list[str] = []
    reasons = [disagreement_reason(pair, tolerance) for pair in after if not pair.consistent]
    if not all_consistent(after):
        chains = _chains(ctx)
        if len(chains) >= 3:
            suspects = leave_one_out_suspects({name: pairs_without(ctx, name) for name in chains})
        reasons.append(suspects_reason(suspects, len(chains)))
    document = {
        "max_disagreement_m": tolerance,
        "pairs": [pair.to_dict() for pair in after],
        "pairs_before": [pair.to_dict() for pair in disagreements(sums.pairs_before, tolerance)],
        "suspects": suspects,
    }
    return document, reasons


def _coverage(ctx: StageContext, sums: _Accumulator) -> dict[str, Any]:
    """Ingest's coverage of every log, with the share of the window that has a laser interval."""
    stored = read_metadata(ctx.processed / ingest.OUTPUT).get("coverage")
    if stored is None:
        raise InputError("no coverage in the metadata (written by an older plpipe): run plpipe ingest --force", ctx.processed / ingest.OUTPUT)
    laser_share = sums.samples / sums.window_samples if sums.window_samples else 0.0
    return {**stored, "laser_share_of_window": laser_share, "min_coverage": ctx.config.check.min_coverage}


def rls_warnings(ctx: StageContext) -> list[str]:
    """The warnings of the RLS diagnostics stored by the bias stage."""
    return list(read_metadata(ctx.processed / bias.OUTPUT).get("diagnostics", {}).get("warnings", []))


def compute(ctx: StageContext) -> dict[str, Any]:
    """The check document (see the module docstring), reading the tables chunk by chunk."""
    check = ctx.config.check
    sums = _Accumulator(_chains(ctx), ctx.config.reference.name, (check.t_start, check.t_end))
    for block in _blocks(ctx):  # no read-ahead: it measured no gain here (docs/performance.md)
        sums.add(block)
    if sums.samples == 0:
        raise InputError(
            "no sample has a finite laser interval inside the check window", ctx.config.laser.file, "[check] window"
        )
    limits = (sums.sum_lo / sums.samples, sums.sum_hi / sums.samples)
    systems = {name: _statistics(sums.before[name].statistics(limits), sums.after[name].statistics(limits)) for name in [*sums.chains, MLE]}
    consistency, inconsistent = _consistency(ctx, sums)
    coverage = _coverage(ctx, sums)
    outcome = decide(inconsistent, coverage_reasons(coverage, check.min_coverage), outside_reasons(systems, limits))
    return {
        "experiment": ctx.label,
        "samples": sums.samples,
        "window_s": sums.span,
        "true_range_m": list(limits),
        "systems": systems,
        "verdict": outcome.verdict.value,
        "passed": outcome.verdict is Verdict.PASSED,
        "passed_before": all(entry["inside_before"] for entry in systems.values()),
        "reasons": list(outcome.reasons),
        "warnings": [RLS_PREFIX + w for w in rls_warnings(ctx)] + coverage_warnings(coverage, check.min_coverage),
        "consistency": consistency,
        "coverage": coverage,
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
    return {"check": asdict(ctx.config.check), "rls": ctx.rls_params(), "geometry": ctx.geometry_params()}


def run(ctx: StageContext) -> Path:
    """Write check.json; return its path."""
    document = compute(ctx)
    target = ctx.processed / OUTPUT
    atomic_write_text(target, json.dumps(document, indent=2, allow_nan=False) + "\n")
    return target


def load(ctx: StageContext) -> dict[str, Any]:
    """Read check.json back."""
    return json.loads((ctx.processed / OUTPUT).read_text(encoding="utf-8"))
