"""Maximum-likelihood fusion of link-system positions (paper Section II-B).

Each system i gives a position ``x_i`` with a 2x2 resolution covariance
``Sigma_i`` (Eq. 5) and a weight ``n_i`` (Eq. 6: the manipulator enters as
``Sigma_0 / n``). Maximising the product of the Gaussian likelihoods (Eq. 10)
gives, generalised to N systems (Eq. 11-12)::

    Sigma = (sum_i n_i Sigma_i^-1)^-1
    xbar  = Sigma sum_i n_i Sigma_i^-1 x_i

Every 2x2 inverse is written in closed form over whole columns of samples.

Singular rule: a covariance counts as singular, and fusion refuses it, when
it is not positive definite or when ``det Sigma_i <= SINGULAR_RTOL * (trace
Sigma_i)^2``, i.e. its condition number exceeds about ``1 / SINGULAR_RTOL``
(a chain at or next to a singular posture).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from plpipe.errors import ConfigError, InputError, NumericalError

SINGULAR_RTOL = 1e-12  # [1] det / trace^2 at or below which Sigma_i is singular


@dataclass(frozen=True)
class FusedEstimate:
    """MLE position and its covariance, per sample (Eq. 11-12).

    Attributes
    ----------
    x, y : ndarray, shape (n,)
        Fused position ``xbar`` [m].
    sxx, sxy, syy : ndarray, shape (n,)
        Entries of the fused covariance ``Sigma`` [m^2].
    """

    x: np.ndarray
    y: np.ndarray
    sxx: np.ndarray
    sxy: np.ndarray
    syy: np.ndarray


def inverse_symmetric_2x2(
    axx: np.ndarray, axy: np.ndarray, ayy: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of symmetric 2x2 matrices, entry-wise over arrays.

    Parameters
    ----------
    axx, axy, ayy : ndarray, same shape
        Entries of ``A = [[axx, axy], [axy, ayy]]`` (any unit u).

    Returns
    -------
    ixx, ixy, iyy : ndarray
        Entries of ``A^-1`` [1/u]; the caller guarantees ``det A != 0``.
    """
    det = axx * ayy - axy * axy  # det A
    return ayy / det, -axy / det, axx / det  # A^-1 = adj(A) / det A


def information_matrix(
    sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray, weight: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted information ``n Sigma^-1`` of covariances (Eq. 12 terms).

    Parameters
    ----------
    sxx, sxy, syy : ndarray, shape (N, n)
        Covariance entries [m^2].
    weight : ndarray, shape (N,)
        Weights n_i [1].

    Returns
    -------
    ixx, ixy, iyy : ndarray, shape (N, n)
        Entries of ``n_i Sigma_i^-1`` [1/m^2].
    """
    ixx, ixy, iyy = inverse_symmetric_2x2(sxx, sxy, syy)
    w = np.asarray(weight, dtype=float)[:, np.newaxis]
    return w * ixx, w * ixy, w * iyy


def singular_samples(sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray) -> np.ndarray:
    """Where a covariance is singular by the module's rule.

    Parameters
    ----------
    sxx, sxy, syy : ndarray, same shape
        Covariance entries [m^2].

    Returns
    -------
    ndarray of bool
        True where Sigma is not positive definite or
        ``det <= SINGULAR_RTOL * trace^2``.
    """
    det = sxx * syy - sxy * sxy
    trace = sxx + syy
    return ~(sxx > 0.0) | ~(det > SINGULAR_RTOL * trace * trace)


def _as_stack(values: np.ndarray | Sequence[np.ndarray], label: str) -> np.ndarray:
    """Inputs as a float array of shape (N, n)."""
    stack = np.asarray(values, dtype=float)
    if stack.ndim != 2:
        raise InputError(f"{label} must have shape (systems, samples), got {stack.shape}", where=label)
    return stack


def _system_names(names: Sequence[str] | None, count: int) -> list[str]:
    """The given names, or ``system 0``, ``system 1``, ..."""
    if names is None:
        return [f"system {i}" for i in range(count)]
    if len(names) != count:
        raise ConfigError(f"{len(names)} names given for {count} systems", where="names")
    return list(names)


def _first_bad(bad: np.ndarray) -> tuple[int, int]:
    """(system, sample) of the earliest bad sample, first system at that sample."""
    sample = int(np.argmax(bad.any(axis=0)))
    return int(np.argmax(bad[:, sample])), sample


def _validate(stacks: dict[str, np.ndarray], weights: np.ndarray, names: list[str]) -> None:
    """Raise for mismatched shapes, bad weights, non-finite values or singular Sigma_i."""
    shape = stacks["x"].shape
    for label, stack in stacks.items():
        if stack.shape != shape:
            raise InputError(f"{label} has shape {stack.shape}, x has {shape}", where=label)
    if weights.shape != (shape[0],) or not np.all(np.isfinite(weights)) or np.any(weights <= 0.0):
        raise ConfigError(
            f"weights must be {shape[0]} finite positive numbers, got {weights.tolist()}", where="weights"
        )
    not_finite = ~np.logical_and.reduce([np.isfinite(stack) for stack in stacks.values()])
    if np.any(not_finite):
        system, sample = _first_bad(not_finite)
        raise InputError(f"non-finite position or covariance of system '{names[system]}'", where=f"sample {sample}")
    singular = singular_samples(stacks["sxx"], stacks["sxy"], stacks["syy"])
    if np.any(singular):
        system, sample = _first_bad(singular)
        raise NumericalError(
            f"covariance of system '{names[system]}' is singular or not positive definite "
            f"(a singular posture?): sxx={stacks['sxx'][system, sample]:.3e}, "
            f"sxy={stacks['sxy'][system, sample]:.3e}, syy={stacks['syy'][system, sample]:.3e} m^2",
            where=f"sample {sample}",
        )


def fuse_mle(
    x: np.ndarray | Sequence[np.ndarray],
    y: np.ndarray | Sequence[np.ndarray],
    sxx: np.ndarray | Sequence[np.ndarray],
    sxy: np.ndarray | Sequence[np.ndarray],
    syy: np.ndarray | Sequence[np.ndarray],
    weights: np.ndarray | Sequence[float],
    names: Sequence[str] | None = None,
) -> FusedEstimate:
    """Maximum-likelihood fusion of N systems' positions (Eq. 11-12).

    Parameters
    ----------
    x, y : ndarray, shape (N, n), or N arrays of shape (n,)
        Position measured by each of N systems at n samples [m].
    sxx, sxy, syy : ndarray, shape (N, n), or N arrays of shape (n,)
        Entries of each system's resolution covariance Sigma_i [m^2].
    weights : ndarray, shape (N,)
        Weight n_i of each system (n on the manipulator, 1 on a PL) [1].
    names : sequence of str, optional
        System names used in error messages.

    Returns
    -------
    FusedEstimate
        ``xbar`` and ``Sigma`` per sample.

    Raises
    ------
    InputError
        Mismatched shapes or a non-finite value (names system and sample).
    ConfigError
        Weights not finite and positive, or wrong number of names.
    NumericalError
        Some Sigma_i is singular by the module's rule (names the system and
        the earliest such sample; at that sample, the first such system).
    """
    inputs = {"x": x, "y": y, "sxx": sxx, "sxy": sxy, "syy": syy}
    stacks = {label: _as_stack(values, label) for label, values in inputs.items()}
    weights = np.asarray(weights, dtype=float)
    _validate(stacks, weights, _system_names(names, stacks["x"].shape[0]))
    ixx, ixy, iyy = information_matrix(stacks["sxx"], stacks["sxy"], stacks["syy"], weights)
    px, py = stacks["x"], stacks["y"]
    bx = np.sum(ixx * px + ixy * py, axis=0)  # b = sum_i n_i Sigma_i^-1 x_i
    by = np.sum(ixy * px + iyy * py, axis=0)
    # Sigma = (sum_i n_i Sigma_i^-1)^-1
    fxx, fxy, fyy = inverse_symmetric_2x2(ixx.sum(axis=0), ixy.sum(axis=0), iyy.sum(axis=0))
    return FusedEstimate(
        x=fxx * bx + fxy * by,  # xbar = Sigma b
        y=fxy * bx + fyy * by,
        sxx=fxx,
        sxy=fxy,
        syy=fyy,
    )
