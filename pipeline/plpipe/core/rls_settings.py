"""The choices of the RLS bias removal (Eq. 34-36), as enums.

No numpy here: the command line builds its ``--mode`` and ``--engine``
choices from these without importing the numerical modules.
"""

from __future__ import annotations

from enum import StrEnum

from plpipe.core.extensions import Implementation


class RlsMode(StrEnum):
    """Which bias corrects sample n (Eq. 35)."""

    ONLINE = "online"  # Theta_n, as the paper (causal)
    OFFLINE = "offline"  # Theta_N, the final estimate, for every sample


class RlsEngine(StrEnum):
    """How the recursion of Eq. 34 is computed."""

    FAST = "fast"  # information form, vectorised over samples (a kernel of RlsKernel)
    FILTERPY = "filterpy"  # filterpy KalmanFilter loop, the reference


# Which implementation of the FAST engine's recursion runs: COMPILED (plpipe/core/_rls_kernel.c, built at install time
# when a C compiler is there) or NUMPY (plpipe/core/rls_kernel.py, slower, the same numbers to 1e-12); the values of
# PLPIPE_RLS_KERNEL and of the recorded rls.kernel, the same choice as every compiled extension's
RlsKernel = Implementation
