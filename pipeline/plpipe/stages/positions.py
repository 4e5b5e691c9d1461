"""Stage ``positions``: joint angles -> every system's end-effector and Sigma_i.

``processed/<experiment>/positions.parquet``: ``t``, ``<system>_x``,
``<system>_y``, ``<system>_phi``, ``<system>_sxx``, ``<system>_sxy``,
``<system>_syy`` (Eq. 1-5).
"""

from __future__ import annotations

from pathlib import Path

from plpipe.io.columns import CHUNK_ROWS, pose_columns, theta_matrix, upstream_provenance
from plpipe.io.experiment import StageContext
from plpipe.io.parquet import iter_chunks, row_count, write_chunks
from plpipe.stages import ingest

NAME = "positions"
OUTPUT = "positions.parquet"


def inputs(ctx: StageContext) -> list[Path]:
    """The files this stage reads."""
    return [ctx.processed / ingest.OUTPUT]


def outputs(ctx: StageContext) -> list[Path]:
    """The files this stage writes."""
    return [ctx.processed / OUTPUT]


def params(ctx: StageContext) -> list[dict]:
    """The settings of experiment.toml this stage uses."""
    return ctx.geometry_params()


def run(ctx: StageContext) -> Path:
    """Compute positions.parquet from ingest.parquet; return its path."""
    source = ctx.processed / ingest.OUTPUT
    wanted = ["t"] + [c for s in ctx.config.systems for c in s.theta_columns()]

    def blocks():
        for block in iter_chunks(source, wanted, CHUNK_ROWS):
            out = {"t": block["t"]}
            for system in ctx.config.systems:
                out.update(pose_columns(system, theta_matrix(system, block)))
            yield out

    meta = {"provenance": upstream_provenance(source)}
    target = ctx.processed / OUTPUT
    write_chunks(target, blocks(), NAME, meta, rows=row_count(source))
    return target
