"""Stage ``fuse``: positions -> the maximum-likelihood estimate (Eq. 11-12).

``processed/<experiment>/fused.parquet``: ``t``, ``mle_x``, ``mle_y``,
``mle_sxx``, ``mle_sxy``, ``mle_syy``.
"""

from __future__ import annotations

from pathlib import Path

from plpipe.io.columns import CHUNK_ROWS, FUSED_FIELDS, fuse_block, numbered, upstream_provenance
from plpipe.io.experiment import StageContext
from plpipe.io.overlap import read_ahead
from plpipe.io.parquet import iter_chunks, row_count, write_chunks
from plpipe.stages import positions

NAME = "fuse"
OUTPUT = "fused.parquet"
TABLE = "fused"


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
    wanted = ["t"] + [f"{s.name}_{f}" for s in ctx.config.systems for f in FUSED_FIELDS]

    def blocks():
        for offset, block in read_ahead(numbered(iter_chunks(source, wanted, CHUNK_ROWS))):  # next block read meanwhile
            yield {"t": block["t"], **fuse_block(ctx, block, offset)}

    weights = {s.name: s.weight for s in ctx.config.systems}
    meta = {"provenance": upstream_provenance(source), "weights": weights}
    target = ctx.processed / OUTPUT
    write_chunks(target, blocks(), TABLE, meta, rows=row_count(source))
    return target
