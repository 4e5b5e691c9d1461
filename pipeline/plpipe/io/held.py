"""Processed tables this process has just written, held in memory for the stages after it.

``plpipe run`` writes a table in one stage and reads it back in the next
ones: at 1M samples that is about 1.5 GB of Parquet decoded again (the check
and the report read four tables each), about 1 s of a run. While one
experiment runs (:func:`holding`), :func:`plpipe.io.parquet.write_chunks`
keeps the float64 blocks it has just written, the very buffers Arrow encoded,
and :func:`plpipe.io.parquet.iter_chunks` serves them instead of decoding the
file: the same values, bit for bit.

Memory stays bounded whatever the log's length: at most :data:`HELD_BYTES`
are held (the oldest table is let go first), and only tables known in
advance to fit are held at all (the writer is told how many rows at most
they will have), so a long log costs no memory here and is read from disk
as before. Only what a later stage of the run reads is held
(:func:`keeping_writes`: not the last stage's output). A held table is only
served while its file is the one written (same device, inode, size and
modification time), so a file replaced or removed since is read from disk.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections import OrderedDict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HELD_BYTES = 448 * 2**20  # [B] most decoded bytes held at once, all tables together: the four of 1M samples (443 MiB), none of 10M

Identity = tuple[int, int, int, int]  # st_dev, st_ino, st_size, st_mtime_ns of a file


@dataclass(frozen=True)
class HeldTable:
    """One table's columns as written, block by block.

    Attributes
    ----------
    identity : tuple of int
        Device, inode, size [B] and modification time [ns] of the file as written.
    blocks : tuple of dict of str to ndarray, each shape (m,)
        The row groups as written (read-only float64 views).
    nbytes : int
        Bytes held [B].
    """

    identity: Identity
    blocks: tuple[dict[str, np.ndarray], ...]
    nbytes: int


_lock = threading.Lock()
_active = 0  # experiments running in this process (nested or in threads) that hold their tables
_held: OrderedDict[str, HeldTable] = OrderedDict()
_thread = threading.local()  # keep: whether the tables this thread writes are held (a stage runs in one thread)


def _key(path: str | Path) -> str:
    return os.path.abspath(path)


def file_identity(path: str | Path) -> Identity | None:
    """Device, inode, size and modification time of the file at ``path`` (None if there is none): a file replaced or changed has another."""
    try:
        stat = os.stat(path)
    except OSError:
        return None
    return stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns


@contextlib.contextmanager
def holding() -> Iterator[None]:
    """Hold the tables this thread writes inside this block, for the reads inside it; let them all go at its end."""
    global _active
    with _lock:
        _active += 1
    try:
        with keeping_writes(True):
            yield
    finally:
        with _lock:
            _active -= 1
            if not _active:
                _held.clear()


@contextlib.contextmanager
def keeping_writes(keep: bool) -> Iterator[None]:
    """Whether the tables this thread writes inside this block are held (False: no later stage reads them)."""
    before = getattr(_thread, "keep", False)
    _thread.keep = keep
    try:
        yield
    finally:
        _thread.keep = before


class Collector:
    """The blocks of one table being written; :meth:`keep` holds them once the file is in place.

    Parameters
    ----------
    path : str or Path
        The table's final path. A table held for it before is let go now: it
        is being replaced.
    rows : int or None
        Most rows the table will have, known before it is written; None if
        unknown (then it is not held: only a table known to fit is).
    """

    def __init__(self, path: str | Path, rows: int | None) -> None:
        self.key, self.rows = _key(path), rows
        with _lock:
            _held.pop(self.key, None)
            self.enabled = _active > 0 and getattr(_thread, "keep", False) and rows is not None
        self.blocks: list[dict[str, np.ndarray]] = []
        self.nbytes = 0

    def add(self, block: dict[str, np.ndarray]) -> None:
        """Note one written block (its arrays must never be written to again); give up past :data:`HELD_BYTES`."""
        if not self.enabled:
            return
        if not self.blocks and self.rows * sum(values.itemsize for values in block.values()) > HELD_BYTES:
            self.enabled = False  # known now: it will not fit
            return
        self.nbytes += sum(values.nbytes for values in block.values())
        if self.nbytes > HELD_BYTES:  # more rows than announced
            self.enabled, self.blocks = False, []
            return
        self.blocks.append(block)

    def keep(self, path: str | Path) -> None:
        """Hold the table written at ``path``, letting the oldest tables go to stay within :data:`HELD_BYTES`."""
        identity = file_identity(path)
        if not self.enabled or identity is None:
            return
        table = HeldTable(identity, tuple(self.blocks), self.nbytes)
        with _lock:
            if not _active:
                return
            while _held and sum(t.nbytes for t in _held.values()) + table.nbytes > HELD_BYTES:
                _held.popitem(last=False)
            _held[self.key] = table


def let_go(paths: Iterable[str | Path]) -> None:
    """Let the tables held for ``paths`` go now: the run's last reader of them is done (the report, once digested)."""
    with _lock:
        for path in paths:
            _held.pop(_key(path), None)


def held_chunks(path: str | Path, columns: list[str], rows: int) -> Iterator[dict[str, np.ndarray]] | None:
    """The named columns of a held table in blocks of exactly ``rows`` rows (the last shorter), or None.

    None when the table is not held, its file has changed since it was
    written, or a column is not in it (the caller reads the file, and
    reports what is wrong with it).
    """
    key = _key(path)
    with _lock:
        table = _held.get(key)
    if table is None:
        return None
    if file_identity(path) != table.identity:
        with _lock:
            if _held.get(key) is table:
                del _held[key]
        return None
    if not table.blocks or any(name not in table.blocks[0] for name in columns):
        return None
    return _rechunked(table.blocks, columns, rows)


def _rechunked(blocks: tuple[dict[str, np.ndarray], ...], columns: list[str], rows: int) -> Iterator[dict[str, np.ndarray]]:
    """Blocks of exactly ``rows`` rows: views where one written block holds them, else one joined copy."""
    pending: list[dict[str, np.ndarray]] = []
    count = 0
    for block in blocks:
        pending.append({name: block[name] for name in columns})
        count += len(block[columns[0]])
        while count >= rows:
            yield _joined(pending, columns, rows)
            pending, count = _rest(pending, columns, rows), count - rows
    if count:
        yield _joined(pending, columns, count)


def _joined(parts: list[dict[str, np.ndarray]], columns: list[str], rows: int) -> dict[str, np.ndarray]:
    """The first ``rows`` rows of ``parts`` (read-only)."""
    if len(parts[0][columns[0]]) >= rows:
        return {name: parts[0][name][:rows] for name in columns}  # a view of the held (read-only) block
    out = {name: np.concatenate([part[name] for part in parts])[:rows] for name in columns}
    for values in out.values():
        values.flags.writeable = False  # as every block served: the reader never writes to it
    return out


def _rest(parts: list[dict[str, np.ndarray]], columns: list[str], rows: int) -> list[dict[str, np.ndarray]]:
    """What is left of ``parts`` after their first ``rows`` rows."""
    left: list[dict[str, np.ndarray]] = []
    for part in parts:
        size = len(part[columns[0]])
        if rows >= size:
            rows -= size
            continue
        left.append({name: values[rows:] for name, values in part.items()})
        rows = 0
    return left
