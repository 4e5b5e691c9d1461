"""Reading one experiment's processed folder into :class:`ReportInputs`.

The report stage reads it with the experiment's config at hand
(:mod:`plpipe.stages.report`); ``plpipe export --figures`` reads it from the
processed folder alone (:func:`inputs_from_processed`): the systems come
from check.json, the bias columns from bias.parquet's schema and the RLS
settings from its metadata. A processed folder holds no truth, metadata nor
display labels, so those figures are left out or names shown as written.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
from plpipe.errors import InputError
from plpipe.io.parquet import read_metadata, read_table_columns
from plpipe.report.export import read_check
from plpipe.report.inputs import COVARIANCE, Columns, ReportInputs
from plpipe.report.style import MLE

FULL_PRECISION_SAMPLES = 2_000_000  # above this, the report reads single precision (plenty to draw: 3e-8 relative)


@dataclass(frozen=True)
class ProcessedFiles:
    """The files of one experiment's processed folder that the report reads."""

    ingest: Path
    positions: Path
    fused: Path
    bias: Path
    check: Path


def read_frames(
    files: ProcessedFiles, systems: Sequence[str], bias_columns: Sequence[str], samples: int
) -> dict[str, Columns]:
    """Only the columns the report draws; on long logs everything but time in single precision.

    Returns
    -------
    dict
        ``ingest``, ``positions``, ``fused`` and ``bias`` column mappings
        (see :class:`ReportInputs`), each ``samples`` rows long.
    """
    wanted = {  # the report's time axis comes from positions: the other tables' rows line up with it
        "ingest": (files.ingest, ["yr_lo", "yr_hi"]),
        "positions": (files.positions, ["t"] + [f"{n}_{q}" for n in systems for q in ("x", "y", *COVARIANCE)]),
        "fused": (files.fused, [f"{MLE}_{q}" for q in ("x", "y", *COVARIANCE)]),
        "bias": (files.bias, [*bias_columns] + [f"{n}_{q}_corr" for n in [*systems, MLE] for q in ("x", "y")]),
    }
    frames = {}
    for key, (path, columns) in wanted.items():
        single = [c for c in columns if c != "t"] if samples > FULL_PRECISION_SAMPLES else []
        frames[key] = read_table_columns(path, columns, samples, single)
    return frames


def logged_samples(files: ProcessedFiles) -> int:
    """Rows of the experiment's tables, as ingest recorded them."""
    return int(read_metadata(files.ingest).get("samples", 0))


def _bias_columns_in_schema(path: Path, systems: Sequence[str]) -> list[str]:
    """``<system>_bias<j>`` columns of bias.parquet, system by system, by joint number."""
    try:
        names = pq.read_schema(path).names
    except (OSError, ValueError) as error:
        raise InputError(f"cannot read processed table (run the bias stage again): {error}", path) from None
    found = []
    for system in systems:
        pattern = re.compile(rf"{re.escape(system)}_bias(\d+)")
        joints = {int(m.group(1)): name for name in names if (m := pattern.fullmatch(name))}
        found += [joints[j] for j in sorted(joints)]
    return found


def inputs_from_processed(files: ProcessedFiles) -> ReportInputs:
    """Everything the report's figures need, from one processed folder alone.

    Raises
    ------
    InputError
        A file is missing or unreadable, or the tables do not line up.
    """
    check = read_check(files.check)
    systems_entry = check.get("systems")
    if not isinstance(systems_entry, Mapping):
        raise InputError("check results list no systems", files.check, "systems")
    systems = [name for name in systems_entry if name != MLE]
    bias_meta = read_metadata(files.bias)
    rls: Mapping[str, Any] = bias_meta.get("rls") or {}
    provenance = {**bias_meta.get("provenance", {}), **{k: rls[k] for k in ("lambda", "mode", "engine") if k in rls}}
    return ReportInputs(
        check=check,
        provenance=provenance,
        rls_diagnostics=bias_meta.get("diagnostics", {}),
        **read_frames(files, systems, _bias_columns_in_schema(files.bias, systems), logged_samples(files)),
    )
