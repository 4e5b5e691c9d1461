"""Stage ``bias``: RLS joint-angle biases and bias-corrected positions (Eq. 32-36).

``processed/<experiment>/bias.parquet``: ``t``, ``<system>_bias<j>`` [rad],
``<system>_x_corr``, ``<system>_y_corr``, ``mle_x_corr``, ``mle_y_corr`` [m]
and the fused covariance ``mle_s(xx|xy|yy)_corr`` [m^2]. The RLS diagnostics
are stored in the file metadata under ``diagnostics``.

Online mode corrects sample n with Theta_n; offline mode runs the recursion
over the whole log first and corrects every sample with Theta_N.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.kinematics import pose_and_jacobian
from plpipe.core.rls import (
    UPDATE_BLOCK_SAMPLES,
    bias_regressors,
    kernel_of,
    prior_variances,
    rls_diagnostics,
    rls_initial_state,
    rls_update,
    split_unknowns,
    trace_stride_for,
)
from plpipe.core.rls_settings import RlsMode
from plpipe.core.tiles import tiles
from plpipe.io.config import RlsConfig
from plpipe.io.columns import bias_columns, fuse_block, numbered, pose_columns, theta_matrix, upstream_provenance
from plpipe.io.experiment import StageContext
from plpipe.io.overlap import prefetched
from plpipe.io.parquet import iter_chunks, read_metadata, write_chunks
from plpipe.stages import ingest

NAME = "bias"
OUTPUT = "bias.parquet"
TABLE = "bias"
REGRESSOR_ROWS = UPDATE_BLOCK_SAMPLES  # [1] samples whose regressors H (n, q, p) are built at once: one engine call
BLOCK_ROWS = 131_072  # [1] rows per block: the RLS of the next block overlaps the correction of this one


def inputs(ctx: StageContext) -> list[Path]:
    """The files this stage reads."""
    return [ctx.processed / ingest.OUTPUT]


def outputs(ctx: StageContext) -> list[Path]:
    """The files this stage writes."""
    return [ctx.processed / OUTPUT]


def params(ctx: StageContext) -> dict[str, Any]:
    """The settings of experiment.toml (and options) this stage uses."""
    return {"rls": ctx.rls_params(), "geometry": ctx.geometry_params()}


def prior_variance(ctx: StageContext) -> np.ndarray:
    """P_0 diagonal: each system's rls_p0 (else [rls] p0), repeated per joint (Eq. 36) [rad^2]."""
    systems = ctx.config.systems
    return prior_variances([ctx.rls.p0 if s.rls_p0 is None else s.rls_p0 for s in systems], [s.n_joints for s in systems])


def rls_provenance(rls: RlsConfig) -> dict[str, Any]:
    """The settings that computed the biases, under their contract names: ``lambda``, ``mode``, ``engine`` and
    ``kernel`` (the FAST engine's implementation, ``compiled`` or ``numpy``; None for filterpy)."""
    kernel = kernel_of(rls.engine)
    return {"lambda": rls.forgetting_factor, "mode": rls.mode.value, "engine": rls.engine.value, "kernel": kernel and kernel.value}


def recorded_rls(ctx: StageContext) -> dict[str, Any]:
    """The settings that computed bias.parquet, as its metadata records them (without P_0)."""
    return {key: value for key, value in read_metadata(ctx.processed / OUTPUT)["rls"].items() if key != "p0"}


def _wanted(ctx: StageContext) -> list[str]:
    return ["t"] + [c for s in ctx.config.systems for c in s.theta_columns()]


def _measured_poses(ctx: StageContext, block: dict[str, np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """J and (x, y) of every system at its measured angles, for the regressors of Eq. 32."""
    jacobians, points = [], []
    for system in ctx.config.systems:
        theta = theta_matrix(system, block)
        x, y, _, jacobian = pose_and_jacobian(theta, system.links_m, system.base_m, system.base_angle_rad)
        jacobians.append(jacobian)
        points.append(np.stack([x, y], axis=1))
    return jacobians, points


def _corrected(ctx: StageContext, block: dict[str, np.ndarray], theta_bias: np.ndarray, offset: int) -> dict[str, np.ndarray]:
    """Corrected angles (Eq. 35) through FK, Sigma_i and the MLE again; the columns of bias.parquet."""
    systems = ctx.config.systems
    theta_bias = np.broadcast_to(theta_bias, (block["t"].size, theta_bias.shape[-1]))  # offline: one row for all
    poses = {}
    for system, dtheta in zip(systems, split_unknowns(theta_bias, [s.n_joints for s in systems])):
        corrected = theta_matrix(system, block, offsets=dtheta)  # theta + dtheta  (Eq. 35)
        poses.update(pose_columns(system, corrected, suffix="_corr"))
    fused = fuse_block(ctx, {"t": block["t"], **poses}, offset, suffix="_corr")
    kept = {f"{s.name}_{q}_corr": poses[f"{s.name}_{q}_corr"] for s in systems for q in ("x", "y")}
    return {"t": block["t"], **dict(zip(bias_columns(ctx.config), theta_bias.T)), **kept, **fused}


def _estimates(ctx: StageContext, source: Path, state: Any) -> Iterator[tuple[int, dict[str, np.ndarray], Any, np.ndarray]]:
    """Run the recursion block by block: (offset, block, state after it, Theta_n of each sample).

    H is built REGRESSOR_ROWS samples at a time, so the (n, q, p) regressors
    of a whole block are never held at once.
    """
    rls = ctx.rls
    for offset, block in numbered(iter_chunks(source, _wanted(ctx), BLOCK_ROWS)):
        jacobians, points = _measured_poses(ctx, block)
        history = []
        for part in tiles(block["t"].size, REGRESSOR_ROWS):
            H, z = bias_regressors([j[part] for j in jacobians], [x[part] for x in points])
            state, theta = rls_update(state, H, z, rls.forgetting_factor, rls.engine)
            history.append(theta)
        yield offset, block, state, np.concatenate(history)


def run(ctx: StageContext) -> Path:
    """Estimate the biases, correct every sample and write bias.parquet; return its path."""
    rls = ctx.rls
    source = ctx.processed / ingest.OUTPUT
    samples = int(read_metadata(source).get("samples", 0))
    state = rls_initial_state(prior_variance(ctx), trace_stride_for(max(samples, 1)))

    def online() -> Iterator[dict[str, np.ndarray]]:
        nonlocal state
        for offset, block, state, theta in prefetched(_estimates(ctx, source, state)):
            yield _corrected(ctx, block, theta, offset)  # sample n corrected with Theta_n

    def offline() -> Iterator[dict[str, np.ndarray]]:
        nonlocal state
        for _, _, state, _ in _estimates(ctx, source, state):
            pass
        for offset, block in prefetched(numbered(iter_chunks(source, _wanted(ctx), BLOCK_ROWS))):
            yield _corrected(ctx, block, state.theta, offset)  # every sample with Theta_N

    def metadata() -> dict[str, Any]:  # called after the last block: the state is final
        diagnostics = rls_diagnostics(state, rls.forgetting_factor, rls.engine, labels=bias_columns(ctx.config))
        return {
            "provenance": upstream_provenance(source),
            "rls": {**rls_provenance(rls), "p0": prior_variance(ctx).tolist()},
            "diagnostics": diagnostics.to_dict(),
        }

    target = ctx.processed / OUTPUT
    blocks = online() if rls.mode is RlsMode.ONLINE else offline()
    write_chunks(target, blocks, TABLE, metadata)
    return target
