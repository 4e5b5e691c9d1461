"""Joint-angle bias removal by recursive least squares (paper Section IV-C/IV-D, Eq. 32-36).

All systems see one end-effector, so for every non-reference system i (config
order) ``J_0 dtheta_0 - J_i dtheta_i = x_i - x_0`` (Eq. 32 generalised to N
systems), with J and x at the measured angles. Stacked per sample this is
``H_n Theta = z_n`` (Eq. 33), ``Theta = [dtheta_0; ...; dtheta_{N-1}]``, and
Theta is estimated by RLS with forgetting factor lambda (Eq. 34)::

    K_n     = P_{n-1} H_n^T (lambda I + H_n P_{n-1} H_n^T)^-1
    Theta_n = Theta_{n-1} + K_n (z_n - H_n Theta_{n-1})
    P_n     = (P_{n-1} - K_n H_n P_{n-1}) / lambda,     Theta_0 = 0,  P_0 = diag(p0)

The measurement covariance is I [m^2], so P is the covariance of Theta
[rad^2]. The corrected angles are ``theta + dtheta`` (Eq. 35).

Engines
-------
``FILTERPY`` (reference) runs filterpy's KalmanFilter sample by sample with
F = I, Q = 0, R = I and fading memory alpha = 1/sqrt(lambda): its predict step
gives P/lambda and its update the gain above, the same recursion.
``FAST`` (default) uses the equivalent information form::

    A_n = lambda A_{n-1} + H_n^T H_n,   b_n = lambda b_{n-1} + H_n^T z_n,   Theta_n = A_n^-1 b_n

(A_0 = P_0^-1, b_0 = 0), compiled in C (``_rls_kernel.c``: the sums sample
by sample, then a Cholesky solve per sample vectorised over the samples of
a block). It agrees with FILTERPY to ~1e-13 rad on
well-excited logs: forming H^T H squares the condition number, which stays
far from costing 1e-10 rad there. Both engines carry the same
information-form state (S_n, b_n, Theta_n) from one chunk to the next
(FILTERPY's S_n and b_n are direct weighted sums over the chunk).

Wind-up bound
-------------
Write ``A_n = S_n + w_n P_0^-1`` with S_n the lambda-weighted sum of H^T H and
w_n the prior's weight. Exact RLS has ``w_n = lambda^n``: with lambda < 1 and
a direction the motion does not excite, P grows as lambda^-n and overflows
after about 709 / (1 - lambda) samples. Both engines hold the weight at a
floor, ``w_n = max(lambda w_{n-1}, 1 / COVARIANCE_CAP)``, so that
``P_n <= COVARIANCE_CAP P_0`` always. Until ``lambda^n`` reaches the floor
(``ln(COVARIANCE_CAP) / (1 - lambda)`` samples: 13.8 million at the paper's
lambda = 1 - 1e-6) the recursion above is exact; afterwards it gains the
term ``(1 - lambda) P_0^-1 / COVARIANCE_CAP`` per sample (a pseudo-measurement
``Theta = 0``), which pulls unexcited directions back to the prior. The
diagnostics report the sample at which the floor was reached and the peak
growth of any variance over its prior.

Diagnostics
-----------
Streamed with the state, so a log processed in chunks needs no more memory
than one chunk: Theta decimated to about TRACE_POINTS blocks (with each
block's range, for the settling sample), diag(P) / diag(P_0) every
GROWTH_PROBE_STRIDE samples (wind-up), and at the end the eigen-analysis of
the accumulated information S_N (excitation, weak and unobservable
directions).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from enum import Enum
from typing import Any

import numpy as np
from plpipe.core import _rls_kernel
from plpipe.core.tiles import tiles
from plpipe.errors import ConfigError, NumericalError

COVARIANCE_CAP = 1e6  # [1] P never exceeds this multiple of P_0 (floor on the prior's weight)
WINDUP_GROWTH = 10.0  # [1] variance over prior variance above which wind-up is flagged
WEAK_DIRECTION_RATIO = 1e-4  # [1] information eigenvalue / largest at or below which a direction is weak
UNOBSERVABLE_RATIO = 1e-8  # [1] ... at or below which only second-order effects of the biases see it
CONDITION_LIMIT = 1.0 / np.finfo(float).eps  # [1] condition number reported for a singular matrix
CONVERGENCE_TOLERANCE_RAD = 1e-6  # [rad] default settling band around the final bias
TRACE_POINTS = 200  # [1] points of the convergence trace of a whole log
UPDATE_BLOCK_SAMPLES = 65_536  # [1] samples per engine call within rls_update: bounds the Theta/probe temporaries
DEFAULT_CHUNK_SAMPLES = 262_144  # [1] samples per rls_update call in rls_bias
GROWTH_PROBE_STRIDE = 16  # [1] diag(P) is evaluated every this many samples (and at trace block ends)
LARGEST_COMPONENTS = 3  # [1] eigenvector components named in a weak-direction warning


class RlsMode(Enum):
    """Which bias corrects sample n."""

    ONLINE = "online"  # Theta_n, as the paper (causal)
    OFFLINE = "offline"  # Theta_N, the final estimate, for every sample


class RlsEngine(Enum):
    """How the recursion is computed."""

    FAST = "fast"  # information form, vectorised over samples
    FILTERPY = "filterpy"  # filterpy KalmanFilter loop, the reference


# --- configuration helpers -------------------------------------------------------------


def _as_enum(kind: type[Enum], value: Any, where: str) -> Any:
    """``kind(value)``, or ConfigError listing the choices."""
    if isinstance(value, kind):
        return value
    try:
        return kind(value)
    except ValueError:
        choices = ", ".join(member.value for member in kind)
        raise ConfigError(f"must be one of {choices}, got {value!r}", where=where) from None


def check_forgetting_factor(forgetting_factor: float) -> float:
    """The forgetting factor lambda as a float in (0, 1], or ConfigError (Eq. 34)."""
    try:
        lam = float(forgetting_factor)
    except (TypeError, ValueError):
        lam = math.nan
    if not (math.isfinite(lam) and 0.0 < lam <= 1.0):
        raise ConfigError(f"forgetting factor must be in (0, 1], got {forgetting_factor!r}", where="forgetting_factor")
    return lam


def _positive_vector(values: Any, where: str) -> np.ndarray:
    """A 1-D array of finite positive floats, or ConfigError."""
    try:
        array = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.ndim != 1 or array.size == 0 or not np.all(np.isfinite(array)) or np.any(array <= 0.0):
        raise ConfigError(f"must be finite and positive numbers, got {values!r}", where=where)
    return array


def _joint_counts(joint_counts: Sequence[int]) -> np.ndarray:
    """Joint counts k_i as positive ints, or ConfigError."""
    counts = np.asarray(joint_counts)
    if counts.ndim != 1 or counts.size == 0 or counts.dtype.kind not in "iu" or np.any(counts <= 0):
        raise ConfigError(f"joint counts must be positive integers, got {list(joint_counts)!r}", where="joint_counts")
    return counts


def prior_variances(p0_per_system: Sequence[float], joint_counts: Sequence[int]) -> np.ndarray:
    """Diagonal of P_0: each system's p0 repeated for each of its joints (Eq. 36).

    Parameters
    ----------
    p0_per_system : sequence of float, length N
        Prior variance of every joint bias of system i [rad^2].
    joint_counts : sequence of int, length N
        Joints k_i of each system.

    Returns
    -------
    ndarray, shape (p,)
        Prior variances, p = sum k_i [rad^2].
    """
    p0 = _positive_vector(p0_per_system, "prior_variance")
    counts = _joint_counts(joint_counts)
    if p0.size != counts.size:
        raise ConfigError(f"{p0.size} prior variances for {counts.size} systems", where="prior_variance")
    return np.repeat(p0, counts)


def unknown_labels(system_names: Sequence[str], joint_counts: Sequence[int]) -> tuple[str, ...]:
    """Names of the unknowns, ``"<system>_bias<j>"`` with j from 1, in Theta order."""
    counts = _joint_counts(joint_counts)
    if len(system_names) != counts.size:
        raise ConfigError(f"{len(system_names)} system names for {counts.size} systems", where="system_names")
    return tuple(f"{name}_bias{j + 1}" for name, k in zip(system_names, counts) for j in range(int(k)))


def split_unknowns(theta: np.ndarray, joint_counts: Sequence[int]) -> list[np.ndarray]:
    """Split Theta into each system's joint biases (for Eq. 35).

    Parameters
    ----------
    theta : ndarray, shape (..., p)
        Biases of all systems, config order [rad].
    joint_counts : sequence of int, length N
        Joints k_i of each system, sum k_i = p.

    Returns
    -------
    list of ndarray, shapes (..., k_i)
        ``dtheta_i`` [rad], views into ``theta``.
    """
    counts = _joint_counts(joint_counts)
    theta = np.asarray(theta)
    if theta.shape[-1] != counts.sum():
        raise NumericalError(f"Theta has {theta.shape[-1]} unknowns, the systems have {int(counts.sum())} joints")
    return np.split(theta, np.cumsum(counts)[:-1], axis=-1)


# --- regressors (Eq. 32-33) --------------------------------------------------------------


def _check_finite(array: np.ndarray, name: str, first_sample: int = 0) -> None:
    """NumericalError naming the first sample of ``array`` (samples first) that is not finite."""
    finite = np.isfinite(array)
    if finite.all():
        return
    bad = ~finite.reshape(array.shape[0], -1).all(axis=1)
    if np.any(bad):
        raise NumericalError(f"{name} is not finite", where=f"sample {first_sample + int(np.argmax(bad))}")


def bias_regressors(
    jacobians: Sequence[np.ndarray], positions: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Stack Eq. 32 for N systems: ``H_n Theta = z_n`` (Eq. 33).

    For each non-reference system i, in order, two rows (x then y):
    ``[J_0, 0, ..., -J_i, ..., 0] Theta = x_i - x_0``.

    Parameters
    ----------
    jacobians : sequence of N ndarray, shapes (n, 2, k_i)
        Position Jacobian of each system at its measured angles [m/rad],
        reference first.
    positions : sequence of N ndarray, shapes (n, 2)
        End-effector (x, y) of each system at its measured angles [m].

    Returns
    -------
    H : ndarray, shape (n, 2 (N - 1), p)
        Regressors, p = sum k_i, columns in config order [m/rad]; a view
        of memory laid out samples last, as the FAST engine reads it.
    z : ndarray, shape (n, 2 (N - 1))
        Position differences x_i - x_0 [m], likewise.
    """
    if len(jacobians) < 2 or len(jacobians) != len(positions):
        raise NumericalError(f"need the Jacobians and positions of at least 2 systems, got {len(jacobians)} and {len(positions)}")
    jacobians = [np.asarray(j, dtype=float) for j in jacobians]
    positions = [np.asarray(x, dtype=float) for x in positions]
    n = jacobians[0].shape[0] if jacobians[0].ndim else 0
    for i, (jac, pos) in enumerate(zip(jacobians, positions)):
        if jac.ndim != 3 or jac.shape[:2] != (n, 2) or jac.shape[2] == 0 or pos.shape != (n, 2):
            raise NumericalError(f"system {i}: expected a Jacobian (n, 2, k) and positions (n, 2) with n = {n}, got {jac.shape} and {pos.shape}")
        _check_finite(jac, f"system {i} Jacobian")
        _check_finite(pos, f"system {i} position")
    offsets = np.cumsum([0] + [jac.shape[2] for jac in jacobians])
    H = np.zeros((2 * (len(jacobians) - 1), offsets[-1], n))  # samples last in memory (the RLS engine's layout)
    z = np.empty((2 * (len(jacobians) - 1), n))
    for i in range(1, len(jacobians)):
        rows = slice(2 * (i - 1), 2 * i)
        H[rows, : offsets[1]] = jacobians[0].transpose(1, 2, 0)  # J_0 dtheta_0
        np.negative(jacobians[i].transpose(1, 2, 0), out=H[rows, offsets[i] : offsets[i + 1]])  # - J_i dtheta_i
        z[rows] = (positions[i] - positions[0]).T  # = x_i - x_0
    return H.transpose(2, 0, 1), z.T


# --- state -------------------------------------------------------------------------------


def _frozen(array: np.ndarray) -> np.ndarray:
    """``array`` marked read-only, for the frozen dataclasses."""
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
    empty = _frozen(np.empty((0, unknowns)))
    return ConvergenceTrace(stride, _frozen(np.empty(0, dtype=np.int64)), empty, empty, empty, _frozen(np.empty(0)))


def _extend_trace(trace: ConvergenceTrace, first_sample: int, theta: np.ndarray, growth: np.ndarray) -> ConvergenceTrace:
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
        _frozen(np.r_[trace.block_end[:kept], first_sample + ends]),
        _frozen(np.concatenate([trace.theta[:kept], theta[ends]])),
        _frozen(np.concatenate([trace.low[:kept], low])),
        _frozen(np.concatenate([trace.high[:kept], high])),
        _frozen(np.r_[trace.growth[:kept], peak]),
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
    p0 = _positive_vector(prior_variance, "prior_variance")
    if isinstance(trace_stride, bool) or not isinstance(trace_stride, (int, np.integer)) or trace_stride < 1:
        raise ConfigError(f"trace stride must be a positive integer, got {trace_stride!r}", where="trace_stride")
    zeros = np.zeros(p0.size)
    return RlsState(
        _frozen(p0), _frozen(np.zeros((p0.size, p0.size))), _frozen(zeros), _frozen(zeros), _empty_trace(int(trace_stride), p0.size)
    )


# --- the two engines ---------------------------------------------------------------------


def _prior_weights(prior_weight: float, lam: float, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """w_n for the next ``samples`` samples, ``max(lambda w_{n-1}, 1 / COVARIANCE_CAP)``, and where the floor holds it."""
    decayed = prior_weight * lam ** np.arange(1.0, samples + 1.0)  # lambda^j w_0
    floored = decayed < 1.0 / COVARIANCE_CAP
    return np.where(floored, 1.0 / COVARIANCE_CAP, decayed), floored


def _fast_run(
    state: RlsState, H: np.ndarray, z: np.ndarray, lam: float, weights: np.ndarray, probes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The recursion in information form, compiled (``plpipe/core/_rls_kernel.c``).

    Returns S and b after the block, Theta (m, p) [rad] and diag(P_n) at the probes (len(probes), p) [rad^2].
    """
    information = np.array(state.information)  # carried in, updated in place
    information_vector = np.array(state.information_vector)
    theta = np.empty((state.unknowns, H.shape[0]))  # samples last: each unknown's history contiguous
    variance = np.empty((probes.size, state.unknowns))
    failed = _rls_kernel.information_recursion(
        np.ascontiguousarray(H.transpose(1, 2, 0)), np.ascontiguousarray(z.T),  # samples last (free if H was built so)
        lam, 1.0 / state.prior_variance, np.ascontiguousarray(weights), information, information_vector,
        np.ascontiguousarray(probes, dtype=np.int64), theta, variance, *H.shape,
    )
    if failed != _rls_kernel.NO_FAILURE:
        raise NumericalError(
            "the information matrix is not positive definite (prior variance too large for the excitation?)",
            where=f"sample {state.samples + failed}",
        )
    return information, information_vector, theta.T, variance


def _weighted_sums(state: RlsState, H: np.ndarray, z: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """S and b after the block by direct sums (reference engine): ``S_m = lambda^m S_0 + sum_n lambda^(m-1-n) H_n^T H_n``."""
    decay = lam ** np.arange(H.shape[0] - 1, -1.0, -1.0)  # lambda^(m-1-n)
    scale = lam ** H.shape[0]
    information = scale * state.information + np.einsum("n,nri,nrj->ij", decay, H, H)
    return information, scale * state.information_vector + np.einsum("n,nri,nr->i", decay, H, z)


def _filterpy_run(
    state: RlsState, H: np.ndarray, z: np.ndarray, lam: float, weights: np.ndarray, floored: np.ndarray, probes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The recursion sample by sample with filterpy's KalmanFilter (reference engine).

    Returns S and b after the block, Theta (m, p) [rad] and diag(P_n) at the probes (len(probes), p) [rad^2].
    """
    from filterpy.kalman import KalmanFilter
    from filterpy.kalman import update as kalman_update  # imported when the reference engine is used

    p = state.unknowns
    kf = KalmanFilter(dim_x=p, dim_z=H.shape[1])
    kf.F = np.eye(p)  # Theta is constant
    kf.Q = np.zeros((p, p))
    kf.R = np.eye(H.shape[1])  # R = I: the cost of Eq. 34
    kf.alpha = 1.0 / math.sqrt(lam)  # predict: P <- P / lambda
    kf.x = state.theta.reshape(p, 1).copy()
    kf.P = state.covariance()
    # information the floor adds at each sample: (w_n - lambda w_{n-1}) P_0^-1
    deficit = np.where(floored, weights - lam * np.r_[state.prior_weight, weights[:-1]], 0.0)
    theta = np.empty((H.shape[0], p))
    variance = np.empty((H.shape[0], p))
    for n in range(H.shape[0]):
        kf.predict()
        kf.update(z[n], H=H[n])
        if deficit[n] > 0.0:  # pseudo-measurement Theta = 0 carrying that information
            floor_rows = np.diag(np.sqrt(deficit[n] / state.prior_variance))
            kf.x, kf.P = kalman_update(kf.x, kf.P, np.zeros(p), np.eye(p), floor_rows)
        theta[n] = kf.x[:, 0]
        variance[n] = np.diag(kf.P)
    return (*_weighted_sums(state, H, z, lam), theta, variance[probes])


def _probes(first_sample: int, samples: int, trace_stride: int) -> np.ndarray:
    """Indices in the block of the samples where diag(P) is evaluated.

    Every GROWTH_PROBE_STRIDE-th sample of the log and the last of every trace
    block: fixed by the sample index alone, so chunking does not change them.
    """
    count = first_sample + np.arange(1, samples + 1)  # samples processed after each one
    return np.flatnonzero((count % GROWTH_PROBE_STRIDE == 0) | (count % trace_stride == 0))


def _solve_block(
    state: RlsState, H: np.ndarray, z: np.ndarray, lam: float, engine: RlsEngine, probes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """S and b after the block, prior weights (and where floored), Theta history and probe variances.

    Non-finite data surface here (NaN spreads through the sums, numpy's
    warnings about it are silenced); they are then located in H and z for
    the error message.
    """
    weights, floored = _prior_weights(state.prior_weight, lam, H.shape[0])
    with np.errstate(invalid="ignore", over="ignore"):
        try:
            if engine is RlsEngine.FAST:
                information, information_vector, theta, variance = _fast_run(state, H, z, lam, weights, probes)
            else:
                information, information_vector, theta, variance = _filterpy_run(state, H, z, lam, weights, floored, probes)
            bad = np.zeros(H.shape[0], dtype=bool)
            bad[probes] = ~np.isfinite(variance).all(axis=1)
            bad |= ~np.isfinite(theta).all(axis=1)
            if np.any(bad):
                raise NumericalError(
                    "the RLS estimate is not finite (regressors too large?)", where=f"sample {state.samples + int(np.argmax(bad))}"
                )
        except NumericalError:
            _check_finite(H, "H", state.samples)  # a bad input explains it better
            _check_finite(z, "z", state.samples)
            raise
    return information, information_vector, weights, floored, theta, variance


def _advance(state: RlsState, H: np.ndarray, z: np.ndarray, lam: float, engine: RlsEngine) -> tuple[RlsState, np.ndarray]:
    """One block of samples: the new state and Theta after each sample (m, p)."""
    probes = _probes(state.samples, H.shape[0], state.trace.stride)
    information, information_vector, weights, floored, theta, variance = _solve_block(state, H, z, lam, engine, probes)
    growth = variance / state.prior_variance  # P_jj / P0_jj at the probes
    per_sample = np.zeros(H.shape[0])
    per_sample[probes] = growth.max(axis=1, initial=0.0)
    peak = np.unravel_index(int(np.argmax(growth)), growth.shape) if probes.size else (0, 0)
    better_peak = bool(probes.size and growth[peak] > state.peak_growth)
    floor_sample = state.floor_sample
    if floor_sample is None and floored.any():
        floor_sample = state.samples + int(np.argmax(floored))
    new_state = RlsState(
        prior_variance=state.prior_variance,
        information=_frozen(information),
        information_vector=_frozen(information_vector),
        theta=_frozen(theta[-1]),
        trace=_extend_trace(state.trace, state.samples, theta, per_sample),
        samples=state.samples + H.shape[0],
        prior_weight=float(weights[-1]),
        floor_sample=floor_sample,
        peak_growth=float(growth[peak]) if better_peak else state.peak_growth,
        peak_growth_sample=state.samples + int(probes[peak[0]]) if better_peak else state.peak_growth_sample,
        peak_growth_unknown=int(peak[1]) if better_peak else state.peak_growth_unknown,
    )
    return new_state, theta


def _check_chunk(H: np.ndarray, z: np.ndarray, unknowns: int) -> tuple[np.ndarray, np.ndarray]:
    """H (m, q, p) and z (m, q) as float arrays of matching shapes, or NumericalError."""
    H = np.asarray(H, dtype=float)
    z = np.asarray(z, dtype=float)
    if H.ndim != 3 or H.shape[2] != unknowns or H.shape[1] == 0 or z.shape != H.shape[:2]:
        raise NumericalError(f"expected H of shape (m, q, {unknowns}) and z of shape (m, q), got {H.shape} and {z.shape}")
    return H, z


def rls_update(
    state: RlsState,
    H_chunk: np.ndarray,
    z_chunk: np.ndarray,
    forgetting_factor: float,
    engine: RlsEngine | str = RlsEngine.FAST,
) -> tuple[RlsState, np.ndarray]:
    """Run the recursion of Eq. 34 over the next chunk of samples.

    Processing a log chunk by chunk gives the same Theta as in one piece; the
    chunk may be of any length (it is worked through in blocks of
    UPDATE_BLOCK_SAMPLES, so temporaries stay small).

    Parameters
    ----------
    state : RlsState
        State after the previous chunk (or :func:`rls_initial_state`).
    H_chunk : ndarray, shape (m, q, p)
        Regressors of the chunk [m/rad] (see :func:`bias_regressors`).
    z_chunk : ndarray, shape (m, q)
        Position differences [m].
    forgetting_factor : float
        lambda in (0, 1] (Eq. 34).
    engine : RlsEngine or str
        FAST (information form) or FILTERPY (reference loop).

    Returns
    -------
    new_state : RlsState
        State after the chunk's last sample.
    theta_history : ndarray, shape (m, p)
        ``theta_history[j]`` is Theta after sample j of the chunk [rad].
    """
    lam = check_forgetting_factor(forgetting_factor)
    engine = _as_enum(RlsEngine, engine, "engine")
    H, z = _check_chunk(H_chunk, z_chunk, state.unknowns)
    history = np.empty((state.unknowns, H.shape[0])).T  # (m, p) view of memory laid out samples last
    for block in tiles(H.shape[0], UPDATE_BLOCK_SAMPLES):
        state, history[block] = _advance(state, H[block], z[block], lam, engine)
    return state, history


# --- diagnostics -------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    """Tuples (also nested in dicts) as lists, for JSON."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(item) for item in value]
    return value


@dataclass(frozen=True)
class WeakDirection:
    """A weakly excited (or unobservable) combination of biases.

    Attributes
    ----------
    eigenvalue : float
        Eigenvalue of the accumulated data information S_N [1/rad^2].
    relative : float
        ``eigenvalue / largest eigenvalue`` [1].
    prior_information : float
        ``v^T w_N P_0^-1 v``, the prior's information along it [1/rad^2].
    unobservable : bool
        ``relative <= UNOBSERVABLE_RATIO``: the data see it only through
        second-order effects (e.g. a common offset of all chains).
    held_by_prior : bool
        The prior holds it at least as firmly as the data hold their best
        direction (``prior_information >= largest eigenvalue``), e.g. a
        reference system given a tiny p0 to pin the common offset.
    components : tuple of float, length p
        Unit eigenvector v in Theta order, largest-magnitude component positive.
    """

    eigenvalue: float
    relative: float
    prior_information: float
    unobservable: bool
    held_by_prior: bool
    components: tuple[float, ...]

    def describe(self, labels: Sequence[str]) -> str:
        """The largest components as ``"0.577 a + 0.577 b + ..."``."""
        order = np.argsort(-np.abs(self.components))[:LARGEST_COMPONENTS]
        return " + ".join(f"{self.components[j]:.3g} {labels[j]}" for j in order).replace("+ -", "- ")


@dataclass(frozen=True)
class RlsDiagnostics:
    """What the user needs to judge the bias estimate (convergence, excitation, wind-up).

    Attributes
    ----------
    forgetting_factor : float
        lambda [1].
    engine : str
        Engine that computed Theta.
    samples : int
        Samples n.
    labels : tuple of str, length p
        Name of each unknown.
    prior_variance : tuple of float, length p
        Diagonal of P_0 [rad^2].
    final_variance : tuple of float, length p
        Diagonal of P_N after the last sample [rad^2].
    information_eigenvalues : tuple of float, length p
        Eigenvalues of S_N (lambda-weighted sum of H^T H, no prior), ascending [1/rad^2].
    condition_number, condition_number_with_prior : float
        Condition numbers of S_N and of ``A_N = S_N + w_N P_0^-1``
        (CONDITION_LIMIT when numerically singular) [1].
    weak_directions : tuple of WeakDirection
        Eigenvectors of S_N at or below WEAK_DIRECTION_RATIO of the largest,
        weakest first (warned about unless held by the prior).
    peak_variance_growth : float
        Largest ``P_jj / P0_jj`` over all samples [1].
    peak_variance_growth_sample : int
        Sample where it occurred.
    peak_variance_growth_label : str
        Unknown j whose variance it was.
    final_covariance_growth : float
        Largest eigenvalue of ``P_0^-1/2 P_N P_0^-1/2`` [1].
    windup : bool
        ``peak_variance_growth > WINDUP_GROWTH``: P grew past its prior
        (lambda < 1 with poor excitation).
    prior_floor_sample : int or None
        First sample at which the prior's weight was held at 1 / COVARIANCE_CAP.
    trace_samples : tuple of int, length K
        Sample index of each convergence-trace point.
    trace_theta : tuple of tuple of float, shape (K, p)
        Theta after those samples [rad].
    trace_variance_growth : tuple of float, length K
        Largest ``P_jj / P0_jj`` in each trace block [1].
    convergence_tolerance : tuple of float, length p
        Settling band of each unknown [rad].
    settled_after : tuple of int, length p
        First sample from which Theta_j stays within the band around its
        final value, resolved to the trace blocks (a block boundary; ``samples``
        if the last block still leaves the band).
    warnings : tuple of str
        Human-readable warnings for the log and the report.
    """

    forgetting_factor: float
    engine: str
    samples: int
    labels: tuple[str, ...]
    prior_variance: tuple[float, ...]
    final_variance: tuple[float, ...]
    information_eigenvalues: tuple[float, ...]
    condition_number: float
    condition_number_with_prior: float
    weak_directions: tuple[WeakDirection, ...]
    peak_variance_growth: float
    peak_variance_growth_sample: int
    peak_variance_growth_label: str
    final_covariance_growth: float
    windup: bool
    prior_floor_sample: int | None
    trace_samples: tuple[int, ...]
    trace_theta: tuple[tuple[float, ...], ...]
    trace_variance_growth: tuple[float, ...]
    convergence_tolerance: tuple[float, ...]
    settled_after: tuple[int, ...]
    warnings: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict (lists, floats, ints, str, bool, None)."""
        return _plain(asdict(self))


def _condition(eigenvalues: np.ndarray) -> float:
    """Largest over smallest eigenvalue of a PSD matrix, CONDITION_LIMIT if numerically singular."""
    largest, smallest = eigenvalues[-1], eigenvalues[0]
    if largest <= 0.0 or smallest * CONDITION_LIMIT <= largest:
        return float(CONDITION_LIMIT)
    return float(largest / smallest)


def _weak_directions(state: RlsState) -> tuple[np.ndarray, tuple[WeakDirection, ...]]:
    """Eigenvalues of S_N (ascending) and its weak directions, weakest first."""
    eigenvalues, vectors = np.linalg.eigh(state.information)
    largest = eigenvalues[-1]
    relative = np.clip(eigenvalues, 0.0, None) / largest if largest > 0.0 else np.zeros_like(eigenvalues)
    directions = []
    for j in np.flatnonzero(relative <= WEAK_DIRECTION_RATIO):
        vector = vectors[:, j] * np.sign(vectors[np.argmax(np.abs(vectors[:, j])), j])  # largest component positive
        prior_information = float(vector @ (state.prior_weight / state.prior_variance * vector))  # v^T w P_0^-1 v
        directions.append(
            WeakDirection(
                eigenvalue=float(eigenvalues[j]),
                relative=float(relative[j]),
                prior_information=prior_information,
                unobservable=bool(relative[j] <= UNOBSERVABLE_RATIO),
                held_by_prior=bool(prior_information >= largest),
                components=tuple(vector.tolist()),
            )
        )
    return eigenvalues, tuple(directions)


def _settled_after(trace: ConvergenceTrace, theta_final: np.ndarray, tolerance: np.ndarray, samples: int) -> np.ndarray:
    """First block start from which every later Theta_j is within ``tolerance`` of its final value."""
    outside = (trace.low < theta_final - tolerance) | (trace.high > theta_final + tolerance)  # (K, p)
    last_outside = np.where(outside.any(axis=0), outside.shape[0] - 1 - np.argmax(outside[::-1], axis=0), -1)
    return np.where(last_outside >= 0, trace.block_end[np.maximum(last_outside, 0)] + 1, 0).clip(max=samples)


def _warnings(diagnostics: dict[str, Any], state: RlsState, labels: Sequence[str]) -> tuple[str, ...]:
    """Human-readable warnings from the computed diagnostics."""
    messages = []
    if diagnostics["windup"]:
        floor = diagnostics["prior_floor_sample"]
        messages.append(
            f"covariance wind-up: the variance of {diagnostics['peak_variance_growth_label']} grew to "
            f"{diagnostics['peak_variance_growth']:.3g} x its prior at sample {diagnostics['peak_variance_growth_sample']} "
            f"(forgetting factor {diagnostics['forgetting_factor']:g} with poor excitation); P is kept below "
            f"{COVARIANCE_CAP:g} x P0" + ("" if floor is None else f" by holding the prior's weight from sample {floor} on")
        )
    for direction in (d for d in diagnostics["weak_directions"] if not d.held_by_prior):
        kind = "unobservable" if direction.unobservable else "weakly excited"
        messages.append(
            f"{kind} bias direction (information {direction.relative:.2e} of the largest): {direction.describe(labels)}"
        )
    unsettled = [labels[j] for j, sample in enumerate(diagnostics["settled_after"]) if sample >= state.samples]
    if unsettled:
        messages.append(f"not settled within the tolerance before the end of the log: {', '.join(unsettled)}")
    return tuple(messages)


def rls_diagnostics(
    state: RlsState,
    forgetting_factor: float,
    engine: RlsEngine | str = RlsEngine.FAST,
    convergence_tolerance: float | np.ndarray = CONVERGENCE_TOLERANCE_RAD,
    labels: Sequence[str] | None = None,
) -> RlsDiagnostics:
    """Convergence, excitation and wind-up of a finished (or partial) run.

    Parameters
    ----------
    state : RlsState
        State after the last chunk (at least one sample).
    forgetting_factor : float
        lambda used for the run.
    engine : RlsEngine or str
        Engine used for the run.
    convergence_tolerance : float or ndarray, shape (p,)
        Settling band of each unknown [rad].
    labels : sequence of str, length p, optional
        Names of the unknowns (see :func:`unknown_labels`); default ``unknown<j>``.

    Returns
    -------
    RlsDiagnostics
    """
    lam = check_forgetting_factor(forgetting_factor)
    engine = _as_enum(RlsEngine, engine, "engine")
    if state.samples == 0:
        raise NumericalError("no samples: the RLS diagnostics need at least one")
    tolerance = _positive_vector(convergence_tolerance, "convergence_tolerance")
    if tolerance.size not in (1, state.unknowns):
        raise ConfigError(f"{tolerance.size} tolerances for {state.unknowns} unknowns", where="convergence_tolerance")
    tolerance = np.broadcast_to(tolerance, (state.unknowns,))
    labels = tuple(labels) if labels is not None else tuple(f"unknown{j}" for j in range(state.unknowns))
    if len(labels) != state.unknowns:
        raise ConfigError(f"{len(labels)} labels for {state.unknowns} unknowns", where="labels")
    eigenvalues, weak = _weak_directions(state)
    scale = np.sqrt(state.prior_variance)
    with_prior = state.information_with_prior()
    final_variance = np.diag(state.covariance())
    final_growth = final_variance / state.prior_variance  # the last sample counts as a probe
    trace_growth = state.trace.growth.copy()
    trace_growth[-1] = max(trace_growth[-1], final_growth.max())
    if final_growth.max() > state.peak_growth:
        peak = (float(final_growth.max()), state.samples - 1, int(np.argmax(final_growth)))
    else:
        peak = (state.peak_growth, state.peak_growth_sample, state.peak_growth_unknown)
    values = {
        "forgetting_factor": lam,
        "engine": engine.value,
        "samples": state.samples,
        "labels": labels,
        "prior_variance": tuple(state.prior_variance.tolist()),
        "final_variance": tuple(final_variance.tolist()),
        "information_eigenvalues": tuple(eigenvalues.tolist()),
        "condition_number": _condition(eigenvalues),
        "condition_number_with_prior": _condition(np.linalg.eigvalsh(with_prior)),
        "weak_directions": weak,
        "peak_variance_growth": peak[0],
        "peak_variance_growth_sample": peak[1],
        "peak_variance_growth_label": labels[peak[2]],
        # lambda_max(P0^-1/2 P P0^-1/2) = 1 / lambda_min(P0^1/2 A P0^1/2)
        "final_covariance_growth": float(1.0 / np.linalg.eigvalsh(scale[:, None] * with_prior * scale[None, :])[0]),
        "windup": peak[0] > WINDUP_GROWTH,
        "prior_floor_sample": state.floor_sample,
        "trace_samples": tuple(state.trace.block_end.tolist()),
        "trace_theta": tuple(map(tuple, state.trace.theta.tolist())),
        "trace_variance_growth": tuple(trace_growth.tolist()),
        "convergence_tolerance": tuple(tolerance.tolist()),
        "settled_after": tuple(_settled_after(state.trace, state.theta, tolerance, state.samples).tolist()),
    }
    return RlsDiagnostics(**values, warnings=_warnings(values, state, labels))


# --- whole-array convenience and the correction mode ------------------------------------


@dataclass(frozen=True)
class RlsResult:
    """Bias estimate of a whole log.

    Attributes
    ----------
    theta_history : ndarray, shape (n, p)
        Theta after each sample (Theta_1 ... Theta_N) [rad].
    theta_final : ndarray, shape (p,)
        Theta_N [rad].
    covariance_final : ndarray, shape (p, p)
        P_N [rad^2].
    diagnostics : RlsDiagnostics
    """

    theta_history: np.ndarray
    theta_final: np.ndarray
    covariance_final: np.ndarray
    diagnostics: RlsDiagnostics


def rls_bias(
    H: np.ndarray,
    z: np.ndarray,
    forgetting_factor: float,
    prior_variance: np.ndarray,
    engine: RlsEngine | str = RlsEngine.FAST,
    chunk_size: int = DEFAULT_CHUNK_SAMPLES,
    convergence_tolerance: float | np.ndarray = CONVERGENCE_TOLERANCE_RAD,
    labels: Sequence[str] | None = None,
) -> RlsResult:
    """Joint-angle biases of every system from a whole log (Eq. 32-34).

    Parameters
    ----------
    H : ndarray, shape (n, q, p)
        Regressors [m/rad] (see :func:`bias_regressors`).
    z : ndarray, shape (n, q)
        Position differences [m].
    forgetting_factor : float
        lambda in (0, 1] (Eq. 34, 36).
    prior_variance : ndarray, shape (p,)
        Diagonal of P_0 [rad^2] (Eq. 36).
    engine : RlsEngine or str
        FAST or FILTERPY.
    chunk_size : int
        Samples per :func:`rls_update` call.
    convergence_tolerance : float or ndarray, shape (p,)
        Settling band of each unknown [rad].
    labels : sequence of str, length p, optional
        Names of the unknowns.

    Returns
    -------
    RlsResult
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ConfigError(f"chunk size must be a positive integer, got {chunk_size!r}", where="chunk_size")
    H = np.asarray(H, dtype=float)
    z = np.asarray(z, dtype=float)
    samples = H.shape[0] if H.ndim else 0
    if samples == 0:
        raise NumericalError("no samples: RLS needs at least one")
    state = rls_initial_state(prior_variance, trace_stride_for(samples))
    history = []
    for chunk in tiles(samples, chunk_size):
        state, theta = rls_update(state, H[chunk], z[chunk], forgetting_factor, engine)
        history.append(theta)
    return RlsResult(
        theta_history=np.concatenate(history),
        theta_final=state.theta,
        covariance_final=state.covariance(),
        diagnostics=rls_diagnostics(state, forgetting_factor, engine, convergence_tolerance, labels),
    )


def apply_mode(theta_history: np.ndarray, mode: RlsMode | str, theta_final: np.ndarray | None = None) -> np.ndarray:
    """The bias that corrects each sample (Eq. 35).

    Parameters
    ----------
    theta_history : ndarray, shape (n, p)
        Theta after each sample [rad].
    mode : RlsMode or str
        ONLINE: sample n uses Theta_n (the paper). OFFLINE: every sample uses Theta_N.
    theta_final : ndarray, shape (p,), optional
        Theta_N when ``theta_history`` is one chunk of a longer log; default
        its last row.

    Returns
    -------
    ndarray, shape (n, p)
        Bias per sample [rad]; for OFFLINE a read-only broadcast view.
    """
    mode = _as_enum(RlsMode, mode, "mode")
    theta_history = np.asarray(theta_history, dtype=float)
    if theta_history.ndim != 2:
        raise NumericalError(f"expected a Theta history of shape (n, p), got {theta_history.shape}")
    if mode is RlsMode.ONLINE:
        return theta_history
    if theta_final is None:
        if theta_history.shape[0] == 0:
            raise NumericalError("offline mode needs the final Theta: the history is empty")
        theta_final = theta_history[-1]
    theta_final = np.asarray(theta_final, dtype=float)
    if theta_final.shape != theta_history.shape[1:]:
        raise NumericalError(f"final Theta of shape {theta_final.shape} for a history of shape {theta_history.shape}")
    return np.broadcast_to(theta_final, theta_history.shape)
