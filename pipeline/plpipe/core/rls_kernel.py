"""The FAST engine's information-form recursion (Eq. 34): the compiled kernel, or the same in numpy.

Per sample n, with S and b carried from sample n - 1::

    S_n = lambda S_{n-1} + H_n^T H_n          b_n = lambda b_{n-1} + H_n^T z_n
    A_n = S_n + w_n P_0^-1 = L L^T            Theta_n = A_n^-1 b_n

and diag(P_n) = diag(A_n^-1) at the probe samples. Two implementations share
one signature (:data:`Recursion`):

- ``COMPILED``: ``_rls_kernel.c``, built at install time when a C compiler
  is there (the extension is optional), imported on first use;
- ``NUMPY``: :func:`numpy_recursion` below, whole-array numpy with no loop
  over samples, about seven times as slow (bench_rls at 1M samples, 2026-12-18:
  1.2 s against 0.17 s of CPU); the same numbers to 1e-12.

Which one runs is decided once per process: the environment variable
``PLPIPE_RLS_KERNEL`` = ``compiled`` (required: an error if it is not
installed) or ``numpy`` (forced); unset or empty, the compiled kernel if it
is installed, else numpy (:func:`selected_kernel`).
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from plpipe.core.extensions import load_extension
from plpipe.core.rls_settings import RlsKernel

KERNEL_VARIABLE = "PLPIPE_RLS_KERNEL"  # environment variable choosing the kernel (see the module docstring)
NO_FAILURE = -1  # returned by a kernel when every A_n was positive definite (as _rls_kernel.NO_FAILURE)
POWER_TABLES = 4  # [1] forgetting factors whose tables of powers the compiled kernel keeps (2 doubles per sample, at most a call's)

# (H (q, p, m), z (q, m), forgetting_factor, prior_information (p,), weights (m,), S (p, p) in/out, b (p,) in/out,
#  probes (k,) int64 ascending, theta (p, m) out, variance (k, p) out) -> NO_FAILURE or the first failing sample;
#  H, z and theta may be views with any strides (theta's samples adjacent in memory for the compiled kernel)
Recursion = Callable[..., int]


@dataclass(frozen=True)
class KernelChoice:
    """The kernel this process runs, and why.

    Attributes
    ----------
    kernel : RlsKernel
        Which implementation.
    run : Recursion
        The recursion itself.
    reason : str
        Why it was chosen, for the command line's warning about the fallback.
    """

    kernel: RlsKernel
    run: Recursion
    reason: str


def _stretch_length(forgetting_factor: float, samples: int) -> int:
    """Samples per stretch of the scaled cumulative sums: lambda^-stretch <= 2 (as the C kernel)."""
    if forgetting_factor == 1.0:
        return max(samples, 1)
    length = math.floor(math.log(2.0) / -math.log(forgetting_factor))
    return int(min(max(length, 1), max(samples, 1)))


def _geometric_scan(increments: np.ndarray, factor: float, initial: np.ndarray) -> np.ndarray:
    """``e_k = factor e_{k-1} + increments_k`` along the last axis from ``e_{-1} = initial``, by doubling.

    log2(K) whole-array steps; each adds the partial sums ``shift`` places
    back, weighted ``factor^shift`` (Hillis and Steele's scan).
    """
    scanned = increments.copy()
    scanned[:, 0] += factor * initial
    shift, weight = 1, factor
    while shift < scanned.shape[1] and weight > 0.0:
        scanned[:, shift:] += weight * scanned[:, :-shift]  # the right-hand side is evaluated first: old values
        shift, weight = 2 * shift, weight * weight
    return scanned


def _running_sums(products: np.ndarray, carry: np.ndarray, forgetting_factor: float) -> np.ndarray:
    """``y_n = lambda y_{n-1} + x_n`` per channel (rows of ``products``, samples last) from ``y_{-1} = carry``.

    As the C kernel: within a stretch of L samples (lambda^-L <= 2),
    ``y_s = lambda^s (lambda y_prev + sum_{t <= s} lambda^-t x_t)``, a scaled
    cumulative sum that is only added to; the values ``y_prev`` that link
    the stretches follow ``e_k = lambda^L e_{k-1} + lambda^(L-1) R_k``
    (R_k: stretch k's sum), solved by :func:`_geometric_scan`.
    """
    channels, samples = products.shape
    length = _stretch_length(forgetting_factor, samples)
    stretches = -(-samples // length)
    power = forgetting_factor ** np.arange(length, dtype=float)  # lambda^s
    scaled = np.zeros((channels, stretches * length))
    np.multiply(products, np.tile(1.0 / power, stretches)[:samples], out=scaled[:, :samples])  # x_t lambda^-t
    running = np.cumsum(scaled.reshape(channels, stretches, length), axis=2)  # sequential, as the C loop
    ends = _geometric_scan(power[-1] * running[:, :, -1], forgetting_factor * power[-1], carry)  # y at each stretch's end
    previous = np.concatenate([carry[:, None], ends[:, :-1]], axis=1)  # y before each stretch
    sums = power * (forgetting_factor * previous[:, :, None] + running)
    return sums.reshape(channels, -1)[:, :samples]


def _products(H: np.ndarray, z: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(H_n^T H_n)_ij for the packed lower triangle (i, j <= i row-major), then (H_n^T z_n)_i; samples last."""
    products = np.empty((rows.size + H.shape[1], H.shape[2]))
    for entry, (i, j) in enumerate(zip(rows, cols)):
        np.einsum("km,km->m", H[:, i], H[:, j], out=products[entry])
    for i in range(H.shape[1]):
        np.einsum("km,km->m", H[:, i], z, out=products[rows.size + i])
    return products


def _packed(i: int, j: int) -> int:
    """Row of entry (i, j), j <= i, in the packed lower triangle."""
    return i * (i + 1) // 2 + j


def _cholesky(A: np.ndarray, unknowns: int) -> tuple[np.ndarray, np.ndarray]:
    """``A_n = L L^T`` for every sample, L over A (packed lower, samples last); ``1 / L_jj`` and where a pivot failed."""
    pivot = np.empty((unknowns, A.shape[1]))
    failed = np.zeros(A.shape[1], dtype=bool)
    for i in range(unknowns):
        for j in range(i + 1):
            entry = A[_packed(i, j)]
            for k in range(j):
                entry -= A[_packed(i, k)] * A[_packed(j, k)]  # A_ij - sum_k L_ik L_jk
            if i == j:
                failed |= ~(entry > 0.0)  # not positive definite, or NaN
                np.sqrt(entry, out=entry)  # L_ii
                np.divide(1.0, entry, out=pivot[j])
            else:
                entry *= pivot[j]  # L_ij = (...) / L_jj
    return pivot, failed


def _solve(A: np.ndarray, pivot: np.ndarray, rhs: np.ndarray) -> None:
    """``rhs <- A_n^-1 rhs`` for every sample from the factor of :func:`_cholesky`: L y = b, then L^T Theta = y."""
    unknowns = pivot.shape[0]
    for i in range(unknowns):
        for k in range(i):
            rhs[i] -= A[_packed(i, k)] * rhs[k]
        rhs[i] *= pivot[i]
    for i in reversed(range(unknowns)):
        for k in range(i + 1, unknowns):
            rhs[i] -= A[_packed(k, i)] * rhs[k]
        rhs[i] *= pivot[i]


def _inverse_diagonal(L: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """``diag(A^-1)_j = sum_i (L^-1)_ij^2`` per sample (columns of L and pivot), shape (samples, p)."""
    unknowns = pivot.shape[0]
    inverse = np.zeros((unknowns, unknowns, pivot.shape[1]))  # V = L^-1, lower triangular
    for j in range(unknowns):
        inverse[j, j] = pivot[j]
        for i in range(j + 1, unknowns):
            total = np.zeros(pivot.shape[1])
            for k in range(j, i):
                total -= L[_packed(i, k)] * inverse[k, j]  # (L V)_ij = 0
            inverse[i, j] = total * pivot[i]
    return np.einsum("ijm,ijm->mj", inverse, inverse)


def numpy_recursion(
    H: np.ndarray,
    z: np.ndarray,
    forgetting_factor: float,
    prior_information: np.ndarray,
    weights: np.ndarray,
    S: np.ndarray,
    b: np.ndarray,
    probes: np.ndarray,
    theta: np.ndarray,
    variance: np.ndarray,
) -> int:
    """The information-form recursion of Eq. 34 over m samples, in numpy (the compiled kernel's fallback).

    Parameters
    ----------
    H : ndarray, shape (q, p, m)
        Regressors, samples last [m/rad].
    z : ndarray, shape (q, m)
        Position differences, samples last [m].
    forgetting_factor : float
        lambda in (0, 1] [1].
    prior_information : ndarray, shape (p,)
        1 / diag(P_0) [1/rad^2].
    weights : ndarray, shape (m,)
        w_n, the prior's weight at each sample [1].
    S : ndarray, shape (p, p)
        S before the first sample, replaced by S after the last [1/rad^2].
    b : ndarray, shape (p,)
        Likewise b [1/rad].
    probes : ndarray of int64, shape (k,)
        Ascending samples at which diag(P_n) is wanted.
    theta : ndarray, shape (p, m)
        Written: Theta_n, samples last [rad].
    variance : ndarray, shape (k, p)
        Written: diag(P_n) at the probes [rad^2].

    Returns
    -------
    int
        NO_FAILURE, or the first sample whose A_n is not positive definite.
    """
    if H.shape[2] == 0:  # no sample
        return NO_FAILURE
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # a failed pivot is reported, not warned about
        return _recursion(H, z, forgetting_factor, prior_information, weights, S, b, probes, theta, variance)


def _recursion(
    H: np.ndarray, z: np.ndarray, forgetting_factor: float, prior_information: np.ndarray, weights: np.ndarray,
    S: np.ndarray, b: np.ndarray, probes: np.ndarray, theta: np.ndarray, variance: np.ndarray,
) -> int:
    """The body of :func:`numpy_recursion` (at least one sample)."""
    unknowns = H.shape[1]
    rows, cols = np.tril_indices(unknowns)
    carry = np.r_[S[rows, cols], b]
    sums = _running_sums(_products(H, z, rows, cols), carry, forgetting_factor)
    S[rows, cols] = S[cols, rows] = sums[: rows.size, -1]
    b[:] = sums[rows.size :, -1]
    A, rhs = sums[: rows.size], sums[rows.size :]
    A[[_packed(i, i) for i in range(unknowns)]] += weights * prior_information[:, None]  # + w_n P_0^-1
    pivot, failed = _cholesky(A, unknowns)
    if failed.any():
        return int(np.argmax(failed))
    _solve(A, pivot, rhs)
    theta[:] = rhs
    variance[:] = _inverse_diagonal(A[:, probes], pivot[:, probes])
    return NO_FAILURE


def _samples_adjacent(array: np.ndarray) -> np.ndarray:
    """``array`` itself when its samples (last axis) are adjacent in memory, as the C kernel reads them, else a copy."""
    return array if array.shape[-1] <= 1 or array.strides[-1] == array.itemsize else np.ascontiguousarray(array)


def _compiled(_rls_kernel: ModuleType) -> Recursion:
    """The C kernel (the extension module ``_rls_kernel``) behind the :data:`Recursion` signature.

    The kernel's table of lambda^s and lambda^-s (s within a stretch) is kept per forgetting factor,
    for the last POWER_TABLES of them, and lengthened when a call needs more: the blocks of a log
    share it instead of each computing its powers again.
    """
    tables: dict[float, np.ndarray] = {}
    lock = threading.Lock()  # a process may run recursions in several threads (a Dask worker's)

    def powers(forgetting_factor: float, samples: int) -> np.ndarray:
        needed = _rls_kernel.stretch_samples(forgetting_factor, samples)
        with lock:
            table = tables.pop(forgetting_factor, None)
            if table is None or table.shape[1] < needed:
                table = np.empty((2, needed))
                _rls_kernel.stretch_powers(forgetting_factor, table)
            tables[forgetting_factor] = table  # the most recently used last
            while len(tables) > POWER_TABLES:
                del tables[next(iter(tables))]
        return table

    def run(H: np.ndarray, z: np.ndarray, forgetting_factor: float, *buffers: np.ndarray) -> int:
        table = powers(float(forgetting_factor), H.shape[-1])
        return _rls_kernel.information_recursion(_samples_adjacent(H), _samples_adjacent(z), forgetting_factor, *buffers, table)

    return run


@functools.cache
def selected_kernel() -> KernelChoice:
    """The kernel of this process, chosen on first use from ``PLPIPE_RLS_KERNEL`` and what is installed.

    Raises
    ------
    ConfigError
        The variable names no kernel, or asks for the compiled one and it is not installed.
    """
    extension = load_extension("_rls_kernel", KERNEL_VARIABLE)
    if extension.module is None:
        return KernelChoice(RlsKernel.NUMPY, numpy_recursion, extension.reason)
    return KernelChoice(RlsKernel.COMPILED, _compiled(extension.module), extension.reason)
