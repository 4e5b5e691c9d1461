"""Heavy libraries imported when first used, not when plpipe starts.

``pa = lazy_module("pyarrow")`` at the top of a module gives a stand-in
whose first attribute access imports pyarrow (through :mod:`importlib`,
so concurrent first uses from several threads are safe) and hands back
that attribute. A command that runs no stage, such as ``plpipe run`` on an
experiment that is up to date, never pays for the import (about 0.05-0.1 s
for pyarrow on this project's machine).
"""

from __future__ import annotations

import importlib
from typing import Any


class LazyModule:
    """A module imported on the first attribute access (see the module docstring).

    Parameters
    ----------
    name : str
        The module's full name (``"pyarrow.parquet"``).
    """

    __slots__ = ("_name",)

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attribute: str) -> Any:
        return getattr(importlib.import_module(self._name), attribute)

    def __repr__(self) -> str:
        return f"<module {self._name!r}, imported on first use>"


def lazy_module(name: str) -> Any:
    """A stand-in for the module ``name`` that imports it on first use (typed Any: used as the module itself)."""
    return LazyModule(name)
