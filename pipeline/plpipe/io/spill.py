"""A float64 column put aside on disk block by block and read back in blocks, as often as needed.

What a long log leaves for a later pass (the times the coverage of
:mod:`plpipe.core.coverage` reads again) goes to an anonymous temporary file:
written as it streams past, read back a block at a time, so memory stays
bounded by a block however long the log. The file has no name (the system
removes it when it is closed, or when the process dies), so nothing is left
behind in any folder.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from types import TracebackType

import numpy as np

SPILL_BLOCK_VALUES = 1 << 20  # [1] values read back per block (8 MB)


class SpilledColumn:
    """One float64 column on disk; use as a context manager (the file is closed on leaving).

    :meth:`append` adds values at the end; :meth:`blocks` reads the whole
    column from the start. One reading at a time: a new one starts over.
    """

    def __init__(self) -> None:
        self._file = tempfile.TemporaryFile(prefix="plpipe-spill-")
        self.size = 0  # [1] values appended

    def append(self, values: np.ndarray) -> None:
        """Add ``values`` (shape (m,)) at the end of the column."""
        block = np.ascontiguousarray(values, dtype=np.float64)
        self._file.seek(0, 2)
        self._file.write(memoryview(block).cast("B"))
        self.size += block.size

    def blocks(self) -> Iterator[np.ndarray]:
        """The column from its start, SPILL_BLOCK_VALUES values at a time (each a new array)."""
        self._file.flush()
        self._file.seek(0)
        left = self.size
        while left > 0:
            block = np.empty(min(SPILL_BLOCK_VALUES, left), dtype=np.float64)
            read = self._file.readinto(memoryview(block).cast("B"))
            if read != block.nbytes:
                raise OSError(f"spill file short by {block.nbytes - read} bytes")
            left -= block.size
            yield block

    def close(self) -> None:
        """Close (and so remove) the file."""
        self._file.close()

    def __enter__(self) -> SpilledColumn:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> None:
        self.close()
