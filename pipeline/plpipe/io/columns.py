"""Shared helpers of the stages that stream processed tables chunk by chunk."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.fusion import fuse_mle, singular_samples
from plpipe.core.kinematics import pose_and_covariance
from plpipe.core.rls import unknown_labels
from plpipe.errors import NumericalError, PlpipeError
from plpipe.io.config import ExperimentConfig, SystemConfig
from plpipe.io.experiment import StageContext
from plpipe.io.parquet import read_metadata

CHUNK_ROWS = 131_072  # rows per block: bounds memory on long logs, and the write of a block overlaps the computation of the next
COVARIANCE_KEYS = ("sxx", "sxy", "syy")
FUSED_FIELDS = ("x", "y", "sxx", "sxy", "syy")  # the MLE columns mle_<field> (Eq. 11-12)


def bias_columns(config: ExperimentConfig) -> tuple[str, ...]:
    """``<system>_bias<j>`` for every unknown of Theta, in order (the names of bias.parquet's bias columns)."""
    systems = config.systems
    return unknown_labels([s.name for s in systems], [s.n_joints for s in systems])


def theta_matrix(system: SystemConfig, block: dict[str, np.ndarray], offsets: np.ndarray | None = None) -> np.ndarray:
    """Joint angles (m, k) of one system from an ingest block, plus ``offsets`` (m, k) when given.

    Column-major (a transposed (k, m) array): each joint's column stays
    contiguous, as the kinematics reads it. Each sum is written straight into
    its column, one pass over the samples.
    """
    names = system.theta_columns()
    rows = np.empty((len(names), block[names[0]].size))
    for j, name in enumerate(names):
        if offsets is None:
            rows[j] = block[name]
        else:
            np.add(block[name], offsets[:, j], out=rows[j])
    return rows.T


def pose_columns(system: SystemConfig, theta: np.ndarray, suffix: str = "") -> dict[str, np.ndarray]:
    """FK position, posture and resolution covariance (Eq. 1-5) as named columns.

    ``suffix`` is appended to every name (``"_corr"`` for bias-corrected angles).
    """
    x, y, phi, sxx, sxy, syy = pose_and_covariance(theta, system.links_m, system.resolution_rad, system.base_m, system.base_angle_rad)
    values = {"x": x, "y": y, "phi": phi, "sxx": sxx, "sxy": sxy, "syy": syy}
    return {f"{system.name}_{key}{suffix}": value for key, value in values.items()}


def refuse_singular(ctx: StageContext, block: dict[str, np.ndarray], offset: int, suffix: str = "") -> None:
    """Raise NumericalError at the first sample where a system's Sigma_i is singular.

    The rule is :func:`plpipe.core.fusion.singular_samples`; the message names
    the system, the sample (counted over the whole log) and its time.
    """
    for system in ctx.config.systems:
        entries = [block[f"{system.name}_{key}{suffix}"] for key in COVARIANCE_KEYS]
        bad = np.flatnonzero(singular_samples(*entries))
        if bad.size:
            i = int(bad[0])
            raise NumericalError(
                f"resolution covariance is singular (chain at a singular posture) at sample {offset + i}, "
                f"t = {block['t'][i]:.6g} s; fusion needs every chain away from singular postures",
                file=ctx.config.path,
                where=f"system {system.name}",
            )


def fuse_block(ctx: StageContext, block: dict[str, np.ndarray], offset: int, suffix: str = "") -> dict[str, np.ndarray]:
    """MLE of one block of per-system columns (``<system>_x<suffix>``, ...) as ``mle_*<suffix>``.

    A singular Sigma_i is reported as :func:`refuse_singular` words it (system,
    sample over the whole log, time); fuse_mle's own checks find it first, so
    the block's covariances are scanned for it only when fusion fails.
    """
    systems = ctx.config.systems
    stacks = {f: [block[f"{s.name}_{f}{suffix}"] for s in systems] for f in FUSED_FIELDS}
    try:
        fused = fuse_mle(**stacks, weights=[s.weight for s in systems], names=[s.name for s in systems])
    except PlpipeError:
        refuse_singular(ctx, block, offset, suffix)  # the stage's message when a Sigma_i is singular
        raise
    return {f"mle_{f}{suffix}": getattr(fused, f) for f in FUSED_FIELDS}


def numbered(blocks: Iterator[dict[str, np.ndarray]]) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    """Pair each block with the index of its first sample in the whole log."""
    offset = 0
    for block in blocks:
        yield offset, block
        offset += block["t"].size


def upstream_provenance(path: Path) -> dict[str, Any]:
    """The provenance document of an earlier stage's table."""
    return read_metadata(path).get("provenance", {})
