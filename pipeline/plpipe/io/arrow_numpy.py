"""Numeric Arrow columns to numpy and back through their data buffers, without pandas.

pyarrow's own conversions (``Array.to_numpy``, ``np.asarray(array)``,
``pa.array(ndarray)``, ``DataType.to_pandas_dtype``) import pandas the first
time they run, some 0.3 s inside whichever stage converts first. Plain
numbers without nulls need none of it: their values are one contiguous
buffer that numpy and Arrow can share.
"""

from __future__ import annotations

import numpy as np
from plpipe.io.lazy import lazy_module

pa = lazy_module("pyarrow")

BITS_PER_BYTE = 8


def numpy_dtype(kind: pa.DataType) -> np.dtype:
    """The numpy dtype of an Arrow integer or floating-point type.

    Raises
    ------
    TypeError
        For any other type (bool, decimal, text, time, ...).
    """
    if pa.types.is_floating(kind):
        return np.dtype(f"f{kind.bit_width // BITS_PER_BYTE}")
    if pa.types.is_integer(kind):
        letter = "i" if pa.types.is_signed_integer(kind) else "u"
        return np.dtype(f"{letter}{kind.bit_width // BITS_PER_BYTE}")
    raise TypeError(f"not a plain numeric Arrow type: {kind}")


def column_values(column: pa.Array | pa.ChunkedArray, dtype: np.dtype | type = np.float64) -> np.ndarray:
    """An integer or floating-point Arrow column without nulls as one numpy array of ``dtype``.

    Parameters
    ----------
    column : pyarrow Array or ChunkedArray, length n
        Plain numbers, no nulls.
    dtype : numpy dtype
        Type of the result; values are cast as numpy's ``astype`` casts them.

    Returns
    -------
    ndarray, shape (n,)
        A read-only view of Arrow's buffer when the column is one chunk of
        ``dtype`` already (no copy); otherwise a new array, from one
        cast-and-copy pass over the chunks.

    Raises
    ------
    TypeError
        The column is not of an integer or floating-point type.
    ValueError
        The column holds nulls (their slots in the buffer are undefined).
    """
    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    source = numpy_dtype(column.type)
    if column.null_count:
        raise ValueError(f"column holds {column.null_count} nulls")
    parts = [
        np.frombuffer(chunk.buffers()[1], dtype=source, count=len(chunk), offset=chunk.offset * source.itemsize)
        for chunk in chunks
        if len(chunk)
    ]
    if len(parts) == 1 and source == np.dtype(dtype):
        parts[0].flags.writeable = False  # Arrow's memory: never written through the view
        return parts[0]
    return np.concatenate(parts, dtype=dtype, casting="unsafe") if parts else np.empty(0, dtype=dtype)  # unsafe: as astype


def float_array(values: np.ndarray) -> pa.Array:
    """A float64 Arrow array holding ``values`` (shared, not copied, when already contiguous float64).

    Parameters
    ----------
    values : ndarray, shape (n,)
        Numbers; converted to contiguous float64 first if they are not.

    Returns
    -------
    pyarrow.Array of float64, length n, no nulls
        Keeps the numpy memory alive as long as it lives.
    """
    contiguous = np.ascontiguousarray(values, dtype=np.float64)
    if contiguous.ndim != 1:
        raise ValueError(f"a column must be one-dimensional, got shape {contiguous.shape}")
    return pa.Array.from_buffers(pa.float64(), contiguous.size, [None, pa.py_buffer(contiguous)])
