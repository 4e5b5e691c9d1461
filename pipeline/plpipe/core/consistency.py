"""Consistency of the chains: how far their positions disagree with each other (issue 12).

Every chain sees the same end-effector, so after bias removal (Eq. 35) any
two chains a and b should give the same position up to their resolutions.
Over the check window, for every pair, with ``d = x_a - x_b`` per sample::

    rms_x = sqrt(mean(d_x^2)),   rms_y = sqrt(mean(d_y^2)),   rms = sqrt(rms_x^2 + rms_y^2)

and, as an innovation (NIS, chi-square) test of a Kalman filter would
normalise it, by the pair's resolution ``S = Sigma_a + Sigma_b`` (Eq. 5)::

    normalised_rms = sqrt(mean(d^T S^-1 d) / 2)

(per degree of freedom: about 1 when the chains differ by one resolution
ellipse, 0.29 for pure quantisation of one count). A pair is *consistent*
when ``rms`` is at most the tolerance ``[check] max_disagreement_m``: a
metric tolerance, since a real manipulator's deflection, which is not in
Sigma_i, leaves tens of resolutions between it and a PL on good data.

Sums are kept per pair, so a log is read block by block. When the chains
are inconsistent, *leave-one-out* finds the culprit: the bias estimate is
redone without chain k; if the remaining chains then agree, k is a suspect
(a wrong chain corrupts the others' biases, so the corrected positions of
the full estimate alone do not always point at it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from plpipe.core.tiles import tiles

DEGREES_OF_FREEDOM = 2  # [1] a planar position difference
XY = tuple[np.ndarray, np.ndarray]  # x and y of a chain, shape (m,) each [m]
Covariance = tuple[np.ndarray, np.ndarray, np.ndarray]  # sxx, sxy, syy of a chain's Sigma_i, shape (m,) each [m^2]


def chain_pairs(names: Sequence[str]) -> list[tuple[str, str]]:
    """Every unordered pair of chains, in config order: (0, 1), (0, 2), ..., (1, 2), ..."""
    return list(combinations(names, 2))


@dataclass(frozen=True)
class PairDisagreement:
    """How far two chains disagree over the window.

    Attributes
    ----------
    a, b : str
        The chains, in config order.
    rms_x_m, rms_y_m : float
        RMS of the difference of their x and of their y [m].
    normalised_rms : float
        ``sqrt(mean(d^T (Sigma_a + Sigma_b)^-1 d) / 2)`` [1].
    consistent : bool
        ``hypot(rms_x_m, rms_y_m) <= tolerance``.
    """

    a: str
    b: str
    rms_x_m: float
    rms_y_m: float
    normalised_rms: float
    consistent: bool

    @property
    def rms_m(self) -> float:
        """RMS of the planar distance between the two chains [m]."""
        return float(np.hypot(self.rms_x_m, self.rms_y_m))

    def to_dict(self) -> dict[str, object]:
        """The check.json entry: a, b, rms_x_m, rms_y_m, normalised_rms, consistent."""
        return {"a": self.a, "b": self.b, "rms_x_m": self.rms_x_m, "rms_y_m": self.rms_y_m,
                "normalised_rms": self.normalised_rms, "consistent": self.consistent}


@dataclass(frozen=True)
class PairSums:
    """Running sums of one pair's differences, so a log can be read in blocks.

    Attributes
    ----------
    samples : int
        Samples added.
    sum_dx2, sum_dy2 : float
        Sums of the squared differences in x and y [m^2].
    sum_nis : float
        Sum of ``d^T (Sigma_a + Sigma_b)^-1 d`` [1].
    """

    samples: int = 0
    sum_dx2: float = 0.0
    sum_dy2: float = 0.0
    sum_nis: float = 0.0

    def add(self, dx: np.ndarray, dy: np.ndarray, sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray) -> PairSums:
        """The sums with more samples added.

        Parameters
        ----------
        dx, dy : ndarray, shape (m,)
            ``x_a - x_b`` and ``y_a - y_b`` [m].
        sxx, sxy, syy : ndarray, shape (m,)
            Entries of ``Sigma_a + Sigma_b`` [m^2], positive definite.
        """
        zero = np.zeros_like(dx)
        return self.add_chains((dx, dy), (zero, zero), (sxx, sxy, syy), (zero, zero, zero))

    def add_chains(self, a: XY, b: XY, sigma_a: Covariance, sigma_b: Covariance) -> PairSums:
        """The sums with more samples of chains a and b added: their positions [m] and Sigma_a, Sigma_b [m^2], shape (m,) each.

        Worked through in cache-sized tiles (the terms of a tile stay in
        cache); only the three summed terms are whole-block arrays, so the
        sums are those of the whole block.
        """
        dx2, dy2, nis = (np.empty(np.shape(a[0])) for _ in range(3))
        for tile in tiles(dx2.size):
            dx, dy = a[0][tile] - b[0][tile], a[1][tile] - b[1][tile]
            sxx, sxy, syy = (sa[tile] + sb[tile] for sa, sb in zip(sigma_a, sigma_b))  # Sigma_a + Sigma_b
            np.multiply(dx, dx, out=dx2[tile])
            np.multiply(dy, dy, out=dy2[tile])
            term = nis[tile]
            np.multiply(syy, dx2[tile], out=term)  # d^T S^-1 d = (syy dx^2 - 2 sxy dx dy + sxx dy^2) / det S
            term -= 2.0 * sxy * dx * dy
            term += sxx * dy2[tile]
            term /= sxx * syy - sxy * sxy
        return PairSums(
            self.samples + int(dx2.size),
            self.sum_dx2 + float(dx2.sum()),
            self.sum_dy2 + float(dy2.sum()),
            self.sum_nis + float(nis.sum()),
        )

    def disagreement(self, a: str, b: str, tolerance_m: float) -> PairDisagreement:
        """RMS differences, normalised RMS and the verdict against ``tolerance_m`` [m]."""
        n = max(self.samples, 1)
        rms_x, rms_y = float(np.sqrt(self.sum_dx2 / n)), float(np.sqrt(self.sum_dy2 / n))
        return PairDisagreement(
            a=a,
            b=b,
            rms_x_m=rms_x,
            rms_y_m=rms_y,
            normalised_rms=float(np.sqrt(self.sum_nis / (DEGREES_OF_FREEDOM * n))),
            consistent=bool(np.hypot(rms_x, rms_y) <= tolerance_m),
        )


def add_pairs(
    sums: Mapping[tuple[str, str], PairSums],
    positions: Mapping[str, tuple[np.ndarray, np.ndarray]],
    covariances: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
) -> dict[tuple[str, str], PairSums]:
    """Every pair's sums with one block of samples added.

    Parameters
    ----------
    sums : mapping (a, b) -> PairSums
        The pairs to add to (see :func:`chain_pairs`).
    positions : mapping name -> (x, y), ndarray shape (m,) each
        Position of every chain [m].
    covariances : mapping name -> (sxx, sxy, syy), ndarray shape (m,) each
        Resolution covariance Sigma_i of every chain (Eq. 5) [m^2].

    Returns
    -------
    dict (a, b) -> PairSums
    """
    return {(a, b): pair.add_chains(positions[a], positions[b], covariances[a], covariances[b]) for (a, b), pair in sums.items()}


def disagreements(sums: Mapping[tuple[str, str], PairSums], tolerance_m: float) -> list[PairDisagreement]:
    """The pairwise table, in the order of ``sums``."""
    return [pair.disagreement(a, b, tolerance_m) for (a, b), pair in sums.items()]


def all_consistent(pairs: Sequence[PairDisagreement]) -> bool:
    """Every pair within the tolerance."""
    return all(pair.consistent for pair in pairs)


def leave_one_out_suspects(without: Mapping[str, Sequence[PairDisagreement]]) -> list[str]:
    """Chains whose removal leaves the others consistent.

    Parameters
    ----------
    without : mapping name -> pairs
        For each chain k, the pairwise table of the other chains after a bias
        estimate made without k (at least one pair each).

    Returns
    -------
    list of str
        The suspects, in the order of ``without``.
    """
    return [name for name, pairs in without.items() if pairs and all_consistent(pairs)]
