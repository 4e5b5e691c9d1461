"""Reading one experiment's processed folder into the report's :class:`~plpipe.report.digest.ReportDigest`.

The tables are read block by block (:class:`TableSource`: the tables of an
experiment line up row for row, so their blocks are zipped), never whole.
The report stage reads them with the experiment's config at hand
(:mod:`plpipe.stages.report`); ``plpipe export --figures`` reads them from the
processed folder alone (:func:`inputs_from_processed`): the systems come
from check.json, the bias columns from bias.parquet's schema and the RLS
settings from its metadata. A processed folder holds no truth, metadata nor
display labels, so those figures are left out or names shown as written.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
from plpipe.errors import InputError
from plpipe.io.columns import CHUNK_ROWS
from plpipe.io.parquet import iter_chunks, read_metadata, read_rows
from plpipe.report.digest import TRUE_X, TRUE_Y, ReportDigest, TableDigest, digest_tables, with_documents
from plpipe.report.export import read_check
from plpipe.report.inputs import COVARIANCE, ReportDocuments, bias_columns_by_system
from plpipe.report.style import MLE
from plpipe.report.truth import TruthCursor

TRUE_T = "true_t"  # the truth's own time column, compared with the samples' block by block


class Stopped(Exception):
    """A :class:`TableSource` was told to stop: nobody waits for what it is read into."""


@dataclass(frozen=True)
class ProcessedFiles:
    """The files of one experiment's processed folder that the report reads."""

    ingest: Path
    positions: Path
    fused: Path
    bias: Path
    check: Path


def column_files(files: ProcessedFiles, systems: Sequence[str], bias_columns: Sequence[str]) -> dict[str, tuple[Path, str]]:
    """Where every column the report reads lives: ``name -> (file, column in it)``."""
    located = {"t": (files.positions, "t"), "yr_lo": (files.ingest, "yr_lo"), "yr_hi": (files.ingest, "yr_hi")}
    for name in (*systems, MLE):
        table = files.fused if name == MLE else files.positions
        located.update({f"{name}_{q}": (table, f"{name}_{q}") for q in ("x", "y", *COVARIANCE)})
        located.update({f"{name}_{q}_corr": (files.bias, f"{name}_{q}_corr") for q in ("x", "y")})
    located.update({c: (files.bias, c) for c in bias_columns})
    return located


@dataclass(frozen=True)
class TruthFile:
    """``truth.parquet`` of a simulated experiment, as the true position at the sample times.

    Where it holds a row per sample (``aligned``) its rows are read block by
    block with the tables and used as they are where their times are the
    samples'; elsewhere (other times, another length) it is interpolated,
    read once in order beside the tables (:class:`plpipe.report.truth.TruthCursor`).
    """

    path: Path
    aligned: bool
    block_rows: int = CHUNK_ROWS

    def cursor(self) -> TruthCursor:
        """A fresh interpolating cursor over the file, for one pass over the samples."""
        return TruthCursor(iter_chunks(self.path, ["t", "x", "y"], self.block_rows))

    def on_samples(self, cursor: TruthCursor, block: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """True x, y at the block's sample times [m] (``block`` holds the truth's own rows when aligned)."""
        if self.aligned and np.array_equal(block[TRUE_T], block["t"]):
            return block[TRUE_X], block[TRUE_Y]
        try:
            return cursor.at(block["t"])
        except InputError as error:
            raise InputError(error.message, self.path, error.where) from None


@dataclass(frozen=True)
class TableSource:
    """The processed tables as a :class:`~plpipe.report.path_view.Source`: zipped blocks, or a slice of rows.

    Attributes
    ----------
    located : mapping of str to (Path, str)
        File and column of every column name (:func:`column_files`).
    samples : int
        Rows of every table.
    truth : TruthFile or None
        Gives the columns ``true_x``, ``true_y`` when present.
    block_rows : int
        Rows per block.
    """

    located: Mapping[str, tuple[Path, str]]
    samples: int
    truth: TruthFile | None = None
    block_rows: int = CHUNK_ROWS
    stop: threading.Event | None = None  # once set, the next block raises Stopped (a reading nobody waits for)

    def _by_file(self, columns: Sequence[str]) -> dict[Path, list[tuple[str, str]]]:
        located = dict(self.located)
        if self.truth is not None and self.truth.aligned:
            located.update({TRUE_T: (self.truth.path, "t"), TRUE_X: (self.truth.path, "x"), TRUE_Y: (self.truth.path, "y")})
        wanted = [c for c in columns if c not in (TRUE_X, TRUE_Y)]
        if len(wanted) < len(columns):  # the truth at the sample times: from its own rows when aligned
            wanted += ["t", *([TRUE_T, TRUE_X, TRUE_Y] if TRUE_X in located else [])]
        grouped: dict[Path, list[tuple[str, str]]] = {}
        for name in dict.fromkeys(wanted):
            path, column = located[name]
            grouped.setdefault(path, []).append((name, column))
        return grouped

    def _named(self, parts: Sequence[Mapping[str, np.ndarray]], grouped: dict[Path, list[tuple[str, str]]],
               truth: TruthCursor | None) -> dict[str, np.ndarray]:
        block = {name: part[column] for part, pairs in zip(parts, grouped.values()) for name, column in pairs}
        if len({values.size for values in block.values()}) > 1:
            raise InputError("the processed tables differ in length (run the earlier stages again)", next(iter(grouped)))
        if truth is not None and self.truth is not None:
            block[TRUE_X], block[TRUE_Y] = self.truth.on_samples(truth, block)
        return block

    def _truth_cursor(self, columns: Sequence[str]) -> TruthCursor | None:
        return self.truth.cursor() if self.truth is not None and TRUE_X in columns else None

    def blocks(self, columns: Sequence[str]) -> Iterator[dict[str, np.ndarray]]:
        """Consecutive blocks of the columns, the tables zipped row for row."""
        grouped = self._by_file(columns)
        streams = [iter_chunks(path, [c for _, c in pairs], self.block_rows) for path, pairs in grouped.items()]
        truth = self._truth_cursor(columns)
        try:
            for parts in zip(*streams, strict=True):
                if self.stop is not None and self.stop.is_set():
                    raise Stopped
                yield self._named(parts, grouped, truth)  # blocks of one length, or an InputError
        except ValueError:  # zip: one table ended blocks before the others
            raise InputError("the processed tables differ in length (run the earlier stages again)",
                             next(iter(grouped))) from None

    def rows(self, columns: Sequence[str], start: int, stop: int) -> dict[str, np.ndarray]:
        """Rows ``start`` to ``stop - 1`` of the columns, from the row groups that hold them."""
        grouped = self._by_file(columns)
        parts = [read_rows(path, [c for _, c in pairs], start, stop) for path, pairs in grouped.items()]
        return self._named(parts, grouped, self._truth_cursor(columns))


def truth_file(path: Path, samples: int) -> TruthFile | None:
    """The truth of a simulated experiment at ``path`` if there is one (aligned when it has a row per sample)."""
    if not path.is_file():
        return None
    try:
        rows = pq.read_metadata(path).num_rows
    except (OSError, ValueError) as error:
        raise InputError(f"cannot read the truth: {error}", path) from None
    return TruthFile(path, rows == samples)


def read_digest(files: ProcessedFiles, documents: ReportDocuments, bias_columns: Sequence[str],
                truth: TruthFile | None = None) -> ReportDigest:
    """The report's digest of one processed folder, read block by block.

    Raises
    ------
    InputError
        A file is missing or unreadable, or the tables do not line up.
    """
    return with_documents(documents, read_tables(files, documents.systems, documents.rls_diagnostics, bias_columns, truth))


def read_tables(files: ProcessedFiles, systems: Sequence[str], rls_diagnostics: Mapping[str, Any],
                bias_columns: Sequence[str], truth: TruthFile | None = None,
                stop: threading.Event | None = None) -> TableDigest:
    """The tables' part of the digest (:func:`plpipe.report.digest.digest_tables`), read block by block; check.json unread.

    Raises
    ------
    InputError
        A file is missing or unreadable, or the tables do not line up.
    Stopped
        ``stop`` was set while the tables were read.
    """
    source = TableSource(column_files(files, systems, bias_columns), logged_samples(files), truth, stop=stop)
    return digest_tables(source, systems, rls_diagnostics, bias_columns, truth is not None)


def logged_samples(files: ProcessedFiles) -> int:
    """Rows of the experiment's tables, as ingest recorded them."""
    return int(read_metadata(files.ingest).get("samples", 0))


def _bias_columns_in_schema(path: Path, systems: Sequence[str]) -> list[str]:
    """``<system>_bias<j>`` columns of bias.parquet, system by system, by joint number."""
    try:
        names = pq.read_schema(path).names
    except (OSError, ValueError) as error:
        raise InputError(f"cannot read processed table (run the bias stage again): {error}", path) from None
    return [column for columns in bias_columns_by_system(systems, names).values() for column in columns]


def inputs_from_processed(files: ProcessedFiles) -> ReportDigest:
    """The digest the report's figures are drawn from, from one processed folder alone.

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
    documents = ReportDocuments(check=check, provenance=provenance, rls_diagnostics=bias_meta.get("diagnostics", {}))
    return read_digest(files, documents, _bias_columns_in_schema(files.bias, systems))
