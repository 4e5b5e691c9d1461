"""Running the kinematics with a chosen implementation, as PLPIPE_KINEMATICS_KERNEL does."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from plpipe.core.extensions import Implementation
from plpipe.core.kinematics_kernel import KERNEL_VARIABLE, compiled_kernel

KERNELS = tuple(Implementation)  # every implementation, for pytest.mark.parametrize


@contextmanager
def kinematics_kernel(kernel: Implementation | str | None) -> Iterator[None]:
    """Within the block the process runs ``kernel`` (None: as without the variable); the choice is restored afterwards."""
    saved = os.environ.pop(KERNEL_VARIABLE, None)
    if kernel is not None:
        os.environ[KERNEL_VARIABLE] = str(kernel)
    compiled_kernel.cache_clear()
    try:
        yield
    finally:
        os.environ.pop(KERNEL_VARIABLE, None)
        if saved is not None:
            os.environ[KERNEL_VARIABLE] = saved
        compiled_kernel.cache_clear()
