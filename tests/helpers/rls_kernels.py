"""Running the RLS code with a chosen kernel of the fast engine, as PLPIPE_RLS_KERNEL does."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from plpipe.core.rls_kernel import KERNEL_VARIABLE, selected_kernel
from plpipe.core.rls_settings import RlsEngine, RlsKernel

# every way of computing the recursion: the fast engine with each kernel, and the filterpy reference
IMPLEMENTATIONS = ((RlsEngine.FAST, RlsKernel.COMPILED), (RlsEngine.FAST, RlsKernel.NUMPY), (RlsEngine.FILTERPY, None))
IMPLEMENTATION_IDS = [f"{engine}-{kernel}" if kernel else str(engine) for engine, kernel in IMPLEMENTATIONS]


@contextmanager
def forced_kernel(kernel: RlsKernel | str | None) -> Iterator[None]:
    """Within the block the process chooses ``kernel`` (None: as without the variable); restored afterwards."""
    saved = os.environ.get(KERNEL_VARIABLE)
    if kernel is None:
        os.environ.pop(KERNEL_VARIABLE, None)
    else:
        os.environ[KERNEL_VARIABLE] = str(kernel)
    selected_kernel.cache_clear()
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop(KERNEL_VARIABLE, None)
        else:
            os.environ[KERNEL_VARIABLE] = saved
        selected_kernel.cache_clear()
