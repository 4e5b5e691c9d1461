"""What the RLS recursion (Eq. 34) carries from one block of samples to the next, and its convergence trace.

The state is in information form: ``A_n = S_n + w_n P_0^-1 = P_n^-1`` with
S_n the lambda-weighted sum of H^T H, b_n that of H^T z, Theta_n = A_n^-1 b_n
and w_n the prior's weight, held at or above ``1 / COVARIANCE_CAP`` (the
wind-up bound, see :mod:`plpipe.core.rls`). Frozen: every block gives a new
state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from plpipe.errors import ConfigError, plain

COVARIANCE_CAP = 1e6  # [1] P never exceeds this multiple of P_0 (floor on the prior's weight)
TRACE_POINTS = 200  # [1] points of the convergence trace of a whole log


def positive_vector(values: Any, where: str) -> np.ndarray:
    """A 1-D array of finite positive floats, or ConfigError."""
    try:
        array = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.ndim != 1 or array.size == 0 or not np.all(np.isfinite(array)) or np.any(array <= 0.0):
        raise ConfigError(f"must be finite and positive numbers, got {plain(values)}", where=where)
    return array



def frozen(array: np.ndarray) -> np.ndarray:
    """A read-only copy of ``array``, for the frozen dataclasses."""
    array = np.array(array)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class ConvergenceTrace:
    """Theta decimated over time, built block by block as chunks arrive.

    Block b holds samples ``[b stride, (b + 1) stride)``; the last block may be
    incomplete (it ends at the latest sample).

    Attributes
    ----------
    stride : int
        Samples per block.
    block_end : ndarray, shape (K,)
        Index of the last sample of each block (int).
    theta : ndarray, shape (K, p)
        Theta after that sample [rad].
    low, high : ndarray, shape (K, p)
        Smallest and largest Theta within the block [rad].
    growth : ndarray, shape (K,)
        Largest ``P_jj / P0_jj`` within the block [1].
    """

    stride: int
    block_end: np.ndarray
    theta: np.ndarray
    low: np.ndarray
    high: np.ndarray
    growth: np.ndarray


def _empty_trace(stride: int, unknowns: int) -> ConvergenceTrace:
    """A trace with no block yet."""
    empty = frozen(np.empty((0, unknowns)))
    return ConvergenceTrace(stride, frozen(np.empty(0, dtype=np.int64)), empty, empty, empty, frozen(np.empty(0)))


def extend_trace(trace: ConvergenceTrace, first_sample: int, theta: np.ndarray, growth: np.ndarray) -> ConvergenceTrace:
    """Add the samples ``first_sample ...`` (Theta history and variance growth) to the trace."""
    block = (first_sample + np.arange(theta.shape[0])) // trace.stride
    starts = np.flatnonzero(np.r_[True, np.diff(block) != 0])
    ends = np.r_[starts[1:], theta.shape[0]] - 1
    low = np.minimum.reduceat(theta, starts, axis=0)
    high = np.maximum.reduceat(theta, starts, axis=0)
    peak = np.maximum.reduceat(growth, starts)
    kept = trace.block_end.size
    if kept and trace.block_end[-1] // trace.stride == block[0]:  # the chunk continues the open block
        kept -= 1
        low[0] = np.minimum(low[0], trace.low[-1])
        high[0] = np.maximum(high[0], trace.high[-1])
        peak[0] = max(peak[0], trace.growth[-1])
    return ConvergenceTrace(
        trace.stride,
        frozen(np.r_[trace.block_end[:kept], first_sample + ends]),
        frozen(np.concatenate([trace.theta[:kept], theta[ends]])),
        frozen(np.concatenate([trace.low[:kept], low])),
        frozen(np.concatenate([trace.high[:kept], high])),
        frozen(np.r_[trace.growth[:kept], peak]),
    )


@dataclass(frozen=True)
class RlsState:
    """Everything the recursion carries from one chunk to the next.

    Attributes
    ----------
    prior_variance : ndarray, shape (p,)
        Diagonal of P_0 [rad^2].
    information : ndarray, shape (p, p)
        S_n, lambda-weighted sum of H^T H, without the prior [1/rad^2].
    information_vector : ndarray, shape (p,)
        b_n, lambda-weighted sum of H^T z [1/rad].
    theta : ndarray, shape (p,)
        Theta_n [rad].
    trace : ConvergenceTrace
        Decimated history for the diagnostics.
    samples : int
        Samples processed, n.
    prior_weight : float
        w_n, the prior's weight in ``A_n = S_n + w_n P_0^-1`` [1].
    floor_sample : int or None
        First sample at which w_n was held at ``1 / COVARIANCE_CAP``.
    peak_growth : float
        Largest ``P_jj / P0_jj`` over all samples so far [1].
    peak_growth_sample, peak_growth_unknown : int or None
        Where it happened (sample, unknown j).
    """

    prior_variance: np.ndarray
    information: np.ndarray
    information_vector: np.ndarray
    theta: np.ndarray
    trace: ConvergenceTrace
    samples: int = 0
    prior_weight: float = 1.0
    floor_sample: int | None = None
    peak_growth: float = 0.0
    peak_growth_sample: int | None = None
    peak_growth_unknown: int | None = None

    @property
    def unknowns(self) -> int:
        """Number of unknowns p."""
        return self.prior_variance.size

    def information_with_prior(self) -> np.ndarray:
        """``A_n = S_n + w_n P_0^-1`` = P_n^-1, shape (p, p) [1/rad^2]."""
        return self.information + np.diag(self.prior_weight / self.prior_variance)

    def covariance(self) -> np.ndarray:
        """``P_n = A_n^-1``, shape (p, p) [rad^2]."""
        return np.linalg.solve(self.information_with_prior(), np.eye(self.unknowns))


def trace_stride_for(samples: int) -> int:
    """Block length giving about TRACE_POINTS trace points for a log of ``samples``."""
    return max(1, math.ceil(samples / TRACE_POINTS))


def rls_initial_state(prior_variance: np.ndarray, trace_stride: int = 1000) -> RlsState:
    """State before the first sample: Theta_0 = 0, P_0 = diag(prior_variance) (Eq. 34, 36).

    Parameters
    ----------
    prior_variance : ndarray, shape (p,)
        Diagonal of P_0 [rad^2] (see :func:`prior_variances`).
    trace_stride : int
        Samples per block of the convergence trace (see :func:`trace_stride_for`).

    Returns
    -------
    RlsState
    """
    p0 = positive_vector(prior_variance, "prior_variance")
    if isinstance(trace_stride, bool) or not isinstance(trace_stride, (int, np.integer)) or trace_stride < 1:
        raise ConfigError(f"trace stride must be a positive integer, got {plain(trace_stride)}", where="trace_stride")
    zeros = np.zeros(p0.size)
    return RlsState(
        frozen(p0), frozen(np.zeros((p0.size, p0.size))), frozen(zeros), frozen(zeros), _empty_trace(int(trace_stride), p0.size)
    )
