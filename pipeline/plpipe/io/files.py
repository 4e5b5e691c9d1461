"""Input files are regular files: checked by ``stat`` before anything opens them.

A FIFO given as a log would block the first ``open`` forever, a directory or
a device cannot be hashed or parsed, and a name with a NUL character or one
longer than the filesystem allows makes the OS refuse the path itself. Each
case is one :class:`~plpipe.errors.PlpipeError` naming the file.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from plpipe.errors import InputError, PlpipeError

KINDS = (  # (test on st_mode, what the path is instead of a regular file)
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def _refusal(exc: OSError) -> str:
    """What the OS refused, in words."""
    if isinstance(exc, FileNotFoundError):
        return "file not found"
    if exc.errno == errno.ENAMETOOLONG:
        return "file name too long for the filesystem"
    if exc.errno == errno.ENOTDIR:
        return "file not found (a folder on its path is a file)"
    return f"cannot read: {exc.strerror or exc}"


def regular_file(path: str | Path, error: type[PlpipeError] = InputError, where: str | None = None) -> os.stat_result:
    """The ``stat`` of ``path`` (symbolic links followed), or ``error`` unless it is a regular file.

    Parameters
    ----------
    path : str or Path
        The file to be read.
    error : PlpipeError subclass
        Raised on refusal (InputError for logs, ConfigError for configs).
    where : str, optional
        The key naming the path, attached to the error.

    Returns
    -------
    os.stat_result
        Of the regular file.

    Raises
    ------
    PlpipeError
        Of class ``error``: a NUL in the name, a name the OS refuses, a
        missing file, or a directory, FIFO, socket or device.
    """
    if "\0" in os.fspath(path):
        raise error("the file name contains a NUL character", path, where)
    try:
        status = os.stat(path)
    except OSError as exc:
        raise error(_refusal(exc), path, where) from None
    if not stat.S_ISREG(status.st_mode):
        kind = next((name for test, name in KINDS if test(status.st_mode)), None)
        raise error(f"is {kind}, not a regular file" if kind else "is not a regular file", path, where)
    return status
