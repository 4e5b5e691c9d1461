"""The PL design problem (paper Section III): settings, bounds and the layout of the design vector.

Vector layout of the design ``z``: ``[alpha, block_1, ..., block_m]``,
``block_i = [l (k), x_0 (2), theta_0 (k), ..., theta_{S-1} (k)]`` with S
design poses, the weaving centre first (Eq. 18-19).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from plpipe.core.kinematics import Chain


class DesignScope(Enum):
    """Where the evaluation function and the singularity floor are applied."""

    CENTRE = "centre"  # at the weaving centre only (the paper's set-up)
    WEAVE = "weave"  # averaged over, and enforced at, poses across the weave (Eq. 29)


@dataclass(frozen=True)
class Pose:
    """Reference end-effector pose.

    Attributes
    ----------
    x_m, y_m : float
        Position [m].
    phi_rad : float
        Posture angle [rad].
    """

    x_m: float
    y_m: float
    phi_rad: float


@dataclass(frozen=True)
class Weave:
    """Weaving range of Eq. 29: ``x = x_c + amplitude sin(2 pi t)``, y and phi fixed.

    Attributes
    ----------
    amplitude_m : float
        Weave amplitude along x [m] (0.020 in Eq. 29).
    points_per_side : int
        Design poses on each side of the centre with :attr:`DesignScope.WEAVE`,
        evenly spaced up to ``+-amplitude`` [1].
    report_points : int
        Poses across the range at which the design's resolution is reported [1].
    scope : DesignScope
        Whether the optimisation uses the weave poses.
    """

    amplitude_m: float
    points_per_side: int
    report_points: int
    scope: DesignScope


@dataclass(frozen=True)
class Weights:
    """Weights of the evaluation function (Eq. 20).

    Attributes
    ----------
    joints : tuple of float, length k
        ``w_0, w_1, ...``: base, joint 1, ... distances of Eq. 16-17 [1/m].
    alpha : float
        ``w_alpha`` of Eq. 15 [1].
    """

    joints: tuple[float, ...]
    alpha: float


@dataclass(frozen=True)
class PlGeometry:
    """A PL as Table I lists it.

    Attributes
    ----------
    links_m : tuple of float, length k
        Link lengths [m].
    base_m : (float, float)
        Base position [m].
    phi_rad : float
        Last-link angle at the design pose [rad].
    elbow : int
        Sign of theta_2 (+1 or -1).
    """

    links_m: tuple[float, ...]
    base_m: tuple[float, float]
    phi_rad: float
    elbow: int = -1


@dataclass(frozen=True)
class PlSpec:
    """One PL to design: initial guess, constraints, bounds and encoders.

    Attributes
    ----------
    name : str
        PL name (``"pl1"``).
    initial : PlGeometry
        Initial links, base, last-link angle and elbow (Eq. 22-23).
    length_sum_m : float
        L, the required sum of the link lengths (Eq. 24) [m].
    link_range_m : (float, float)
        Bounds of every link length [m].
    base_x_range_m, base_y_range_m : (float, float)
        Region of the base [m].
    tool_angle_offset_range_rad : (float, float)
        Bounds of the tool angle offset ``phi^i - phi``, the PL's last-link
        angle minus the reference posture angle, within [-pi, pi] [rad].
    resolution_rad : float or tuple of float, length k
        Encoder resolution r_i of every joint, or r_ij per joint (Eq. 3) [rad].
    """

    name: str
    initial: PlGeometry
    length_sum_m: float
    link_range_m: tuple[float, float]
    base_x_range_m: tuple[float, float]
    base_y_range_m: tuple[float, float]
    tool_angle_offset_range_rad: tuple[float, float]
    resolution_rad: float | tuple[float, ...]


@dataclass(frozen=True)
class DesignProblem:
    """Everything the optimisation of Section III needs.

    Attributes
    ----------
    manipulator : Chain
        The given manipulator; ``weight`` is n (Eq. 6, 24).
    pose : Pose
        Design pose, the weaving centre.
    pls : tuple of PlSpec
        The PLs to design.
    weights : Weights
        Eq. 20.
    reference_covariance : ((float, float), (float, float))
        Sigma_r (Eq. 24), symmetric positive definite [1].
    alpha_initial : float
        alpha_ini (Eq. 21) [1].
    alpha_range : (float, float)
        Bounds of alpha, ``0 <= low < high`` [1].
    singular_value_floor_m : float
        Smallest accepted singular value of every PL's J [m/rad].
    joint_margin_rad : float
        Margin of theta_2 from 0 and +-pi and of theta_3, ... from +-pi [rad].
    weave : Weave
        Weaving range and scope.
    comparison : tuple of PlGeometry, optional
        A design to score by the same function (the paper's Table I).
    """

    manipulator: Chain
    pose: Pose
    pls: tuple[PlSpec, ...]
    weights: Weights
    reference_covariance: tuple[tuple[float, float], tuple[float, float]]
    alpha_initial: float
    alpha_range: tuple[float, float]
    singular_value_floor_m: float
    joint_margin_rad: float
    weave: Weave
    comparison: tuple[PlGeometry, ...] | None = None


@dataclass(frozen=True)
class VectorLayout:
    """Positions of alpha and of every PL's variables in the design vector z.

    Attributes
    ----------
    pls, joints, poses : int
        m PLs, k joints each, S design poses.
    """

    pls: int
    joints: int
    poses: int

    @property
    def block(self) -> int:
        """Length of one PL's block: ``k + 2 + S k``."""
        return self.joints + 2 + self.poses * self.joints

    @property
    def size(self) -> int:
        """Length of z: ``1 + m block``."""
        return 1 + self.pls * self.block

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Parts of z, or of any array whose last axis runs along z.

        Returns
        -------
        alpha : ndarray, shape (...)
        links : ndarray, shape (..., m, k)
        base : ndarray, shape (..., m, 2)
        theta : ndarray, shape (..., m, S, k)
        """
        z = np.asarray(z, dtype=float)
        lead, k = z.shape[:-1], self.joints
        blocks = z[..., 1:].reshape(*lead, self.pls, self.block)
        theta = blocks[..., k + 2:].reshape(*lead, self.pls, self.poses, k)
        return z[..., 0], blocks[..., :k], blocks[..., k:k + 2], theta

    def join(self, alpha: np.ndarray, links: np.ndarray, base: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`split` (shapes as it returns, any leading axes)."""
        theta = np.asarray(theta, dtype=float)
        lead = theta.shape[:-3]
        flat_theta = theta.reshape(*lead, self.pls, self.poses * self.joints)
        blocks = np.concatenate([links, base, flat_theta], axis=-1).reshape(*lead, self.pls * self.block)
        return np.concatenate([np.asarray(alpha, dtype=float)[..., np.newaxis], blocks], axis=-1)


def design_offsets(weave: Weave) -> np.ndarray:
    """x offsets of the design poses from the centre, the centre first.

    Parameters
    ----------
    weave : Weave

    Returns
    -------
    ndarray, shape (S,)
        ``[0]`` for :attr:`DesignScope.CENTRE`; ``[0, -a, ..., -a/p, a/p, ..., a]``
        with p points per side for :attr:`DesignScope.WEAVE` [m].
    """
    if weave.scope is DesignScope.CENTRE:
        return np.zeros(1)
    side = weave.amplitude_m * np.arange(1, weave.points_per_side + 1) / weave.points_per_side
    return np.concatenate([[0.0], -side[::-1], side])
