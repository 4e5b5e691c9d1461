"""Stage ``bias``: RLS joint-angle biases and bias-corrected positions (Eq. 32-36).

``processed/<experiment>/bias.parquet``: ``t``, ``<system>_bias<j>`` [rad],
``<system>_x_corr``, ``<system>_y_corr``, ``mle_x_corr``, ``mle_y_corr`` [m]
and the fused covariance ``mle_s(xx|xy|yy)_corr`` [m^2]. The file metadata
holds the RLS settings that ran (``rls``) and the diagnostics.

The recursion is core's :class:`~plpipe.core.rls.RlsStream`: this stage
feeds it the blocks of ingest.parquet with their regressors, corrects each
block it hands back and writes it. Online mode corrects sample n with
Theta_n; offline mode runs the recursion over the whole log first and
corrects every sample with Theta_N.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.kinematics import pose_and_jacobian
from plpipe.core.rls import UPDATE_BLOCK_SAMPLES, RlsStream, bias_regressors, prior_variances, split_unknowns
from plpipe.core.tiles import tiles
from plpipe.io.columns import bias_columns, fuse_block, numbered, pose_columns, theta_matrix, upstream_provenance
from plpipe.io.experiment import StageContext
from plpipe.io.overlap import read_ahead
from plpipe.io.parquet import iter_chunks, read_metadata, row_count, write_chunks
from plpipe.stages import ingest

NAME = "bias"
OUTPUT = "bias.parquet"
TABLE = "bias"
REGRESSOR_ROWS = UPDATE_BLOCK_SAMPLES  # [1] samples whose regressors H (n, q, p) are built at once: one engine call
BLOCK_ROWS = 131_072  # [1] rows per block: the RLS of the next block overlaps the correction of this one

Block = tuple[int, dict[str, np.ndarray]]  # (index of its first sample in the log, columns of ingest.parquet)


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


def recorded_rls(ctx: StageContext) -> dict[str, Any]:
    """The settings that computed bias.parquet, as its metadata records them (without P_0)."""
    return {key: value for key, value in read_metadata(ctx.processed / OUTPUT)["rls"].items() if key != "p0"}


def _wanted(ctx: StageContext) -> list[str]:
    return ["t"] + [c for s in ctx.config.systems for c in s.theta_columns()]


def _blocks(ctx: StageContext) -> Iterator[Block]:
    """ingest.parquet's angles in blocks of BLOCK_ROWS."""
    return numbered(iter_chunks(ctx.processed / ingest.OUTPUT, _wanted(ctx), BLOCK_ROWS))


class _Regressors:
    """H and z of Eq. 32 at the measured angles, REGRESSOR_ROWS samples at a time (never a whole block's H).

    One H is written over part after part: the recursion is done with a
    part before it asks for the next, and a fresh H of 65536 samples costs
    its page faults and zeroing every time.
    """

    def __init__(self, ctx: StageContext) -> None:
        self.ctx = ctx
        self.memory: np.ndarray | None = None  # the last part's H, samples last

    def __call__(self, block: Block) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        _, columns = block
        jacobians, points = [], []
        for system in self.ctx.config.systems:
            x, y, _, jacobian = pose_and_jacobian(theta_matrix(system, columns), system.links_m, system.base_m, system.base_angle_rad)
            jacobians.append(jacobian)
            points.append(np.stack([x, y], axis=1))
        for part in tiles(columns["t"].size, REGRESSOR_ROWS):
            samples = jacobians[0][part].shape[0]
            reuse = self.memory if self.memory is not None and self.memory.shape[-1] == samples else None
            H, z = bias_regressors([j[part] for j in jacobians], [x[part] for x in points], out=reuse)
            self.memory = H.transpose(1, 2, 0)
            yield H, z


def _corrected(ctx: StageContext, block: Block, theta_bias: np.ndarray) -> dict[str, np.ndarray]:
    """Corrected angles (Eq. 35) through FK, Sigma_i and the MLE again; the columns of bias.parquet."""
    systems = ctx.config.systems
    offset, columns = block
    theta_bias = np.broadcast_to(theta_bias, (columns["t"].size, theta_bias.shape[-1]))  # offline: one row for all
    poses = {}
    for system, dtheta in zip(systems, split_unknowns(theta_bias, [s.n_joints for s in systems])):
        corrected = theta_matrix(system, columns, offsets=dtheta)  # theta + dtheta  (Eq. 35)
        poses.update(pose_columns(system, corrected, suffix="_corr"))
    fused = fuse_block(ctx, {"t": columns["t"], **poses}, offset, suffix="_corr")
    kept = {f"{s.name}_{q}_corr": poses[f"{s.name}_{q}_corr"] for s in systems for q in ("x", "y")}
    return {"t": columns["t"], **dict(zip(bias_columns(ctx.config), theta_bias.T)), **kept, **fused}


def _metadata(ctx: StageContext, stream: RlsStream[Block]) -> dict[str, Any]:
    """Provenance, the settings that ran (``kernel``: the FAST engine's, or None) and the diagnostics of the final state."""
    kernel = stream.kernel
    settings = {"lambda": stream.forgetting_factor, "mode": stream.mode.value, "engine": stream.engine.value}
    return {
        "provenance": upstream_provenance(ctx.processed / ingest.OUTPUT),
        "rls": {**settings, "kernel": kernel and kernel.value, "p0": stream.state.prior_variance.tolist()},
        "diagnostics": stream.diagnostics(labels=bias_columns(ctx.config)).to_dict(),
    }


def rls_stream(ctx: StageContext) -> RlsStream[Block]:
    """The RLS over ingest.parquet's blocks with the settings in force (iterate it once)."""
    rls = ctx.rls
    samples = int(read_metadata(ctx.processed / ingest.OUTPUT).get("samples", 0))
    return RlsStream(
        lambda: _blocks(ctx), _Regressors(ctx),
        rls.forgetting_factor, prior_variance(ctx), rls.mode, rls.engine, samples,
    )


def corrected_blocks(ctx: StageContext, stream: RlsStream[Block]) -> Iterator[dict[str, np.ndarray]]:
    """The columns of bias.parquet block by block, as ``stream`` estimates the biases.

    The next block's recursion (or, offline, its reading) runs in a thread
    while this one is corrected. The check stage's leave-one-out estimate
    calls this with fewer systems in ``ctx``.
    """
    return (_corrected(ctx, block, bias) for block, bias in read_ahead(stream))


def run(ctx: StageContext) -> Path:
    """Estimate the biases, correct every sample and write bias.parquet; return its path."""
    stream = rls_stream(ctx)
    target = ctx.processed / OUTPUT
    rows = row_count(ctx.processed / ingest.OUTPUT)
    write_chunks(target, corrected_blocks(ctx, stream), TABLE, lambda: _metadata(ctx, stream), rows)  # metadata: final state
    return target
