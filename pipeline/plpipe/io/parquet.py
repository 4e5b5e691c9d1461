"""Parquet tables of the processed folder: atomic writes, units and provenance metadata.

Each column carries its unit in the Arrow field metadata (key ``unit``);
the file metadata key ``plpipe`` holds a JSON document (provenance and any
stage diagnostics).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from plpipe.errors import InputError
from plpipe.io.arrow_numpy import column_values, float_array
from plpipe.io.atomic import atomic_path
from plpipe.io.contract import table_units
from plpipe.io.held import Collector, held_chunks
from plpipe.io.lazy import lazy_module
from plpipe.io.overlap import InOrder, WriteBehind
from plpipe.io.provenance import remember_sha256

pa = lazy_module("pyarrow")
pq = lazy_module("pyarrow.parquet")

if TYPE_CHECKING:
    import pandas as pd

METADATA_KEY = b"plpipe"
# floats: byte-stream split, then LZ4 (raw): files 5 % larger than with zstd level 1, written 1.3x and decoded
# 4x as fast (every stage reads the one before; measured at 1M rows, docs/performance.md)
WRITE_OPTIONS = {"compression": "lz4", "use_dictionary": False, "use_byte_stream_split": True}


def _schema(names: list[str], units: Mapping[str, str]) -> pa.Schema:
    """Float columns without nulls (missing values are NaN): Parquet then stores no definition levels, decoded 1.5-2x as fast."""
    return pa.schema([pa.field(name, pa.float64(), nullable=False, metadata={"unit": units.get(name, "")}) for name in names])


def _batch(schema: pa.Schema, columns: Mapping[str, np.ndarray]) -> pa.RecordBatch:
    arrays = [float_array(columns[name]) for name in schema.names]  # not pa.array: it imports pandas
    return pa.RecordBatch.from_arrays(arrays, schema=schema)


def write_chunks(
    path: str | Path,
    chunks: Iterable[Mapping[str, np.ndarray]],
    table: str,
    metadata: Mapping[str, Any] | Callable[[], Mapping[str, Any]],
    rows: int | None = None,
) -> None:
    """Write float columns to Parquet atomically, one row group per chunk.

    Parameters
    ----------
    path : str or Path
        Target file; written to a temporary file, then renamed into place.
    chunks : iterable of mappings of str to ndarray, shape (m,)
        Consecutive row blocks, each mapping column name to values; the first
        chunk fixes the column order. A chunk's arrays are never written to
        once yielded: they are encoded in the background, and held for the
        later stages of the run (:mod:`plpipe.io.held`).
    table : str
        Name of the table contract in ``schemas/`` (``"positions"``); it
        gives every column's unit and refuses columns it does not know.
    metadata : mapping, or callable returning one
        JSON-serialisable document stored under the file metadata key
        ``plpipe``; a callable is called after the last chunk (while that
        chunk is written), so a stage can store what it learnt while
        streaming (diagnostics, sample counts, coverage).
    rows : int, optional
        Most rows the chunks will hold, when known in advance: a table known
        to fit is held for the later stages of a run (:mod:`plpipe.io.held`).

    Notes
    -----
    Each chunk is encoded, compressed and flushed to disk in a background
    thread while the next one is computed (Arrow releases the GIL), at most
    one write in flight; a failed write is raised here, and a failing
    producer leaves no file behind.
    """
    held = Collector(path, rows)  # the blocks as written, for the later stages of this run (plpipe.io.held)
    with (
        atomic_path(path, overwrite=True) as tmp,
        open(tmp, "r+b", buffering=0) as sink,  # maybe over an old version
        InOrder("sha256") as hasher,
    ):
        hashing = _HashingSink(sink, hasher)
        flush = os.open(tmp, os.O_RDONLY)  # any descriptor of the file: fdatasync on it flushes the file's pages
        writer = None
        try:
            with InOrder("fdatasync", waiting=2) as syncer, WriteBehind("parquet-writer") as behind:  # left in this order
                for chunk in chunks:
                    if writer is None:
                        schema = _schema(list(chunk), table_units(table, chunk))
                        writer = pq.ParquetWriter(hashing, schema, **WRITE_OPTIONS)
                    batch = _batch(schema, chunk)
                    if held.enabled:  # a table that is not held (a long log's) costs nothing here
                        held.add({name: column_values(column) for name, column in zip(schema.names, batch.columns)})
                    behind.submit(_write_and_flush, writer, batch, partial(syncer.call, os.fdatasync, flush))
                if writer is None:
                    raise ValueError("write_chunks needs at least one chunk")
                document = metadata() if callable(metadata) else metadata  # while the last row group is written
            writer.add_key_value_metadata({METADATA_KEY: json.dumps(document, sort_keys=True, allow_nan=False)})
        finally:
            if writer is not None:
                writer.close()
            os.close(flush)
        sink.truncate(hashing.position)  # the end of what an old version held beyond
    remember_sha256(path, hashing.digest.hexdigest())  # complete once the hasher's block is left; the record stamps it unread
    held.keep(path)


class _HashingSink:
    """A binary file that hashes (SHA-256) every byte written through it; Parquet writes its files front to back.

    The hashing runs in a thread of its own (``hasher``), off the writer's:
    Arrow hands each piece over as ``bytes``, which nothing changes later.
    """

    def __init__(self, file: Any, hasher: InOrder) -> None:
        self.file, self.digest, self.position, self.closed = file, hashlib.sha256(), 0, False
        self.hasher = hasher

    def write(self, data: bytes) -> int:
        self.hasher.call(self.digest.update, bytes(data))  # a copy only if Arrow ever hands over a view
        self.position += len(data)
        return self.file.write(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        self.closed = True


def _write_and_flush(writer: pq.ParquetWriter, batch: pa.RecordBatch, flush: Callable[[], None]) -> None:
    """Write one row group, then have the file's pages pushed to disk while the next ones are encoded.

    ``flush`` queues an fdatasync in a thread of its own (the writer goes on
    encoding meanwhile); the fsync before the rename in
    :func:`plpipe.io.atomic.atomic_path` then has little left to wait for.
    """
    writer.write_batch(batch)
    flush()


def write_table(path: str | Path, columns: Mapping[str, np.ndarray], table: str, metadata: Mapping[str, Any]) -> None:
    """Write one block of float columns to Parquet atomically (see :func:`write_chunks`)."""
    write_chunks(path, [columns], table, metadata)


def unreadable(path: str | Path, error: Exception) -> InputError:
    """The error for a processed table Arrow or the OS cannot read: it names the file and says what to do."""
    return InputError(f"cannot read processed table (run the earlier stage again): {error}", path)


def _exact_batches(handle: pq.ParquetFile, columns: list[str], rows: int) -> Iterator[pa.RecordBatch]:
    """Batches of exactly ``rows`` rows (the last one shorter), whatever the file's row groups."""
    pending: list[pa.RecordBatch] = []
    held = 0
    for batch in handle.iter_batches(batch_size=rows, columns=columns):
        pending.append(batch)
        held += batch.num_rows
        while held >= rows:
            table = pa.Table.from_batches(pending)
            yield table.slice(0, rows).combine_chunks().to_batches()[0]
            rest = table.slice(rows)
            pending, held = rest.combine_chunks().to_batches() if rest.num_rows else [], rest.num_rows
    if held:
        yield pa.Table.from_batches(pending).combine_chunks().to_batches()[0]


def iter_chunks(path: str | Path, columns: list[str], rows: int) -> Iterator[dict[str, np.ndarray]]:
    """Read the named columns of a processed table in blocks of exactly ``rows`` rows (the last shorter).

    Tables of one experiment have the same rows in the same order, so their
    chunks line up and can be zipped. A table this process has just written
    is served from memory when it is held (:mod:`plpipe.io.held`).
    """
    held = held_chunks(path, columns, rows)
    if held is not None:
        yield from held
        return
    try:
        handle = pq.ParquetFile(path)
        _check_columns(path, handle.schema_arrow.names, columns)
        for batch in _exact_batches(handle, columns, rows):
            yield {name: column_values(batch.column(name)) for name in columns}  # read-only views where possible
    except (pa.ArrowException, OSError) as exc:
        raise unreadable(path, exc) from None


def _check_columns(path: str | Path, present: list[str], wanted: list[str]) -> None:
    missing = [c for c in wanted if c not in present]
    if missing:
        raise InputError("column missing from processed table (run the earlier stage again)", path, missing[0])


READ_CHUNK_ROWS = 1 << 20  # rows per chunk when filling whole columns


def read_table_columns(
    path: str | Path, columns: list[str], rows: int | None = None, single_precision: Collection[str] = ()
) -> dict[str, np.ndarray]:
    """Whole columns of a processed table as numpy arrays; those in ``single_precision`` as float32.

    The columns are filled chunk by chunk into preallocated arrays, so Arrow
    never holds a second copy of the whole table (float32 halves the memory
    of a long log where full precision is not needed: drawing).

    Parameters
    ----------
    path : str or Path
        The table.
    columns : list of str
        Columns to read.
    rows : int, optional
        Rows the table must have (it lines up with the other tables of the
        experiment); default: whatever it has.

    Raises
    ------
    InputError
        A column is missing, the file is unreadable, or ``rows`` does not match.
    """
    if rows is None:
        rows = row_count(path)
    out = {name: np.empty(rows, np.float32 if name in single_precision else np.float64) for name in columns}
    filled = 0
    for chunk in iter_chunks(path, columns, READ_CHUNK_ROWS):
        size = len(chunk[columns[0]])
        if filled + size > rows:
            raise InputError(f"more than the {rows} rows of the other tables (run the earlier stages again)", path)
        for name in columns:
            out[name][filled : filled + size] = chunk[name]
        filled += size
    if filled != rows:
        raise InputError(f"{filled} rows, not the {rows} of the other tables (run the earlier stages again)", path)
    return out


def read_table(path: str | Path, columns: list[str] | None = None, single_precision: Collection[str] = ()) -> pd.DataFrame:
    """A processed table (only ``columns`` when given) as a pandas DataFrame, for analysis (see :func:`read_table_columns`)."""
    import pandas as pd  # the pipeline itself never needs pandas: kept out of its start-up

    if columns is None:
        try:
            columns = pq.read_schema(path).names
        except (pa.ArrowException, OSError) as exc:
            raise unreadable(path, exc) from None
    return pd.DataFrame(read_table_columns(path, columns, single_precision=single_precision), copy=False)


def row_count(path: str | Path) -> int:
    """Number of rows of a processed table (from its footer)."""
    try:
        return pq.read_metadata(path).num_rows
    except (pa.ArrowException, OSError) as exc:
        raise unreadable(path, exc) from None


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The ``plpipe`` metadata document of a processed table."""
    try:
        raw = pq.read_metadata(path).metadata or {}
    except (pa.ArrowException, OSError) as exc:
        raise unreadable(path, exc) from None
    return json.loads(raw.get(METADATA_KEY, b"{}"))


def column_units(path: str | Path) -> dict[str, str]:
    """The unit of every column of a processed table."""
    schema = pq.read_schema(path)
    return {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}


def read_rows(path: str | Path, columns: list[str], start: int, stop: int) -> dict[str, np.ndarray]:
    """Rows ``start`` to ``stop - 1`` of the named columns, reading only the row groups that hold them.

    Raises
    ------
    InputError
        A column is missing, the file is unreadable or the rows are not all in it.
    """
    try:
        handle = pq.ParquetFile(path)
        _check_columns(path, handle.schema_arrow.names, columns)
        ends = np.cumsum([handle.metadata.row_group(g).num_rows for g in range(handle.num_row_groups)])
        if not 0 <= start < stop <= (int(ends[-1]) if ends.size else 0):
            raise InputError(f"rows {start} to {stop} are not all in the table (run the earlier stages again)", path)
        first, last = (int(np.searchsorted(ends, row, side="right")) for row in (start, stop - 1))  # row groups
        offset = int(ends[first - 1]) if first else 0
        table = handle.read_row_groups(range(first, last + 1), columns=columns).slice(start - offset, stop - start)
        return {name: column_values(table.column(name)) for name in columns}
    except (pa.ArrowException, OSError) as exc:
        raise unreadable(path, exc) from None
