"""Which implementation of the kinematics' per-sample work runs: the compiled kernel, or numpy.

:mod:`plpipe.core.kinematics` computes the link angles, their cosines and
sines, the Jacobian, the pose and the resolution covariance (Eq. 1-5) in one
of two ways, with the same bits:

- ``COMPILED``: ``_kinematics_kernel.c``, one pass per sample with no
  temporaries, built at install time when a C compiler is there (the
  extension is optional), imported on first use;
- ``NUMPY``: the whole-column numpy code of :mod:`plpipe.core.kinematics`,
  a cache-sized tile at a time, the specification the kernel follows.

Which one runs is decided once per process: the environment variable
``PLPIPE_KINEMATICS_KERNEL`` = ``compiled`` (required: an error if it is not
installed) or ``numpy`` (forced); unset or empty, the compiled kernel if it is
installed, else numpy (:func:`compiled_kernel`).
"""

from __future__ import annotations

import functools
import os
from enum import StrEnum
from types import ModuleType

from plpipe.errors import ConfigError

KERNEL_VARIABLE = "PLPIPE_KINEMATICS_KERNEL"  # environment variable choosing the kernel (see the module docstring)


class KinematicsKernel(StrEnum):
    """Which implementation of the kinematics runs."""

    COMPILED = "compiled"  # plpipe/core/_kinematics_kernel.c, built at install time when a C compiler is there
    NUMPY = "numpy"  # plpipe/core/kinematics.py, whole columns a tile at a time: slower, the same bits


@functools.cache
def compiled_kernel() -> ModuleType | None:
    """The compiled kernel if this process runs it, else None (the numpy code); chosen on first use.

    Returns
    -------
    module or None
        ``plpipe.core._kinematics_kernel``, or None when ``PLPIPE_KINEMATICS_KERNEL``
        is ``numpy`` or, unset, the kernel is not installed.

    Raises
    ------
    ConfigError
        The variable names no kernel, or asks for the compiled one and it is not installed.
    """
    wanted = os.environ.get(KERNEL_VARIABLE, "").strip()
    if wanted not in ("", *KinematicsKernel):
        choices = ", ".join(KinematicsKernel)
        raise ConfigError(f"must be one of {choices} (or unset), got {wanted!r}", where=KERNEL_VARIABLE)
    if wanted == KinematicsKernel.NUMPY:
        return None
    try:
        from plpipe.core import _kinematics_kernel
    except ImportError as error:
        if wanted == KinematicsKernel.COMPILED:
            raise ConfigError(f"the compiled kernel is not installed ({error})", where=KERNEL_VARIABLE) from None
        return None
    return _kinematics_kernel

