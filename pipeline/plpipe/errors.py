"""One error hierarchy for everything the user can get wrong.

Every error carries the file it is about and, where known, the key, column
or row inside it, so the command line can print one line::

    error: raw/x/experiment.toml:rls.lambda: must be in (0, 1], got 1.5
"""

from __future__ import annotations

from pathlib import Path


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
        return prefix + self.message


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
