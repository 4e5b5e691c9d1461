"""One error hierarchy for everything the user can get wrong.

Every error carries the file it is about and, where known, the key, column
or row inside it, so the command line can print one line::

    error: raw/x/experiment.toml:rls.lambda: must be in (0, 1], got 1.5
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


class PlpipeError(Exception):
    """Base class: a problem the user can fix, reported as one line.

    Parameters
    ----------
    message : str
        What is wrong, in plain words.
    file : str or Path, optional
        The file the problem is in.
    where : str, optional
        The key, column or row inside the file (``"rls.lambda"``, ``"m2"``,
        ``"row 17"``).
    """

    def __init__(self, message: str, file: str | Path | None = None, where: str | None = None):
        self.message = message
        self.file = None if file is None else str(file)
        self.where = where
        super().__init__(self.__str__())

    def __str__(self) -> str:
        prefix = ""
        if self.file is not None:
            prefix = self.file
            if self.where:
                prefix += f":{self.where}"
            prefix += ": "
        elif self.where:
            prefix = f"{self.where}: "
        return one_line(prefix + self.message)

    def located(self, file: str | Path, where: str | None = None) -> PlpipeError:
        """This error if it names a file; else the same error in ``file`` (at ``where``, or where it was).

        The pure-numpy core knows no files: the io and stage boundary names
        the file (and key) its errors are about.
        """
        if self.file is not None:
            return self
        error = type(self)(self.message, file, where or self.where)
        error.__cause__ = self
        return error


class ConfigError(PlpipeError):
    """experiment.toml (or a design config) is malformed or inconsistent."""


class InputError(PlpipeError):
    """A log file is missing, unreadable or holds bad values."""


class NumericalError(PlpipeError):
    """The data lead to an ill-posed computation (singular posture, no reach)."""


class OutOfReachError(NumericalError):
    """A requested pose cannot be reached by a chain."""


class LockError(PlpipeError):
    """Another plpipe process holds the experiment's lock."""


class ClusterError(PlpipeError):
    """The Dask cluster of ``plpipe batch --scheduler`` is unreachable, or its workers cannot do the work."""


class OutputError(PlpipeError):
    """An output cannot be written where asked (the disk or filesystem refused, or the place is not allowed)."""


def plain(value: Any) -> str:
    """A value as a user reads it: numbers plainly (``0.055``, ``3``, ``nan``), sequences as ``[0.5, nan]``.

    numpy scalars and arrays print as the Python numbers they hold, never as
    ``np.float64(0.055)`` or ``array([...])``.
    """
    if hasattr(value, "tolist"):  # a numpy scalar or array
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(plain(v) for v in value) + "]"
    return repr(value)


def one_line(text: str) -> str:
    """``text`` with every character that is not printable escaped (``\\x0c``, ``\\n``, ``\\x00``), so it stays one line.

    File names, CSV headers and cells quoted in messages come from the
    user's files; a form feed or a NUL in them must not break the
    one-line ``error:`` contract (``str.splitlines`` splits at more than ``\\n``).
    """
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
