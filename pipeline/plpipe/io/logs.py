"""Readers of the raw logs (CSV with a header row, or Parquet), with one-line errors.

Every problem is reported as an :class:`~plpipe.errors.InputError` naming the
file and the column and line (CSV, 1 = header) or row (Parquet, 1 = first).
Only regular files are opened (a FIFO would block forever). CSV header names
are taken without the blanks around them (``t, m1,m2`` names ``m1``); a
column asked for that the file holds twice is an error, as is a value beyond
MAX_LOG_MAGNITUDE or a count that float64 cannot hold exactly. A CSV's
cut-off last line (a logger stopped mid-write) is dropped with a warning.

:func:`open_log` reads a log a block at a time (Parquet: LOG_BLOCK_ROWS rows,
CSV: about CSV_BLOCK_BYTES cut at a line end), with the same checks and
messages as a whole read: rows and lines are counted across blocks, so
memory stays bounded however long the log is. :func:`read_columns` is the
whole log at once, its blocks joined.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np
from plpipe.errors import InputError, plain
from plpipe.io.arrow_numpy import column_values
from plpipe.io.files import regular_file
from plpipe.io.lazy import lazy_module

pa = lazy_module("pyarrow")
pa_csv = lazy_module("pyarrow.csv")
pq = lazy_module("pyarrow.parquet")

if TYPE_CHECKING:
    import pandas as pd

CSV_SUFFIXES = (".csv",)
PARQUET_SUFFIXES = (".parquet", ".pq")
MAX_LOG_MAGNITUDE = 1e150  # [unit of the column] beyond this the square of a value overflows float64
MAX_EXACT_COUNT = 2**53 - 1  # [count] float64 holds every integer up to this exactly, and none that rounds to it
TAIL_BLOCK_BYTES = 65_536  # [byte] read backwards this much at a time to find the start of a CSV's last line
COUNT_BLOCK_BYTES = 1 << 20  # [byte] read this much at a time to count the lines before it
LOG_BLOCK_ROWS = 131_072  # [row] rows of a Parquet log per block (a row group may hold many blocks)
CSV_BLOCK_BYTES = 1 << 20  # [byte] bytes of a CSV log per block, extended to the end of a line (some 20 000 to 40 000 rows)


@dataclass(frozen=True)
class PartialLine:
    """The unterminated, malformed last line of a CSV: a logger stopped while writing it.

    Attributes
    ----------
    start : int
        Byte offset of the line; everything before it is the well-formed part [byte].
    line : int
        Its line number (1 = the header).
    """

    start: int
    line: int

    def warning(self, path: Path) -> str:
        """The plain sentence stored with the outputs."""
        return (
            f"{path}: line {self.line} is incomplete (the log ends in the middle of a line, as when the logger "
            "is stopped while writing) and was dropped"
        )


@dataclass(frozen=True)
class LogBlock:
    """Consecutive rows of a log, each asked column as float64.

    Attributes
    ----------
    start : int
        Index of the block's first row in the log (0 = the first data row).
    values : dict of str to ndarray, shape (m,)
        Every asked column, m >= 1 rows.
    """

    start: int
    values: dict[str, np.ndarray]

    @property
    def rows(self) -> int:
        """m, the rows of the block."""
        return len(next(iter(self.values.values())))


def _last_line_start(handle: BinaryIO, size: int) -> int | None:
    """Byte offset just after the last newline of the file, or None when it has none."""
    end = size
    while end > 0:
        begin = max(0, end - TAIL_BLOCK_BYTES)
        handle.seek(begin)
        newline = handle.read(end - begin).rfind(b"\n")
        if newline >= 0:
            return begin + newline + 1
        end = begin
    return None


def _is_number(field: str) -> bool:
    """A CSV cell that reads as a number (an empty or cut-off one does not)."""
    try:
        float(field)
    except ValueError:
        return False
    return True


def _count_newlines(handle: BinaryIO, stop: int) -> int:
    """Newlines in the first ``stop`` bytes, read a block at a time."""
    handle.seek(0)
    count, left = 0, stop
    while left > 0:
        block = handle.read(min(COUNT_BLOCK_BYTES, left))
        count += block.count(b"\n")
        left -= len(block)
    return count


def partial_last_line(path: Path) -> PartialLine | None:
    """The last line of a CSV when it is cut off: no newline after it, and not as many numbers as the header has names.

    A last line that ends with a newline was written completely, and one
    with every field a number cannot be told from a complete line: both
    are read as usual (and a malformed one is an error).
    """
    with path.open("rb") as handle:
        size = handle.seek(0, os.SEEK_END)
        if size == 0:
            return None
        handle.seek(size - 1)
        if handle.read(1) == b"\n":
            return None
        start = _last_line_start(handle, size)
        if start is None:  # the header alone, unterminated
            return None
        handle.seek(0)
        header = handle.readline().decode("utf-8", "replace").rstrip("\r\n").split(",")
        handle.seek(start)
        fields = handle.read(size - start).decode("utf-8", "replace").rstrip("\r").split(",")
        if len(fields) == len(header) and all(_is_number(field) for field in fields):
            return None
        return PartialLine(start, _count_newlines(handle, start) + 1)




def _position(path: Path, index: int) -> str:
    """How a data row is named in messages: CSV line numbers count the header."""
    return f"line {index + 2}" if path.suffix.lower() in CSV_SUFFIXES else f"row {index + 1}"


def _csv_header(path: Path) -> list[str]:
    """The names of a CSV's header line, without the blanks around them."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            names = next(csv.reader(handle), None)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot read CSV header: {exc}", path) from None
    if not names:
        raise InputError("file is empty", path)
    return [name.strip() for name in names]


@dataclass(frozen=True)
class _CsvBlock:
    """Whole lines of a CSV and where they sit in the file.

    Attributes
    ----------
    data : bytes
        The lines; the first block starts with the header line.
    head : bytes
        The file's header line (with its newline), put before a later block for pandas.
    context : bytes
        The last data line before the block (with a newline), or nothing.
        pandas reads it between the header and the block, so that a line of
        the block is judged as in the whole file (a first data row with one
        field too many would make pandas take the first column for an index).
    rows : int
        Data rows of the file before the block [1].
    lines : int
        Physical lines of the file before the block, the header included [1].
    """

    data: bytes
    head: bytes
    context: bytes
    rows: int
    lines: int

    @property
    def first(self) -> bool:
        """The block that starts with the header line."""
        return self.lines == 0

    def pandas_source(self) -> io.BytesIO:
        """The block as pandas reads it: always under the header line (and the context line, whose row is dropped)."""
        return io.BytesIO(self.data if self.first else self.head + self.context + self.data)

    def pandas_rows(self, frame: pd.DataFrame) -> pd.DataFrame:
        """The block's own rows of what pandas read from :meth:`pandas_source`."""
        return frame.iloc[1:] if self.context else frame

    def file_line(self, message: str) -> str:
        """A pandas message with its line numbers (counted in :meth:`pandas_source`) made the file's."""
        shift = 0 if self.first else self.lines - 1 - (1 if self.context else 0)  # pandas' line 1 is the header put in front
        return re.sub(r"\bline (\d+)", lambda match: f"line {int(match.group(1)) + shift}", message)


def _last_data_line(data: bytes, first: bool) -> bytes:
    """The last non-blank line of a block, with a newline (nothing if it is the header or there is none)."""
    end = len(data.rstrip(b"\r\n"))
    start = data.rfind(b"\n", 0, end) + 1
    return b"" if end == 0 or (first and start == 0) else data[start:end] + b"\n"


def _line_chunks(handle: BinaryIO, size: int) -> Iterator[bytes]:
    """The first ``size`` bytes in pieces of about CSV_BLOCK_BYTES, each ending just after a newline (but the last)."""
    left, carry = size, b""
    while left > 0:
        chunk = handle.read(min(CSV_BLOCK_BYTES, left))
        if not chunk:  # the file shrank while being read
            break
        left -= len(chunk)
        end = chunk.rfind(b"\n") + 1 if left > 0 else len(chunk)
        if end == 0:  # a line longer than a block: read on
            carry += chunk
            continue
        yield carry + chunk[:end]
        carry = chunk[end:]
    if carry:
        yield carry


def _read_csv_fast(block: _CsvBlock, columns: list[str], header: list[str]) -> dict[str, np.ndarray] | None:
    """The columns of a well-formed CSV block as float64 with pyarrow's (multithreaded) reader.

    None when the block is anything but plain: a row of the wrong length, a
    value that is not a number within MAX_LOG_MAGNITUDE, no data rows. The
    pandas path then reads the block, or names the problem, exactly as
    without this shortcut.
    """
    read = pa_csv.ReadOptions(column_names=header, skip_rows=1 if block.first else 0, use_threads=False)  # the stripped names
    convert = pa_csv.ConvertOptions(include_columns=columns, column_types={name: pa.float64() for name in columns})
    try:
        table = pa_csv.read_csv(pa.BufferReader(block.data), read_options=read, convert_options=convert)
    except (pa.ArrowException, OSError):
        return None
    return _finite_values(table, columns)


def _finite_values(table: pa.Table | pa.RecordBatch, columns: list[str]) -> dict[str, np.ndarray] | None:
    """The columns as float64 (through their buffers: no pandas), or None without rows, with a null or a value out of range."""
    if table.num_rows == 0 or any(table.column(name).null_count for name in columns):
        return None
    values = {name: column_values(table.column(name)) for name in columns}
    return values if all((np.abs(column) <= MAX_LOG_MAGNITUDE).all() for column in values.values()) else None  # NaN fails too


def _read_csv(path: Path, block: _CsvBlock, columns: list[str], as_text: bool = False) -> pd.DataFrame:
    """Read columns of a CSV block with pandas: as float64, or as text (to explain a failure)."""
    import pandas as pd  # only off the Arrow fast paths: pandas stays out of the stages' start-up
    try:
        header = pd.read_csv(block.pandas_source(), nrows=0).columns
    except pd.errors.EmptyDataError:
        raise InputError("file is empty", path) from None
    except (OSError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise InputError(f"cannot read CSV: {block.file_line(str(exc))}", path) from None
    _require_columns(path, columns, [str(c).strip() for c in header])
    try:
        if as_text:
            frame = pd.read_csv(block.pandas_source(), dtype=str, keep_default_na=False, engine="c")
            return block.pandas_rows(frame.rename(columns=str.strip)[columns])
        # every column is parsed (not usecols) so a row with extra fields is an error, not a shift
        frame = pd.read_csv(block.pandas_source(), dtype=np.float64, engine="c", float_precision="round_trip")  # as the fast path rounds
        return block.pandas_rows(frame.rename(columns=str.strip)[columns])
    except (OSError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise InputError(f"cannot read CSV: {block.file_line(' '.join(str(exc).split()))}", path) from None
    except ValueError:  # a cell that is not a float: re-read as text to name it
        if as_text:
            raise
    return _read_csv(path, block, columns, as_text=True)


def _csv_values(path: Path, block: _CsvBlock, columns: list[str], header: list[str]) -> dict[str, np.ndarray]:
    """The columns of one CSV block as float64, or an InputError naming the first bad line of the file."""
    fast = _read_csv_fast(block, columns, header)
    if fast is not None:
        return fast
    frame = _read_csv(path, block, columns)
    if frame.dtypes.eq(np.float64).all() and not np.isfinite(frame.to_numpy()).all():
        frame = _read_csv(path, block, columns, as_text=True)  # re-read to name the bad cell
    return {name: _numeric(path, name, frame[name], block.rows) for name in columns}


def _csv_blocks(path: Path, columns: list[str], header: list[str], limit: int | None) -> Iterator[LogBlock]:
    """The blocks of a CSV log (its first ``limit`` bytes if given), lines and rows counted across blocks."""
    with path.open("rb") as handle:
        size = os.fstat(handle.fileno()).st_size if limit is None else limit
        head, context, rows, lines = b"", b"", 0, 0
        for data in _line_chunks(handle, size):
            head = head or data[: data.find(b"\n") + 1]
            block = _CsvBlock(data, head, context, rows, lines)
            values = _csv_values(path, block, columns, header)
            yield LogBlock(rows, values)
            rows += len(values[columns[0]])
            lines += data.count(b"\n")
            context = _last_data_line(data, block.first) or context


def _plain_number(kind: pa.DataType) -> bool:
    """An Arrow integer or floating-point type (not bool, decimal, text or time)."""
    return pa.types.is_integer(kind) or pa.types.is_floating(kind)


def _parquet_schema(path: Path, columns: list[str]) -> pa.Schema:
    """The Arrow schema of a Parquet log holding every wanted column once."""
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError) as exc:
        raise InputError(f"cannot read Parquet (corrupt or not Parquet): {exc}", path) from None
    _require_columns(path, columns, schema.names)
    return schema


def _parquet_values(path: Path, batch: pa.RecordBatch, columns: list[str], start: int, plain: bool) -> dict[str, np.ndarray]:
    """The columns of one Parquet batch as float64: straight from Arrow when plain, else through pandas (any type, naming a bad row)."""
    fast = _finite_values(batch, columns) if plain else None
    if fast is not None:
        return fast
    frame = batch.to_pandas()
    return {name: _numeric(path, name, frame[name], start) for name in columns}


def _parquet_blocks(path: Path, columns: list[str], schema: pa.Schema) -> Iterator[LogBlock]:
    """The blocks of a Parquet log of this ``schema``, LOG_BLOCK_ROWS rows each, rows counted across blocks.

    Integers become float64 by numpy's cast, on either path.
    """
    plain = all(_plain_number(schema.field(name).type) for name in columns)
    start = 0
    try:
        batches = pq.ParquetFile(path).iter_batches(batch_size=LOG_BLOCK_ROWS, columns=columns)  # not pq.read_table: its dataset layer imports pandas
        for batch in batches:
            values = _parquet_values(path, batch, columns, start, plain)
            yield LogBlock(start, values)
            start += batch.num_rows
    except (pa.ArrowException, OSError) as exc:
        raise InputError(f"cannot read Parquet (corrupt or not Parquet): {exc}", path) from None


def _require_columns(path: Path, wanted: list[str], present: list[str]) -> None:
    """InputError naming the first wanted column that the file lacks, or holds more than once."""
    missing = [c for c in wanted if c not in present]
    if missing:
        raise InputError(f"column not found (the file has: {', '.join(map(str, present))})", path, missing[0])
    twice = [c for c in wanted if present.count(c) > 1]
    if twice:
        raise InputError(f"the file has {present.count(twice[0])} columns of this name: which one is meant is ambiguous", path, twice[0])


def _numeric(path: Path, name: str, values: pd.Series, start: int = 0) -> np.ndarray:
    """Convert one column (of a block whose first row is the log's row ``start``) to float64; name the first empty or non-numeric value."""
    import pandas as pd  # loaded already by the caller's frame

    if values.dtype == object:
        text = values.astype(str).str.strip()
        number = pd.to_numeric(text.where(text != "", None), errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(number) & ~text.str.lower().isin(["inf", "-inf", "nan"]).to_numpy())
        if bad.size:
            shown = text.iloc[bad[0]]
            what = "missing value" if shown == "" else f"not a number: {shown!r}"
            raise InputError(what, path, f"{_position(path, start + int(bad[0]))}, column {name}")
    else:
        try:
            number = values.to_numpy(dtype=float, na_value=np.nan)
        except (TypeError, ValueError):
            raise InputError(f"column is not numeric ({values.dtype})", path, name) from None
    bad = np.flatnonzero(~np.isfinite(number))
    if bad.size:
        raise InputError(f"value is not finite ({plain(number[bad[0]])})", path, f"{_position(path, start + int(bad[0]))}, column {name}")
    bad = np.flatnonzero(np.abs(number) > MAX_LOG_MAGNITUDE)
    if bad.size:
        raise InputError(
            f"value {plain(number[bad[0]])} is out of range (at most {MAX_LOG_MAGNITUDE:g} in magnitude)",
            path, f"{_position(path, start + int(bad[0]))}, column {name}",
        )
    return number


def _complete_part(path: Path, warnings: list[str] | None) -> int | None:
    """Bytes of a CSV before its cut-off last line (None: the whole file), the line reported in ``warnings``."""
    try:
        partial = partial_last_line(path)
    except OSError:  # unreadable: the readers name the problem
        return None
    if partial is None:
        return None
    if warnings is not None:
        warnings.append(partial.warning(path))
    return partial.start


def _with_rows(path: Path, blocks: Iterator[LogBlock]) -> Iterator[LogBlock]:
    """The blocks that hold rows; an InputError after the last if none did."""
    rows = 0
    for block in blocks:
        if block.rows:
            rows += block.rows
            yield block
    if rows == 0:
        raise InputError("file has a header but no data rows", path)


def open_log(path: str | Path, columns: list[str], warnings: list[str] | None = None) -> Iterator[LogBlock]:
    """Read the named numeric columns of a CSV or Parquet log, a block at a time.

    The file, its header and the columns are checked here, at once; every
    value as its block is read (the first bad value is named by its line
    or row in the whole file). A CSV whose last line was cut off
    (:func:`partial_last_line`) is read without it, and a sentence naming
    the file and the line is appended to ``warnings`` here; a malformed line
    anywhere else is an error.

    Parameters
    ----------
    path : str or Path
        The log; the format is chosen by its extension.
    columns : list of str
        The columns to read, all of which must be present.
    warnings : list of str, optional
        Receives one plain sentence for every problem the reader tolerated.

    Returns
    -------
    iterator of LogBlock
        Consecutive blocks of at least one row, each column as float64
        (read-only where it is a view of the reader's buffers).

    Raises
    ------
    InputError
        Missing or unreadable file, missing column, empty file, missing or
        non-numeric value (naming its line or row).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    regular_file(path)
    if suffix in CSV_SUFFIXES:
        header = _csv_header(path)
        _require_columns(path, columns, header)
        blocks = _csv_blocks(path, columns, header, _complete_part(path, warnings))
    elif suffix in PARQUET_SUFFIXES:
        blocks = _parquet_blocks(path, columns, _parquet_schema(path, columns))
    else:
        raise InputError(f"unknown log format {suffix!r} (use .csv or .parquet)", path)
    return _with_rows(path, blocks)


def row_bound(path: str | Path) -> int | None:
    """Rows a log holds, when known without reading it (a Parquet log's footer); None for a CSV log or an unreadable one.

    A bound, not a promise: an unreadable file is reported by :func:`open_log`.
    """
    if Path(path).suffix.lower() not in PARQUET_SUFFIXES:
        return None
    try:
        return pq.ParquetFile(path).metadata.num_rows
    except (pa.ArrowException, OSError):
        return None


def read_columns(path: str | Path, columns: list[str], warnings: list[str] | None = None) -> dict[str, np.ndarray]:
    """Read the named numeric columns of a CSV or Parquet log whole: :func:`open_log`'s blocks joined.

    Returns
    -------
    dict of str to ndarray, shape (n,)
        Each column as float64 (read-only where it is a view of the
        reader's buffers).
    """
    blocks = [block.values for block in open_log(path, columns, warnings)]
    if len(blocks) == 1:
        return blocks[0]
    return {name: np.concatenate([values[name] for values in blocks]) for name in columns}


def check_increasing(path: str | Path, name: str, t: np.ndarray, start: int = 0, previous: float | None = None) -> None:
    """Raise InputError at the first sample whose time does not increase strictly.

    ``t`` is a block of the log from its row ``start``; ``previous`` is the
    time just before the block (None for the first block).
    """
    path = Path(path)
    if previous is not None and t.size and not t[0] > previous:
        _not_increasing(path, name, start, t[0], previous)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        _not_increasing(path, name, start + i, t[i], t[i - 1])


def _not_increasing(path: Path, name: str, row: int, value: float, before: float) -> None:
    raise InputError(f"time is not strictly increasing ({plain(value)} after {plain(before)})", path, f"{_position(path, row)}, column {name}")


def check_integral(path: str | Path, name: str, counts: np.ndarray, start: int = 0) -> None:
    """Raise InputError at the first encoder count that is not a whole number held exactly by float64.

    ``counts`` is a block of the log from its row ``start``. A count beyond
    MAX_EXACT_COUNT (2^53 - 1) in magnitude may be another integer rounded
    (a uint64 of 2^64 - 1, a logged 1e29): it is refused, not processed as
    if it were real.
    """
    path = Path(path)
    bad = np.flatnonzero(counts != np.round(counts))
    if bad.size:
        i = int(bad[0])
        raise InputError(f"encoder count is not an integer ({plain(counts[i])})", path, f"{_position(path, start + i)}, column {name}")
    bad = np.flatnonzero(np.abs(counts) > MAX_EXACT_COUNT)
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"encoder count {plain(counts[i])} is outside the exact integer range of float64 (|count| <= 2^53 - 1)",
            path, f"{_position(path, start + i)}, column {name}",
        )
