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
from types import ModuleType

from plpipe.core.extensions import load_extension

KERNEL_VARIABLE = "PLPIPE_KINEMATICS_KERNEL"  # environment variable choosing the kernel (see the module docstring)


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
    return load_extension("_kinematics_kernel", KERNEL_VARIABLE).module

