"""Stage ``fuse``: positions -> the maximum-likelihood estimate (Eq. 11-12).

``processed/<experiment>/fused.parquet``: ``t``, ``mle_x``, ``mle_y``,
``mle_sxx``, ``mle_sxy``, ``mle_syy``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plpipe.core.fusion import fuse_mle
from plpipe.errors import PlpipeError
from plpipe.io.parquet import iter_chunks, write_chunks
from plpipe.stages import positions
from plpipe.stages.background import prefetched
from plpipe.stages.context import StageContext
from plpipe.stages.tables import CHUNK_ROWS, numbered, refuse_singular, upstream_provenance

NAME = "fuse"
OUTPUT = "fused.parquet"
TABLE = "fused"
FIELDS = ("x", "y", "sxx", "sxy", "syy")


def fuse_block(ctx: StageContext, block: dict[str, np.ndarray], offset: int, suffix: str = "") -> dict[str, np.ndarray]:
    """MLE of one block of per-system columns (``<system>_x<suffix>``, ...) as ``mle_*<suffix>``.

    A singular Sigma_i is reported as :func:`refuse_singular` words it (system,
    sample over the whole log, time); fuse_mle's own checks find it first, so
    the block's covariances are scanned for it only when fusion fails.
    """
    systems = ctx.config.systems
    stacks = {f: [block[f"{s.name}_{f}{suffix}"] for s in systems] for f in FIELDS}
    try:
        fused = fuse_mle(**stacks, weights=[s.weight for s in systems], names=[s.name for s in systems])
    except PlpipeError:
        refuse_singular(ctx, block, offset, suffix)  # the stage's message when a Sigma_i is singular
        raise
    return {f"mle_{f}{suffix}": getattr(fused, f) for f in FIELDS}


def inputs(ctx: StageContext) -> list[Path]:
    """The files this stage reads."""
    return [ctx.processed / positions.OUTPUT]


def outputs(ctx: StageContext) -> list[Path]:
    """The files this stage writes."""
    return [ctx.processed / OUTPUT]


def params(ctx: StageContext) -> dict:
    """The settings of experiment.toml this stage uses."""
    return {s.name: s.weight for s in ctx.config.systems}


def run(ctx: StageContext) -> Path:
    """Compute fused.parquet from positions.parquet; return its path."""
    source = ctx.processed / positions.OUTPUT
    wanted = ["t"] + [f"{s.name}_{f}" for s in ctx.config.systems for f in FIELDS]

    def blocks():
        for offset, block in prefetched(numbered(iter_chunks(source, wanted, CHUNK_ROWS))):  # next block read meanwhile
            yield {"t": block["t"], **fuse_block(ctx, block, offset)}

    weights = {s.name: s.weight for s in ctx.config.systems}
    meta = {"provenance": upstream_provenance(source), "weights": weights}
    target = ctx.processed / OUTPUT
    write_chunks(target, blocks(), TABLE, meta)
    return target
