"""What the user needs to judge an RLS bias estimate (Eq. 34-36): convergence, excitation and wind-up.

Streamed with the state (:class:`plpipe.core.rls_state.RlsState`), so a log
processed in blocks needs no more memory than one block: Theta decimated to
about TRACE_POINTS blocks (with each block's range, for the settling
sample), diag(P) / diag(P_0) at the probe samples (wind-up), and at the end
the eigen-analysis of the accumulated information S_N (excitation, weak and
unobservable directions). An "unobservable" direction is only very weakly
observable: the posture changes give it information of second order in the
posture variation (see :mod:`plpipe.core.rls`). Variances are P's, a gain
in rad^2 per m^2 of residual, not rad^2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from plpipe.core.rls_settings import RlsEngine
from plpipe.core.rls_state import COVARIANCE_CAP, ConvergenceTrace, RlsState, positive_vector
from plpipe.errors import ConfigError, NumericalError

WINDUP_GROWTH = 10.0  # [1] variance over prior variance above which wind-up is flagged
WEAK_DIRECTION_RATIO = 1e-4  # [1] information eigenvalue / largest at or below which a direction is weak
UNOBSERVABLE_RATIO = 1e-8  # [1] ... at or below which only second-order effects of the biases see it
CONDITION_LIMIT = 1.0 / np.finfo(float).eps  # [1] condition number reported for a singular matrix
CONVERGENCE_TOLERANCE_RAD = 1e-6  # [rad] default settling band around the final bias
LARGEST_COMPONENTS = 3  # [1] eigenvector components named in a weak-direction warning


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
    engine: RlsEngine = RlsEngine.FAST,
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
    engine : RlsEngine
        Engine used for the run.
    convergence_tolerance : float or ndarray, shape (p,)
        Settling band of each unknown [rad].
    labels : sequence of str, length p, optional
        Names of the unknowns (see :func:`plpipe.core.rls.unknown_labels`); default ``unknown<j>``.

    Returns
    -------
    RlsDiagnostics
    """
    if state.samples == 0:
        raise NumericalError("no samples: the RLS diagnostics need at least one")
    tolerance = positive_vector(convergence_tolerance, "convergence_tolerance")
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
        "forgetting_factor": float(forgetting_factor),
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
