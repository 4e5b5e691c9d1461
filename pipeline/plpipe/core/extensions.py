"""The optional compiled extensions: which one a process runs, chosen once from an environment variable.

Each of plpipe's C kernels (``_rls_kernel``, ``_kinematics_kernel``,
``_fusion_kernel``, ``_extremes_kernel``) has a numpy fallback with the same
results. An environment variable per kernel
decides: ``compiled`` (the extension is required: ConfigError if it is not
installed), ``numpy`` (the fallback is forced), unset or empty (the
extension when it is installed, else the fallback).
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from enum import StrEnum
from types import ModuleType

from plpipe.errors import ConfigError


class Implementation(StrEnum):
    """The values of a kernel's environment variable (besides unset or empty)."""

    COMPILED = "compiled"  # the extension is required
    NUMPY = "numpy"  # the numpy fallback is forced


@dataclass(frozen=True)
class Extension:
    """The outcome of the choice.

    Attributes
    ----------
    module : module or None
        The compiled extension, or None when the numpy fallback runs.
    reason : str
        Why, in words (for a warning about the fallback).
    """

    module: ModuleType | None
    reason: str


def load_extension(name: str, variable: str) -> Extension:
    """The extension ``plpipe.core.<name>`` unless ``variable`` forces numpy or it is not installed.

    Raises
    ------
    ConfigError
        The variable holds something else than compiled, numpy or nothing, or
        asks for the extension and it is not installed.
    """
    wanted = os.environ.get(variable, "").strip()
    if wanted not in ("", *Implementation):
        raise ConfigError(f"must be one of {', '.join(Implementation)} (or unset), got {wanted!r}", where=variable)
    if wanted == Implementation.NUMPY:
        return Extension(None, f"{variable}={Implementation.NUMPY}")
    try:
        return Extension(importlib.import_module(f"plpipe.core.{name}"), "installed")
    except ImportError as error:
        if wanted == Implementation.COMPILED:
            raise ConfigError(f"the compiled kernel is not installed ({error})", where=variable) from None
        return Extension(None, "the compiled kernel is not installed; no C compiler at install time?")
