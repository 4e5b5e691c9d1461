"""Joint-angle bias removal by recursive least squares (paper Section IV-C/IV-D, Eq. 32-36).

All systems see one end-effector, so for every non-reference system i (config
order) ``J_0 dtheta_0 - J_i dtheta_i = x_i - x_0`` (Eq. 32 generalised to N
systems), with J and x at the measured angles. Stacked per sample this is
``H_n Theta = z_n`` (Eq. 33), ``Theta = [dtheta_0; ...; dtheta_{N-1}]``, and
Theta is estimated by RLS with forgetting factor lambda (Eq. 34)::

    K_n     = P_{n-1} H_n^T (lambda I + H_n P_{n-1} H_n^T)^-1
    Theta_n = Theta_{n-1} + K_n (z_n - H_n Theta_{n-1})
    P_n     = (P_{n-1} - K_n H_n P_{n-1}) / lambda,     Theta_0 = 0,  P_0 = diag(p0)

Every residual is weighted with the identity, so P (and P_0) is a gain in
rad^2 per m^2 of residual, not a covariance in rad^2: it is the covariance of
Theta only if the residual noise of Eq. 32 has a variance of 1 m^2. With a
residual noise sigma [m] the covariance is sigma^2 P, and a prior of
standard deviation s [rad] is p0 = (s / sigma)^2. The corrected angles are
``theta + dtheta`` (Eq. 35).

What the estimate can and cannot see
------------------------------------
Eq. 32 holds only differences of the chains' positions. A bias change that
moves every end-effector by the same vector at one posture leaves no
difference there, yet it is weakly observable, not undetectable: at another
posture each chain's Jacobian has changed in its own way, so the same change
leaves differences first order in the bias and in the change of posture,
and its information (their square) is second order in the posture
variation. These are the weak and unobservable directions of the
diagnostics (:mod:`plpipe.core.rls_diagnostics`); a small prior of a chain
known to be accurate (``rls_p0``) anchors them. The paper prints Eq. 25's
factor as r where Table II needs r^2 (:mod:`plpipe.core.resolution`).

Engines
-------
``FILTERPY`` (reference) runs filterpy's KalmanFilter sample by sample with
F = I, Q = 0, R = I and fading memory alpha = 1/sqrt(lambda): its predict step
gives P/lambda and its update the gain above, the same recursion.
``FAST`` (default) uses the equivalent information form::

    A_n = lambda A_{n-1} + H_n^T H_n,   b_n = lambda b_{n-1} + H_n^T z_n,   Theta_n = A_n^-1 b_n

(A_0 = P_0^-1, b_0 = 0), by the compiled kernel (``_rls_kernel.c``: the sums
sample by sample, then a Cholesky solve per sample vectorised over the
samples of a block) or its numpy fallback, the same numbers to 1e-12
(:mod:`plpipe.core.rls_kernel`). It agrees with FILTERPY to ~1e-13 rad on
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

Driver
------
:class:`RlsStream` is the one driver: it takes a log block by block (the
caller's blocks, and a function giving each block's regressors), advances
the state over them with :func:`rls_update` and hands each block back with
the bias that corrects its samples (online: Theta_n; offline: Theta_N, after
a first pass). The bias stage and :func:`rls_bias` (whole arrays) use it.
The state and the diagnostics are in :mod:`plpipe.core.rls_state` and
:mod:`plpipe.core.rls_diagnostics`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
from plpipe.core.rls_diagnostics import CONVERGENCE_TOLERANCE_RAD, RlsDiagnostics, rls_diagnostics
from plpipe.core.rls_kernel import NO_FAILURE, selected_kernel
from plpipe.core.rls_settings import RlsEngine, RlsKernel, RlsMode
from plpipe.core.rls_state import COVARIANCE_CAP, RlsState, extend_trace, frozen, positive_vector, rls_initial_state, trace_stride_for
from plpipe.core.tiles import tiles
from plpipe.errors import ConfigError, NumericalError, plain

UPDATE_BLOCK_SAMPLES = 65_536  # [1] samples per engine call within rls_update: bounds the Theta/probe temporaries
DEFAULT_CHUNK_SAMPLES = 262_144  # [1] samples per block of rls_bias
GROWTH_PROBE_STRIDE = 16  # [1] diag(P) is evaluated every this many samples (and at trace block ends)

Block = TypeVar("Block")  # a block of the caller's log (RlsStream hands it back with its bias)

def _joint_counts(joint_counts: Sequence[int]) -> np.ndarray:
    """Joint counts k_i as positive ints, or ConfigError."""
    counts = np.asarray(joint_counts)
    if counts.ndim != 1 or counts.size == 0 or counts.dtype.kind not in "iu" or np.any(counts <= 0):
        raise ConfigError(f"joint counts must be positive integers, got {plain(list(joint_counts))}", where="joint_counts")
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
    p0 = positive_vector(p0_per_system, "prior_variance")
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
    jacobians: Sequence[np.ndarray], positions: Sequence[np.ndarray], out: np.ndarray | None = None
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
    out : ndarray, shape (2 (N - 1), p, n), optional
        C-contiguous memory to write H into, every element of it (the
        previous call's ``H.transpose(1, 2, 0)`` when n is the same: 19 MB
        for 65536 samples of three 3-joint chains, freshly allocated and
        zeroed otherwise).

    Returns
    -------
    H : ndarray, shape (n, 2 (N - 1), p)
        Regressors, p = sum k_i, columns in config order [m/rad]; a view
        of memory laid out samples last, as the FAST engine reads it
        (of ``out`` when given).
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
    shape = (2 * (len(jacobians) - 1), int(offsets[-1]), n)
    if out is None:
        H = np.zeros(shape)  # samples last in memory (the RLS engine's layout)
    elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise NumericalError(f"out must be C-contiguous float64 of shape {shape}, got {out.dtype} {out.shape}")
    else:
        H = out
        H[...] = 0.0
    z = np.empty((2 * (len(jacobians) - 1), n))
    for i in range(1, len(jacobians)):
        rows = slice(2 * (i - 1), 2 * i)
        H[rows, : offsets[1]] = jacobians[0].transpose(1, 2, 0)  # J_0 dtheta_0
        np.negative(jacobians[i].transpose(1, 2, 0), out=H[rows, offsets[i] : offsets[i + 1]])  # - J_i dtheta_i
        z[rows] = (positions[i] - positions[0]).T  # = x_i - x_0
    return H.transpose(2, 0, 1), z.T


# --- the two engines and one step ----------------------------------------------------------


@functools.lru_cache(maxsize=4)
def _decay(forgetting_factor: float, samples: int) -> np.ndarray:
    """``lambda^j`` for j = 1 ... samples (read-only), computed once for the equal blocks of a log [1]."""
    return frozen(forgetting_factor ** np.arange(1.0, samples + 1.0))


def _prior_weights(prior_weight: float, forgetting_factor: float, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """w_n for the next ``samples`` samples, ``max(lambda w_{n-1}, 1 / COVARIANCE_CAP)``, and where the floor holds it."""
    decayed = prior_weight * _decay(float(forgetting_factor), samples)  # lambda^j w_0
    floored = decayed < 1.0 / COVARIANCE_CAP
    return np.where(floored, 1.0 / COVARIANCE_CAP, decayed), floored


def _fast_run(
    state: RlsState, H: np.ndarray, z: np.ndarray, forgetting_factor: float, weights: np.ndarray, probes: np.ndarray,
    theta: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recursion in information form, by this process's kernel (see :mod:`plpipe.core.rls_kernel`).

    Writes Theta into ``theta`` (m, p) [rad] (samples adjacent in memory); returns S and b after the block
    and diag(P_n) at the probes (len(probes), p) [rad^2].
    """
    information = np.array(state.information)  # carried in, updated in place
    information_vector = np.array(state.information_vector)
    variance = np.empty((probes.size, state.unknowns))
    failed = selected_kernel().run(
        H.transpose(1, 2, 0), z.T,  # samples last: views, copied by the kernel only if the samples are not adjacent
        forgetting_factor, 1.0 / state.prior_variance, np.ascontiguousarray(weights), information, information_vector,
        np.ascontiguousarray(probes, dtype=np.int64), theta.T, variance,
    )
    if failed != NO_FAILURE:
        raise NumericalError(
            "the information matrix is not positive definite (prior variance too large for the excitation?)",
            where=f"sample {state.samples + failed}",
        )
    return information, information_vector, variance


def _weighted_sums(state: RlsState, H: np.ndarray, z: np.ndarray, forgetting_factor: float) -> tuple[np.ndarray, np.ndarray]:
    """S and b after the block by direct sums (reference engine): ``S_m = lambda^m S_0 + sum_n lambda^(m-1-n) H_n^T H_n``."""
    decay = forgetting_factor ** np.arange(H.shape[0] - 1, -1.0, -1.0)  # lambda^(m-1-n)
    scale = forgetting_factor ** H.shape[0]
    information = scale * state.information + np.einsum("n,nri,nrj->ij", decay, H, H)
    return information, scale * state.information_vector + np.einsum("n,nri,nr->i", decay, H, z)


def _filterpy_run(
    state: RlsState, H: np.ndarray, z: np.ndarray, forgetting_factor: float, weights: np.ndarray, floored: np.ndarray, probes: np.ndarray,
    theta: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recursion sample by sample with filterpy's KalmanFilter (reference engine).

    Writes Theta into ``theta`` (m, p) [rad]; returns S and b after the block and diag(P_n) at the probes
    (len(probes), p) [rad^2].
    """
    from filterpy.kalman import KalmanFilter
    from filterpy.kalman import update as kalman_update  # imported when the reference engine is used

    p = state.unknowns
    kf = KalmanFilter(dim_x=p, dim_z=H.shape[1])
    kf.F = np.eye(p)  # Theta is constant
    kf.Q = np.zeros((p, p))
    kf.R = np.eye(H.shape[1])  # R = I: the cost of Eq. 34
    kf.alpha = 1.0 / math.sqrt(forgetting_factor)  # predict: P <- P / lambda
    kf.x = state.theta.reshape(p, 1).copy()
    kf.P = state.covariance()
    # information the floor adds at each sample: (w_n - lambda w_{n-1}) P_0^-1
    deficit = np.where(floored, weights - forgetting_factor * np.r_[state.prior_weight, weights[:-1]], 0.0)
    variance = np.empty((H.shape[0], p))
    for n in range(H.shape[0]):
        kf.predict()
        kf.update(z[n], H=H[n])
        if deficit[n] > 0.0:  # pseudo-measurement Theta = 0 carrying that information
            floor_rows = np.diag(np.sqrt(deficit[n] / state.prior_variance))
            kf.x, kf.P = kalman_update(kf.x, kf.P, np.zeros(p), np.eye(p), floor_rows)
        theta[n] = kf.x[:, 0]
        variance[n] = np.diag(kf.P)
    return (*_weighted_sums(state, H, z, forgetting_factor), variance[probes])


def _probes(first_sample: int, samples: int, trace_stride: int) -> np.ndarray:
    """Indices in the block of the samples where diag(P) is evaluated.

    Every GROWTH_PROBE_STRIDE-th sample of the log and the last of every trace
    block: fixed by the sample index alone, so chunking does not change them.
    """
    probe = np.zeros(samples, dtype=bool)
    for stride in (GROWTH_PROBE_STRIDE, trace_stride):
        probe[-(first_sample + 1) % stride :: stride] = True  # first_sample + j + 1 a multiple of the stride
    return np.flatnonzero(probe)


def _solve_block(
    state: RlsState, H: np.ndarray, z: np.ndarray, forgetting_factor: float, engine: RlsEngine, probes: np.ndarray,
    theta: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """S and b after the block, prior weights (and where floored) and probe variances; the Theta history into ``theta``.

    Non-finite data surface here (NaN spreads through the sums, numpy's
    warnings about it are silenced); they are then located in H and z for
    the error message.
    """
    weights, floored = _prior_weights(state.prior_weight, forgetting_factor, H.shape[0])
    with np.errstate(invalid="ignore", over="ignore"):
        try:
            if engine is RlsEngine.FAST:
                information, information_vector, variance = _fast_run(state, H, z, forgetting_factor, weights, probes, theta)
            elif engine is RlsEngine.FILTERPY:
                information, information_vector, variance = _filterpy_run(state, H, z, forgetting_factor, weights, floored, probes, theta)
            else:  # a programming error: settings are parsed into their enums where they enter
                raise TypeError(f"engine must be an RlsEngine, got {engine!r}")
            bad = np.zeros(H.shape[0], dtype=bool)
            if not (np.isfinite(np.sum(theta)) and np.isfinite(np.sum(variance))):  # finite sums: every value is finite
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
    return information, information_vector, weights, floored, variance


def _advance(state: RlsState, H: np.ndarray, z: np.ndarray, forgetting_factor: float, engine: RlsEngine, theta: np.ndarray) -> RlsState:
    """One block of samples: the new state; Theta after each sample into ``theta`` (m, p), samples adjacent in memory."""
    probes = _probes(state.samples, H.shape[0], state.trace.stride)
    information, information_vector, weights, floored, variance = _solve_block(state, H, z, forgetting_factor, engine, probes, theta)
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
        information=frozen(information),
        information_vector=frozen(information_vector),
        theta=frozen(theta[-1]),
        trace=extend_trace(state.trace, state.samples, theta, per_sample),
        samples=state.samples + H.shape[0],
        prior_weight=float(weights[-1]),
        floor_sample=floor_sample,
        peak_growth=float(growth[peak]) if better_peak else state.peak_growth,
        peak_growth_sample=state.samples + int(probes[peak[0]]) if better_peak else state.peak_growth_sample,
        peak_growth_unknown=int(peak[1]) if better_peak else state.peak_growth_unknown,
    )
    return new_state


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
    engine: RlsEngine = RlsEngine.FAST,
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
    engine : RlsEngine
        FAST (information form) or FILTERPY (reference loop).

    Returns
    -------
    new_state : RlsState
        State after the chunk's last sample.
    theta_history : ndarray, shape (m, p)
        ``theta_history[j]`` is Theta after sample j of the chunk [rad].
    """
    H, z = _check_chunk(H_chunk, z_chunk, state.unknowns)
    history = np.empty((state.unknowns, H.shape[0])).T  # (m, p) view of memory laid out samples last
    for block in tiles(H.shape[0], UPDATE_BLOCK_SAMPLES):
        state = _advance(state, H[block], z[block], forgetting_factor, engine, history[block])
    return state, history


# --- the driver --------------------------------------------------------------------------


class RlsStream(Generic[Block]):
    """The recursion of Eq. 34 over a log in blocks, each block handed back with the bias that corrects it (Eq. 35).

    Iterate it once. ONLINE: each block as soon as its samples are
    estimated, with Theta_n for sample n. OFFLINE: a first pass over all
    blocks estimates Theta_N, then a second pass hands every block back with
    it. Afterwards :attr:`state` is the final state; :meth:`diagnostics`
    describes it.

    Parameters
    ----------
    blocks : callable returning an iterable of Block
        The log in consecutive blocks; called once (ONLINE) or twice (OFFLINE).
    regressors : callable Block -> iterable of (H, z)
        The regressors of a block's samples in order, in pieces of any
        length (bounding the memory of H): H (m, q, p) [m/rad], z (m, q) [m]
        (see :func:`bias_regressors`).
    forgetting_factor : float
        lambda in (0, 1] (Eq. 34), checked where the settings enter.
    prior_variance : ndarray, shape (p,)
        Diagonal of P_0 [rad^2] (Eq. 36).
    mode : RlsMode
        Which bias corrects sample n.
    engine : RlsEngine
        FAST (information form) or FILTERPY (reference loop).
    samples : int
        Length of the whole log (sets the convergence trace's stride).

    Attributes
    ----------
    state : RlsState
        After the samples estimated so far.
    """

    def __init__(
        self,
        blocks: Callable[[], Iterable[Block]],
        regressors: Callable[[Block], Iterable[tuple[np.ndarray, np.ndarray]]],
        forgetting_factor: float,
        prior_variance: np.ndarray,
        mode: RlsMode,
        engine: RlsEngine,
        samples: int,
    ):
        if not isinstance(mode, RlsMode):  # a programming error: settings are parsed into their enums where they enter
            raise TypeError(f"mode must be an RlsMode, got {mode!r}")
        self._blocks, self._regressors = blocks, regressors
        self.forgetting_factor, self.mode, self.engine = forgetting_factor, mode, engine
        self.state = rls_initial_state(prior_variance, trace_stride_for(max(samples, 1)))

    def __iter__(self) -> Iterator[tuple[Block, np.ndarray]]:
        """(block, bias): bias of shape (m, p) Theta_n (ONLINE), or shape (p,) Theta_N for all its samples (OFFLINE) [rad]."""
        if self.mode is RlsMode.ONLINE:
            for block in self._blocks():
                yield block, self._estimate(block)
            return
        for block in self._blocks():
            self._estimate(block)
        for block in self._blocks():
            yield block, self.state.theta

    def _estimate(self, block: Block) -> np.ndarray:
        """Advance the state over the block's samples; Theta after each of them, shape (m, p) [rad].

        The array is column-major: each unknown's m values are contiguous, as
        the columns of a table hold them and as Eq. 35 adds them to the angles.
        """
        history = []
        for H, z in self._regressors(block):
            self.state, theta = rls_update(self.state, H, z, self.forgetting_factor, self.engine)
            history.append(theta)
        columns = np.empty((self.state.unknowns, sum(theta.shape[0] for theta in history)))  # (p, m)
        return np.concatenate(history, out=columns.T) if history else columns.T

    @property
    def kernel(self) -> RlsKernel | None:
        """The kernel computing the recursion in this process (None: the FILTERPY loop)."""
        return selected_kernel().kernel if self.engine is RlsEngine.FAST else None

    def diagnostics(
        self, labels: Sequence[str] | None = None, convergence_tolerance: float | np.ndarray = CONVERGENCE_TOLERANCE_RAD
    ) -> RlsDiagnostics:
        """Convergence, excitation and wind-up of the samples estimated so far (see :func:`rls_diagnostics`)."""
        return rls_diagnostics(self.state, self.forgetting_factor, self.engine, convergence_tolerance, labels)


# --- whole arrays -----------------------------------------------------------------------------


@dataclass(frozen=True)
class RlsResult:
    """Bias estimate of a whole log.

    Attributes
    ----------
    bias : ndarray, shape (n, p)
        The bias correcting each sample: Theta_n (ONLINE), Theta_N (OFFLINE) [rad].
    state : RlsState
        After the last sample: ``state.theta`` is Theta_N, ``state.covariance()`` P_N.
    diagnostics : RlsDiagnostics
    """

    bias: np.ndarray
    state: RlsState
    diagnostics: RlsDiagnostics


def rls_bias(
    H: np.ndarray,
    z: np.ndarray,
    forgetting_factor: float,
    prior_variance: np.ndarray,
    engine: RlsEngine = RlsEngine.FAST,
    mode: RlsMode = RlsMode.ONLINE,
    chunk_size: int = DEFAULT_CHUNK_SAMPLES,
    convergence_tolerance: float | np.ndarray = CONVERGENCE_TOLERANCE_RAD,
    labels: Sequence[str] | None = None,
) -> RlsResult:
    """Joint-angle biases of every system from a whole log (Eq. 32-35): :class:`RlsStream` over slices of the arrays.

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
    engine : RlsEngine
        FAST or FILTERPY.
    mode : RlsMode
        Which bias corrects sample n.
    chunk_size : int
        Samples per block.
    convergence_tolerance : float or ndarray, shape (p,)
        Settling band of each unknown [rad].
    labels : sequence of str, length p, optional
        Names of the unknowns.

    Returns
    -------
    RlsResult
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ConfigError(f"chunk size must be a positive integer, got {plain(chunk_size)}", where="chunk_size")
    H = np.asarray(H, dtype=float)
    z = np.asarray(z, dtype=float)
    samples = H.shape[0] if H.ndim else 0
    if samples == 0:
        raise NumericalError("no samples: RLS needs at least one")
    stream = RlsStream(
        lambda: tiles(samples, chunk_size), lambda part: [(H[part], z[part])],
        forgetting_factor, prior_variance, mode, engine, samples,
    )
    bias = np.concatenate([np.broadcast_to(theta, (H[part].shape[0], H.shape[2])) for part, theta in stream])
    return RlsResult(bias=bias, state=stream.state, diagnostics=stream.diagnostics(labels, convergence_tolerance))
