"""Maximum-likelihood fusion of link-system positions (paper Section II-B).

Each system i gives a position ``x_i`` with a 2x2 resolution covariance
``Sigma_i`` (Eq. 5) and a weight ``n_i`` (Eq. 6: the manipulator enters as
``Sigma_0 / n``). Maximising the product of the Gaussian likelihoods (Eq. 10)
gives, generalised to N systems (Eq. 11-12)::

    Sigma = (sum_i n_i Sigma_i^-1)^-1
    xbar  = Sigma sum_i n_i Sigma_i^-1 x_i

Every 2x2 inverse is written in closed form over columns of samples, taken a
cache-sized tile at a time (:mod:`plpipe.core.tiles`; the same numbers as
on the whole columns at once). The input
checks run on sums and minima; only when one fails are the stacked masks
built that name the system and the sample; a non-finite value anywhere is
reported before a singular Sigma_i anywhere.

Where it is installed, the compiled kernel ``_fusion_kernel.c`` fuses every
sample in one pass, with the same bits as :func:`_fuse_tile` (its
specification); a sample it finds non-finite or not clearly regular sends the
whole input to the numpy code, whose checks name it. The environment
variable ``PLPIPE_FUSION_KERNEL`` chooses (``compiled``, ``numpy``, unset:
the kernel if installed; :mod:`plpipe.core.extensions`).

Singular rule: a covariance counts as singular, and fusion refuses it, when
it is not positive definite or when ``det Sigma_i <= SINGULAR_RTOL * (trace
Sigma_i)^2``, i.e. its condition number exceeds about ``1 / SINGULAR_RTOL``
(a chain at or next to a singular posture).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import reduce
from types import ModuleType

import numpy as np
from plpipe.core.extensions import load_extension
from plpipe.core.tiles import tiles
from plpipe.errors import ConfigError, InputError, NumericalError

SINGULAR_RTOL = 1e-12  # [1] det / trace^2 at or below which Sigma_i is singular
COVARIANCE_LABELS = ("sxx", "sxy", "syy")
KERNEL_VARIABLE = "PLPIPE_FUSION_KERNEL"  # environment variable choosing the fusion's kernel (compiled, numpy)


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
    return _inverse_given_det(axx, axy, ayy, _determinant(axx, axy, ayy))


def _determinant(axx: np.ndarray, axy: np.ndarray, ayy: np.ndarray) -> np.ndarray:
    """``det A = axx ayy - axy^2`` of symmetric 2x2 matrices."""
    det = axx * ayy
    det -= axy * axy  # det A = axx ayy - axy^2
    return det


def _inverse_given_det(
    axx: np.ndarray, axy: np.ndarray, ayy: np.ndarray, det: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A^-1 = adj(A) / det A`` entry-wise, det given."""
    return ayy / det, -axy / det, axx / det


def _weighted_information(
    sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray, det: np.ndarray, weight: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n Sigma^-1`` entry-wise from the entries, det Sigma and n (broadcast)."""
    ixx, ixy, iyy = _inverse_given_det(sxx, sxy, syy, det)
    ixx *= weight  # n Sigma^-1
    ixy *= weight
    iyy *= weight
    return ixx, ixy, iyy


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


def _as_rows(values: np.ndarray | Sequence[np.ndarray], label: str) -> list[np.ndarray]:
    """Inputs as N float arrays of one shape (n,): the caller's own arrays when given so (no stacking copy)."""
    if not isinstance(values, np.ndarray) and all(isinstance(v, np.ndarray) and v.ndim == 1 for v in values):
        rows = [np.asarray(v, dtype=float) for v in values]
        if rows and all(row.shape == rows[0].shape for row in rows):
            return rows
    return list(_as_stack(values, label))  # rows of an (N, n) array, or the shape error


def _shape(rows: list[np.ndarray]) -> tuple[int, ...]:
    """(N, n) of N rows."""
    return (len(rows), *rows[0].shape) if rows else (0,)


def _stacks(rows: dict[str, list[np.ndarray]], labels: Iterable[str]) -> dict[str, np.ndarray]:
    """The named inputs stacked (N, n), to locate a bad sample."""
    return {label: np.asarray(rows[label]) for label in labels}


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


def _check_layout(rows: dict[str, list[np.ndarray]], weights: np.ndarray) -> None:
    """Raise for mismatched shapes, no systems or bad weights."""
    shape = _shape(rows["x"])
    for label, label_rows in rows.items():
        if _shape(label_rows) != shape:
            raise InputError(f"{label} has shape {_shape(label_rows)}, x has {shape}", where=label)
    if shape[0] == 0:
        raise ConfigError("fusion needs at least one system", where="weights")
    if weights.shape != (shape[0],) or not np.all(np.isfinite(weights)) or np.any(weights <= 0.0):
        raise ConfigError(
            f"weights must be {shape[0]} finite positive numbers, got {weights.tolist()}", where="weights"
        )


def _all_finite(rows: dict[str, list[np.ndarray]]) -> bool:
    """True when every value is finite: a finite sum proves it without a mask (False may be an overflow)."""
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow only sends the caller to the exact check
        return all(np.isfinite(np.sum(row)) for label_rows in rows.values() for row in label_rows)


def _refuse_non_finite(stacks: dict[str, np.ndarray], names: list[str]) -> None:
    """Raise InputError at the earliest non-finite value, if any (first system at that sample)."""
    not_finite = ~np.logical_and.reduce([np.isfinite(stack) for stack in stacks.values()])
    if np.any(not_finite):
        system, sample = _first_bad(not_finite)
        raise InputError(f"non-finite position or covariance of system '{names[system]}'", where=f"sample {sample}")


def _clearly_regular(sxx: np.ndarray, syy: np.ndarray, det: np.ndarray) -> bool:
    """True when no sample of one Sigma_i is singular by the module's rule, from two minima (no masks).

    ``min(det - SINGULAR_RTOL trace^2) > 0`` holds exactly when ``det >
    SINGULAR_RTOL trace^2`` everywhere (a difference of finite doubles is
    positive exactly when the first is larger, and a NaN fails both); with
    ``min(sxx) > 0`` every Sigma_i is positive definite. On finite entries,
    False therefore means :func:`singular_samples` finds a singular sample.
    """
    if det.size == 0:
        return True
    trace = sxx + syy
    margin = SINGULAR_RTOL * trace
    margin *= trace  # SINGULAR_RTOL trace^2, multiplied in the order of singular_samples
    np.subtract(det, margin, out=margin)  # det - SINGULAR_RTOL trace^2
    return bool(np.min(sxx) > 0.0 and np.min(margin) > 0.0)


def _refuse_singular(stacks: dict[str, np.ndarray], names: list[str]) -> None:
    """Raise NumericalError at the earliest singular Sigma_i, if any (first system at that sample)."""
    singular = singular_samples(stacks["sxx"], stacks["sxy"], stacks["syy"])
    if np.any(singular):
        system, sample = _first_bad(singular)
        raise NumericalError(
            f"covariance of system '{names[system]}' is singular or not positive definite "
            f"(a singular posture?): sxx={stacks['sxx'][system, sample]:.3e}, "
            f"sxy={stacks['sxy'][system, sample]:.3e}, syy={stacks['syy'][system, sample]:.3e} m^2",
            where=f"sample {sample}",
        )


def _fuse_tile(rows: dict[str, list[np.ndarray]], det: list[np.ndarray], weights: np.ndarray, out: dict[str, np.ndarray]) -> None:
    """Eq. 11-12 on one tile of samples, written into ``out`` (views of the results).

    Every sum over the systems is taken in system order, as ``np.sum``
    over the first axis of their stack would.
    """
    covariances = zip(rows["sxx"], rows["sxy"], rows["syy"], det, weights)
    ixx, ixy, iyy = zip(*(_weighted_information(*entries) for entries in covariances))  # n_i Sigma_i^-1
    px, py = rows["x"], rows["y"]
    bx = reduce(np.add, (a * u + b * v for a, b, u, v in zip(ixx, ixy, px, py)))  # b = sum_i n_i Sigma_i^-1 x_i
    by = reduce(np.add, (b * u + c * v for b, c, u, v in zip(ixy, iyy, px, py)))
    # Sigma = (sum_i n_i Sigma_i^-1)^-1
    out["sxx"][...], out["sxy"][...], out["syy"][...] = inverse_symmetric_2x2(
        reduce(np.add, ixx), reduce(np.add, ixy), reduce(np.add, iyy)
    )
    np.multiply(out["sxx"], bx, out=out["x"])  # xbar = Sigma b
    out["x"] += out["sxy"] * by
    np.multiply(out["sxy"], bx, out=out["y"])
    out["y"] += out["syy"] * by


@functools.cache
def compiled_kernel() -> ModuleType | None:
    """``plpipe.core._fusion_kernel`` if this process runs it, else None (numpy); chosen on first use from KERNEL_VARIABLE."""
    return load_extension("_fusion_kernel", KERNEL_VARIABLE).module


def _fused_by_kernel(rows: dict[str, list[np.ndarray]], weights: np.ndarray, fused: dict[str, np.ndarray]) -> bool:
    """Eq. 11-12 by the compiled kernel into ``fused``; False if there is none or a sample needs the numpy checks."""
    kernel = compiled_kernel()
    if kernel is None:
        return False
    columns = [np.ascontiguousarray(row, dtype=float) for label in fused for row in rows[label]]  # every x, every y, ...
    return kernel.fuse(SINGULAR_RTOL, np.ascontiguousarray(weights), *fused.values(), *columns)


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
        No systems, weights not finite and positive, or wrong number of names.
    NumericalError
        Some Sigma_i is singular by the module's rule (names the system and
        the earliest such sample; at that sample, the first such system).
    """
    inputs = {"x": x, "y": y, "sxx": sxx, "sxy": sxy, "syy": syy}
    rows = {label: _as_rows(values, label) for label, values in inputs.items()}
    weights = np.asarray(weights, dtype=float)
    names = _system_names(names, len(rows["x"]))
    _check_layout(rows, weights)
    samples = _shape(rows["x"])[1]
    fused = {label: np.empty(samples) for label in inputs}
    if _fused_by_kernel(rows, weights, fused):
        return FusedEstimate(**fused)
    for tile in tiles(samples):  # each step whole-column numpy on a cache-sized tile
        tile_rows = {label: [row[tile] for row in label_rows] for label, label_rows in rows.items()}
        if not _all_finite(tile_rows):
            _refuse_non_finite(_stacks(rows, inputs), names)  # the earliest non-finite value of the whole input
        det = [_determinant(*entries) for entries in zip(tile_rows["sxx"], tile_rows["sxy"], tile_rows["syy"])]
        if not all(_clearly_regular(a, c, d) for a, c, d in zip(tile_rows["sxx"], tile_rows["syy"], det)):
            _refuse_non_finite(_stacks(rows, inputs), names)  # a non-finite value anywhere is reported first
            _refuse_singular(_stacks(rows, COVARIANCE_LABELS), names)  # raises: the tile holds a singular sample
        _fuse_tile(tile_rows, det, weights, {label: column[tile] for label, column in fused.items()})
    return FusedEstimate(**fused)
