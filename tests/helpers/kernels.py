"""Running the kinematics or the fusion with a chosen implementation, as PLPIPE_KINEMATICS_KERNEL and PLPIPE_FUSION_KERNEL do."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from functools import partial

from plpipe.core import fusion, kinematics_kernel as kinematics
from plpipe.core.extensions import Implementation

KERNELS = tuple(Implementation)  # every implementation, for pytest.mark.parametrize


@contextmanager
def _chosen(variable: str, choice: Callable[[], object], kernel: Implementation | str | None) -> Iterator[None]:
    """Within the block the process runs ``kernel`` (None: as without the variable); the choice is restored afterwards."""
    saved = os.environ.pop(variable, None)
    if kernel is not None:
        os.environ[variable] = str(kernel)
    choice.cache_clear()
    try:
        yield
    finally:
        os.environ.pop(variable, None)
        if saved is not None:
            os.environ[variable] = saved
        choice.cache_clear()


kinematics_kernel: Callable[[Implementation | str | None], AbstractContextManager[None]] = partial(
    _chosen, kinematics.KERNEL_VARIABLE, kinematics.compiled_kernel)
fusion_kernel: Callable[[Implementation | str | None], AbstractContextManager[None]] = partial(
    _chosen, fusion.KERNEL_VARIABLE, fusion.compiled_kernel)
