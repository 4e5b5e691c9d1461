"""Optimal design of passive link systems (paper Section III, Eq. 13-24).

Design variables (Eq. 18-19). For every PL i: its link lengths ``l^i``
(k,), its base ``x_0^i`` (2,) and its joint angles ``theta^i_s`` (k,) at
every design pose s; plus the scale ``alpha`` shared by all PLs. The PL's
base frame angle is 0, so its last-link angle ``phi^i = sum_j theta^i_j``
is a function of the joint angles, not a separate variable. Design pose 0
is the weaving centre; with :attr:`DesignScope.WEAVE` the poses of the
weave (Eq. 29) follow it.

Evaluation function (Eq. 13), with the encoder resolution factored out,
i.e. every covariance divided by the manipulator's ``r_0^2``::

    M_s  = n (J_0 J_0^T)^-1 + sum_i rho_i^2 (J_i J_i^T)^-1    fused Sigma^-1 r_0^2 (Eq. 12)
    I1   = mean_s || alpha^2 Sigma_r^-1 - M_s ||_F^2           (Eq. 14)
    I2   = -w_alpha alpha^2                                     (Eq. 15)
    I3.. = sum_i sum_j w_j || x_j^0 - x_j^i ||  at pose 0        (Eq. 16-17)

with ``rho_i = r_0 / r_i`` (1 with equal encoders). Constraints: every PL's
end-effector on the manipulator's at every pose, ``sum_j l^i_j = L^i``,
and (WEAVE only) a rigid tool: ``phi^i`` the same at every pose, as the
reference posture of Eq. 29 is. Bounds: link lengths, base region, alpha,
joint-angle margins (theta_2 keeps its elbow sign away from 0 and +-pi,
theta_3 away from +-pi), and inequalities ``sigma_min(J_i) >= floor`` at
every pose. Without them the objective is unbounded below (near-singular
PLs make ``M`` arbitrarily large).

Vector layout of the design ``z``: ``[alpha, block_1, ..., block_m]``,
``block_i = [l (k), x_0 (2), theta_0 (k), ..., theta_{S-1} (k)]``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
from scipy.optimize import minimize

from plpipe.core.fusion import fuse_mle
from plpipe.core.ik import inverse_kinematics, wrap_angle
from plpipe.core.kinematics import Chain, absolute_link_angles, joint_positions, position_jacobian, resolution_covariance
from plpipe.core.resolution import chain_covariance, chain_joint_angles
from plpipe.errors import ConfigError, NumericalError, PlpipeError

EQUALITY_TOLERANCE = 1e-6  # [m] or [rad]: largest accepted residual of an equality constraint
INEQUALITY_TOLERANCE_M = 1e-6  # [m/rad] accepted violation of the singular-value floor
SLSQP_MAX_ITERATIONS = 1000  # [1]; the paper's problem converges in 20-120, an active alpha bound may take 600
FEASIBILITY_MAX_ITERATIONS = 200  # [1] of the per-PL least-squares feasibility test (converges in < 50)
FEASIBILITY_FTOL = 1e-20  # [m^2] its tolerance on half the squared residuals: residuals below 1e-9 m
SLSQP_FTOL = 1e-12  # [1] SLSQP stopping tolerance on the scaled objective
ELBOW_JOINT = 1  # index of theta_2, whose sign is the elbow branch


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
    resolution_rad : float
        Encoder resolution r_i of every joint [rad].
    """

    name: str
    initial: PlGeometry
    length_sum_m: float
    link_range_m: tuple[float, float]
    base_x_range_m: tuple[float, float]
    base_y_range_m: tuple[float, float]
    resolution_rad: float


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


@dataclass(frozen=True)
class DesignContext:
    """The problem with everything that does not depend on z computed once.

    Attributes
    ----------
    problem : DesignProblem
    layout : VectorLayout
    x, y : ndarray, shape (S,)
        Design positions [m]; index 0 is the centre. The posture angle is
        the pose's at every design pose.
    manipulator_information : ndarray, shape (S, 2, 2)
        ``n (J_0 J_0^T)^-1`` at every pose [rad^2/m^2].
    manipulator_joints : ndarray, shape (k + 1, 2)
        Manipulator base and joint positions at the centre [m].
    reference_information : ndarray, shape (2, 2)
        ``Sigma_r^-1`` [1].
    resolution_weights : ndarray, shape (m,)
        ``rho_i^2 = (r_0 / r_i)^2`` [1].
    """

    problem: DesignProblem
    layout: VectorLayout
    x: np.ndarray
    y: np.ndarray
    manipulator_information: np.ndarray
    manipulator_joints: np.ndarray
    reference_information: np.ndarray
    resolution_weights: np.ndarray


@dataclass(frozen=True)
class PlDesign:
    """A PL's geometry and posture at the weaving centre.

    Attributes
    ----------
    name : str
    links_m : tuple of float, length k
        Link lengths [m].
    base_m : (float, float)
        Base position [m].
    theta_rad : tuple of float, length k
        Joint angles at the centre [rad], in (-pi, pi].
    """

    name: str
    links_m: tuple[float, ...]
    base_m: tuple[float, float]
    theta_rad: tuple[float, ...]

    @property
    def phi_rad(self) -> float:
        """Last-link angle ``sum theta`` in (-pi, pi] [rad]."""
        return float(wrap_angle(np.sum(self.theta_rad)))

    @property
    def elbow(self) -> int:
        """Sign of theta_2 (+1 or -1; +1 for a straight elbow)."""
        return -1 if self.theta_rad[ELBOW_JOINT] < 0.0 else 1

    def chain(self, resolution_rad: float, reference_phi_rad: float) -> Chain:
        """The PL as a :class:`Chain` (weight 1, Eq. 7-8) whose tool follows the reference pose."""
        offset = float(wrap_angle(self.phi_rad - reference_phi_rad))  # tool angle offset [rad]
        return Chain(self.name, self.links_m, self.base_m, 0.0, resolution_rad, 1.0, offset, self.elbow)


@dataclass(frozen=True)
class EvaluationTerms:
    """The terms of Eq. 13 at one design.

    Attributes
    ----------
    resolution : float
        I1 (Eq. 14) [1].
    scale : float
        I2 (Eq. 15) [1].
    shape : tuple of float, length m
        I3, I4, ... (Eq. 16-17), one per PL [1].
    """

    resolution: float
    scale: float
    shape: tuple[float, ...]

    @property
    def total(self) -> float:
        """I (Eq. 13)."""
        return self.resolution + self.scale + sum(self.shape)


@dataclass(frozen=True)
class DesignPoint:
    """One scored design: geometry, alpha, objective and constraint residuals.

    Attributes
    ----------
    alpha : float
        [1].
    pls : tuple of PlDesign
    terms : EvaluationTerms
    ee_error_m : float
        Largest end-effector distance from the reference over PLs and poses [m].
    length_sum_error_m : float
        Largest ``|sum l - L|`` over PLs [m].
    singular_values_m : tuple of float, length m
        Smallest singular value of each PL's J over the design poses [m/rad].
    vector : ndarray, shape (size,)
        The design vector z.
    """

    alpha: float
    pls: tuple[PlDesign, ...]
    terms: EvaluationTerms
    ee_error_m: float
    length_sum_error_m: float
    singular_values_m: tuple[float, ...]
    vector: np.ndarray

    @property
    def objective(self) -> float:
        """I (Eq. 13) [1]."""
        return self.terms.total


@dataclass(frozen=True)
class DesignResult:
    """Outcome of :func:`optimise_design`.

    Attributes
    ----------
    initial : DesignPoint
        The initial design (Eq. 21-23), scored as it is.
    optimum : DesignPoint
        The optimised design.
    comparison : DesignPoint or None
        The comparison design (Table I), alpha optimised for it alone.
    start : str
        Which start led to the optimum (``"initial"`` or ``"comparison"``).
    iterations : int
        SLSQP iterations of that start.
    message : str
        SLSQP's exit message of that start.
    """

    initial: DesignPoint
    optimum: DesignPoint
    comparison: DesignPoint | None
    start: str
    iterations: int
    message: str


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


def symmetric_matrix(sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray) -> np.ndarray:
    """Stack symmetric 2x2 entries (shape (...)) into matrices, shape (..., 2, 2)."""
    return np.stack([np.stack([sxx, sxy], -1), np.stack([sxy, syy], -1)], -2)


def jacobian_gram(jacobian: np.ndarray) -> np.ndarray:
    """``J J^T`` of position Jacobians (Eq. 5 with R = I).

    Parameters
    ----------
    jacobian : ndarray, shape (..., 2, k)
        [m/rad].

    Returns
    -------
    ndarray, shape (..., 2, 2)
        [m^2/rad^2].
    """
    return symmetric_matrix(*resolution_covariance(jacobian, 1.0))


def _wrap_chain_error(error: PlpipeError, where: str, what: str) -> PlpipeError:
    """The same error class, reworded to say ``what`` failed and naming the key ``where``."""
    return type(error)(f"{what}: {error.message}", error.file, where)


def prepare(problem: DesignProblem) -> DesignContext:
    """Check the problem and compute what does not depend on the design.

    Parameters
    ----------
    problem : DesignProblem

    Returns
    -------
    DesignContext

    Raises
    ------
    ConfigError
        Inconsistent sizes or bounds, or an initial guess outside the bounds
        (names the key).
    OutOfReachError
        A design pose is out of the manipulator's reach (key ``pose`` or
        ``weave.amplitude_m``).
    NumericalError
        The manipulator is singular at a pose, or a PL's L cannot reach the
        pose from its base region (key ``pl[i].length_sum_m``).
    """
    _check_sizes(problem)
    offsets = design_offsets(problem.weave)
    x = problem.pose.x_m + offsets
    y = np.full_like(x, problem.pose.y_m)
    phi = np.full_like(x, problem.pose.phi_rad)
    manipulator = problem.manipulator
    where = "pose" if problem.weave.scope is DesignScope.CENTRE else "weave.amplitude_m"
    try:
        theta0 = chain_joint_angles(manipulator, x, y, phi)
    except PlpipeError as error:
        raise _wrap_chain_error(error, where, "the manipulator cannot reach the design pose") from error
    jacobian0 = position_jacobian(theta0, manipulator.links_m, manipulator.base_angle_rad)
    _check_manipulator_regular(jacobian0, where)
    for index, spec in enumerate(problem.pls):
        _check_reach(spec, index, x, y)
    _check_initial(problem)
    joints0 = joint_positions(theta0[:1], manipulator.links_m, manipulator.base_m, manipulator.base_angle_rad)[0]
    resolutions = np.array([spec.resolution_rad for spec in problem.pls])
    return DesignContext(
        problem=problem,
        layout=VectorLayout(len(problem.pls), len(manipulator.links_m), x.size),
        x=x,
        y=y,
        manipulator_information=manipulator.weight * np.linalg.inv(jacobian_gram(jacobian0)),  # n (J0 J0^T)^-1
        manipulator_joints=joints0,
        reference_information=np.linalg.inv(np.asarray(problem.reference_covariance, dtype=float)),
        resolution_weights=(manipulator.resolution_rad / resolutions) ** 2,  # rho_i^2 = (r_0 / r_i)^2
    )


def _check_range(values: tuple[float, float], where: str, low_limit: float | None = None) -> None:
    """Raise ConfigError unless ``low < high`` (and ``low >= low_limit`` if given)."""
    low, high = values
    if not low < high:
        raise ConfigError(f"range must have low < high, got [{low}, {high}]", where=where)
    if low_limit is not None and low < low_limit:
        raise ConfigError(f"range must start at or above {low_limit}, got [{low}, {high}]", where=where)


def _check_sizes(problem: DesignProblem) -> None:
    """Raise ConfigError for inconsistent sizes or bounds."""
    k = len(problem.manipulator.links_m)
    if len(problem.weights.joints) != k:
        raise ConfigError(f"needs one weight per manipulator joint position ({k}), got {len(problem.weights.joints)}", where="weights.joints")
    _check_range(problem.alpha_range, "bounds.alpha", 0.0)
    if not 0.0 < problem.joint_margin_rad < np.pi / 2:
        raise ConfigError(f"must be in (0, pi/2), got {problem.joint_margin_rad}", where="bounds.joint_margin_rad")
    sigma = np.asarray(problem.reference_covariance, dtype=float)
    if sigma.shape != (2, 2) or not np.allclose(sigma, sigma.T) or not np.all(np.linalg.eigvalsh(sigma) > 0.0):
        raise ConfigError(f"must be a symmetric positive definite 2x2 matrix, got {sigma.tolist()}", where="reference.sigma_r")
    if problem.comparison is not None and len(problem.comparison) != len(problem.pls):
        raise ConfigError(f"{len(problem.comparison)} comparison designs for {len(problem.pls)} PLs", where="pl")
    for index, spec in enumerate(problem.pls):
        _check_spec(spec, index, k)


def _check_spec(spec: PlSpec, index: int, joints: int) -> None:
    """Raise ConfigError for a PL whose sizes, bounds, L or encoders are inconsistent."""
    key = f"pl[{index}]"
    if len(spec.initial.links_m) != joints:
        raise ConfigError(f"needs {joints} links like the manipulator, got {len(spec.initial.links_m)}", where=f"{key}.links_initial_m")
    _check_range(spec.link_range_m, f"{key}.link_range_m", 0.0)
    _check_range(spec.base_x_range_m, f"{key}.base_x_range_m")
    _check_range(spec.base_y_range_m, f"{key}.base_y_range_m")
    low, high = spec.link_range_m
    if not joints * low <= spec.length_sum_m <= joints * high:
        raise ConfigError(
            f"L = {spec.length_sum_m} m cannot be split into {joints} links within link_range_m [{low}, {high}] m",
            where=f"{key}.length_sum_m",
        )
    if not spec.resolution_rad > 0.0:
        raise ConfigError(f"encoder resolution must be positive, got {spec.resolution_rad}", where=f"{key}.pulses_per_rev")


def _check_initial(problem: DesignProblem) -> None:
    """Raise ConfigError for an initial guess (Eq. 21-23) outside the bounds."""
    low, high = problem.alpha_range
    if not low <= problem.alpha_initial <= high:
        raise ConfigError(f"must lie in bounds.alpha [{low}, {high}], got {problem.alpha_initial}", where="reference.alpha_initial")
    for index, spec in enumerate(problem.pls):
        key, (low, high) = f"pl[{index}]", spec.link_range_m
        if not all(low <= length <= high for length in spec.initial.links_m):
            raise ConfigError(f"must lie in link_range_m [{low}, {high}], got {list(spec.initial.links_m)}", where=f"{key}.links_initial_m")
        for axis, value, (lo, hi) in zip("xy", spec.initial.base_m, (spec.base_x_range_m, spec.base_y_range_m)):
            if not lo <= value <= hi:
                raise ConfigError(f"base {axis} = {value} m lies outside base_{axis}_range_m [{lo}, {hi}]", where=f"{key}.base_initial_m")


def _check_manipulator_regular(jacobian: np.ndarray, where: str) -> None:
    """Raise NumericalError when the manipulator is singular at a design pose."""
    smallest = np.sqrt(np.linalg.eigvalsh(jacobian_gram(jacobian))[:, 0])  # sigma_min(J0) [m/rad]
    if np.any(smallest <= 1e-9 * np.linalg.norm(jacobian, axis=(1, 2))):
        raise NumericalError(f"the manipulator is singular at the design pose (sigma_min = {smallest.min():.3g} m/rad)", where=where)


def _check_reach(spec: PlSpec, index: int, x: np.ndarray, y: np.ndarray) -> None:
    """Raise NumericalError when L cannot reach a design pose from the nearest point of the base region."""
    nearest_x = np.clip(x, *spec.base_x_range_m)  # closest base of the region to each pose [m]
    nearest_y = np.clip(y, *spec.base_y_range_m)
    distance = float(np.max(np.hypot(x - nearest_x, y - nearest_y)))
    if distance >= spec.length_sum_m:
        raise NumericalError(
            f"L = {spec.length_sum_m} m is too small: the design pose is {distance:.4g} m from the nearest "
            "point of the base region, and a PL reaches less than L",
            where=f"pl[{index}].length_sum_m",
        )


def _unit_vectors(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link directions ``e_m = (cos a_m, sin a_m)`` and normals ``u_m = (-sin a_m, cos a_m)``, shape (..., 2, k)."""
    a = absolute_link_angles(theta)
    cos_a, sin_a = np.cos(a), np.sin(a)
    return np.stack([cos_a, sin_a], -2), np.stack([-sin_a, cos_a], -2)


def jacobian_pullback(jacobian_gradient: np.ndarray, theta: np.ndarray, link_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chain rule through ``J(theta, l)``: gradients of f from ``G = df/dJ``.

    ``dJ[:, j]/dtheta_p = rot90(J[:, max(j, p)])`` and ``dJ[:, j]/dl_m = u_m`` for ``m >= j``.

    Parameters
    ----------
    jacobian_gradient : ndarray, shape (S, 2, k)
        ``G = df/dJ`` [unit of f per m/rad].
    theta : ndarray, shape (S, k)
        Joint angles [rad].
    link_lengths : ndarray, shape (k,)
        Link lengths [m].

    Returns
    -------
    grad_theta : ndarray, shape (S, k)
        ``df/dtheta`` [per rad].
    grad_links : ndarray, shape (S, k)
        ``df/dl`` per pose [per m].
    """
    jacobian = position_jacobian(theta, link_lengths)
    k = jacobian.shape[-1]
    rotated = np.stack([-jacobian[..., 1, :], jacobian[..., 0, :]], -2)  # rot90(J) = (-J_y, J_x)
    later = np.maximum.outer(np.arange(k), np.arange(k))  # later[j, p] = max(j, p)
    grad_theta = np.einsum("sij,sijp->sp", jacobian_gradient, rotated[..., later])  # sum_j G_j . dJ_j/dtheta_p
    _, normals = _unit_vectors(theta)
    grad_links = np.einsum("sim,sim->sm", np.cumsum(jacobian_gradient, axis=-1), normals)  # sum_{j<=m} G_j . u_m
    return grad_theta, grad_links


def joints_pullback(position_gradient: np.ndarray, theta: np.ndarray, link_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chain rule through the joint positions ``x_j = x_0 + sum_{m<j} l_m e_m`` (Fig. 2).

    Parameters
    ----------
    position_gradient : ndarray, shape (k + 1, 2)
        ``h_j = df/dx_j`` for the base (j = 0), every joint and the tip.
    theta : ndarray, shape (k,)
        Joint angles [rad].
    link_lengths : ndarray, shape (k,)
        Link lengths [m].

    Returns
    -------
    grad_theta, grad_links : ndarray, shape (k,)
        ``df/dtheta`` [per rad], ``df/dl`` [per m].
    grad_base : ndarray, shape (2,)
        ``df/dx_0`` [per m].
    """
    directions, normals = _unit_vectors(theta)
    after = np.flip(np.cumsum(np.flip(position_gradient, 0), 0), 0)[1:]  # H_m = sum_{j>m} h_j, shape (k, 2)
    grad_links = np.einsum("mi,im->m", after, directions)  # df/dl_m = H_m . e_m
    moment = np.asarray(link_lengths, dtype=float) * np.einsum("mi,im->m", after, normals)  # l_m H_m . u_m
    grad_theta = np.flip(np.cumsum(np.flip(moment)))  # df/dtheta_p = sum_{m>=p} l_m H_m . u_m
    return grad_theta, grad_links, position_gradient.sum(axis=0)


def _informations(links: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians (m, S, 2, k) and ``(J J^T)^-1`` (m, S, 2, 2) of every PL at every pose."""
    jacobians = np.stack([position_jacobian(theta[i], links[i]) for i in range(links.shape[0])])  # a few PLs
    return jacobians, np.linalg.inv(jacobian_gram(jacobians))


def fused_information(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """``M_s = r_0^2 Sigma_s^-1 = n (J0 J0^T)^-1 + sum_i rho_i^2 (J_i J_i^T)^-1`` (Eq. 12).

    Parameters
    ----------
    z : ndarray, shape (size,)
        Design vector.
    context : DesignContext

    Returns
    -------
    ndarray, shape (S, 2, 2)
        [rad^2/m^2].
    """
    _, links, _, theta = context.layout.split(z)
    _, information = _informations(links, theta)
    return _fuse(information, context)


def _fuse(information: np.ndarray, context: DesignContext) -> np.ndarray:
    """``M_s`` from the PLs' ``(J J^T)^-1`` (m, S, 2, 2): add ``rho_i^2`` times each to the manipulator's."""
    return context.manipulator_information + np.einsum("i,isab->sab", context.resolution_weights, information)


def _shape_distances(links: np.ndarray, base: np.ndarray, theta: np.ndarray, context: DesignContext) -> np.ndarray:
    """``x_j^i - x_j^0`` for every PL i and weighted point j at the centre, shape (m, k, 2) [m]."""
    k = context.layout.joints
    points = np.stack([joint_positions(theta[i, :1], links[i], base[i])[0] for i in range(links.shape[0])])
    return points[:, :k] - context.manipulator_joints[np.newaxis, :k]


def evaluation_terms(z: np.ndarray, context: DesignContext) -> EvaluationTerms:
    """The terms of Eq. 13-17 at a design.

    Parameters
    ----------
    z : ndarray, shape (size,)
        Design vector.
    context : DesignContext

    Returns
    -------
    EvaluationTerms
    """
    alpha, links, base, theta = context.layout.split(z)
    beta = alpha * alpha
    error = beta * context.reference_information - fused_information(z, context)  # E_s = alpha^2 Sigma_r^-1 - M_s
    weights = np.asarray(context.problem.weights.joints, dtype=float)
    distances = np.linalg.norm(_shape_distances(links, base, theta, context), axis=-1)  # (m, k) [m]
    return EvaluationTerms(
        resolution=float(np.mean(np.sum(error * error, axis=(-2, -1)))),  # I1 = mean_s ||E_s||_F^2
        scale=float(-context.problem.weights.alpha * beta),  # I2 = -w_alpha alpha^2
        shape=tuple(float(v) for v in distances @ weights),  # I3, I4 = sum_j w_j ||x_j^0 - x_j^i||
    )


def evaluation_function(z: np.ndarray, context: DesignContext) -> float:
    """I (Eq. 13) at a design [1]."""
    return evaluation_terms(z, context).total


def evaluation_gradient(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """Analytic gradient ``dI/dz`` of Eq. 13.

    ``dI1/dJ_i = (4 rho_i^2 / S) A_i E A_i J_i`` with ``A_i = (J_i J_i^T)^-1``
    (from ``dA = -A dS A``, ``dS = dJ J^T + J dJ^T``); ``dI1/dalpha =
    4 alpha mean_s <E_s, Sigma_r^-1>``; the distance terms pull back through
    the joint positions with ``d||v||/dv = v / ||v||`` (0 at v = 0).

    Parameters
    ----------
    z : ndarray, shape (size,)
        Design vector.
    context : DesignContext

    Returns
    -------
    ndarray, shape (size,)
    """
    layout, problem = context.layout, context.problem
    alpha, links, base, theta = layout.split(z)
    jacobians, information = _informations(links, theta)
    error = alpha * alpha * context.reference_information - _fuse(information, context)  # E_s
    grad_alpha = 4.0 * alpha * np.mean(np.einsum("sab,ab->s", error, context.reference_information))  # 2 alpha dI1/dbeta
    grad_alpha -= 2.0 * problem.weights.alpha * alpha  # dI2/dalpha
    scale = 4.0 * context.resolution_weights / layout.poses
    # dI1/dJ_i = (4 rho_i^2 / S) A_i E A_i J_i
    jacobian_gradient = scale[:, None, None, None] * information @ error[None] @ information @ jacobians
    distances = _shape_distances(links, base, theta, context)
    norms = np.linalg.norm(distances, axis=-1, keepdims=True)
    unit = np.divide(distances, norms, out=np.zeros_like(distances), where=norms > 0.0)
    point_gradient = np.asarray(problem.weights.joints)[:, None] * unit  # h_j = w_j v_j / ||v_j||, (m, k, 2)
    grad_links, grad_base, grad_theta = np.zeros_like(links), np.zeros_like(base), np.zeros_like(theta)
    for i in range(layout.pls):  # a few PLs
        g_theta, g_links = jacobian_pullback(jacobian_gradient[i], theta[i], links[i])
        h = np.concatenate([point_gradient[i], np.zeros((1, 2))])  # the tip carries no distance term
        s_theta, s_links, grad_base[i] = joints_pullback(h, theta[i, 0], links[i])
        grad_theta[i] = g_theta
        grad_theta[i, 0] += s_theta
        grad_links[i] = g_links.sum(axis=0) + s_links
    return layout.join(grad_alpha, grad_links, grad_base, grad_theta)


def equality_constraints(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """Residuals of the equality constraints, PL by PL.

    Per PL: end-effector minus reference at every pose (2 S) [m], ``sum l - L``
    (1) [m], and ``phi_s - phi_0`` for s >= 1 (S - 1) [rad] (rigid tool).

    Parameters
    ----------
    z : ndarray, shape (size,)
    context : DesignContext

    Returns
    -------
    ndarray, shape (3 S m,)
    """
    _, links, base, theta = context.layout.split(z)
    directions, _ = _unit_vectors(theta)  # (m, S, 2, k)
    tips = base[:, None, :] + np.einsum("isak,ik->isa", directions, links)  # x_0 + sum_m l_m e_m
    ee = (tips - np.stack([context.x, context.y], -1)[None]).reshape(links.shape[0], -1)
    length = links.sum(axis=-1, keepdims=True) - np.array([[spec.length_sum_m] for spec in context.problem.pls])
    tool = theta[:, 1:].sum(axis=-1) - theta[:, :1].sum(axis=-1)  # phi_s - phi_0 (reference phi constant)
    return np.concatenate([ee, length, tool], axis=-1).ravel()


def _theta_columns(layout: VectorLayout) -> np.ndarray:
    """Column of ``theta_s,j`` inside a PL's block, shape (S, k)."""
    k = layout.joints
    return k + 2 + np.arange(layout.poses)[:, None] * k + np.arange(k)


def _place_blocks(blocks: np.ndarray, layout: VectorLayout) -> np.ndarray:
    """Rows of every PL's block Jacobian (m, rows, block) as rows of the full one (m rows, size)."""
    m, rows, _ = blocks.shape
    full = np.zeros((m, rows, layout.size))
    for i in range(m):  # a few PLs
        full[i, :, 1 + i * layout.block:1 + (i + 1) * layout.block] = blocks[i]
    return full.reshape(m * rows, layout.size)


def equality_jacobian(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """``d(equality_constraints)/dz``: ``d tip/dtheta = J``, ``d tip/dl = e``, ``d tip/dx_0 = I``.

    Returns
    -------
    ndarray, shape (3 S m, size)
    """
    layout = context.layout
    _, links, _, theta = layout.split(z)
    s, k = layout.poses, layout.joints
    directions, _ = _unit_vectors(theta)  # (m, S, 2, k)
    columns = _theta_columns(layout)
    tip_rows = 2 * np.arange(s)[:, None] + np.arange(2)  # (S, 2): row of tip_s,a
    blocks = np.zeros((layout.pls, 3 * s, layout.block))
    for i in range(layout.pls):  # a few PLs
        blocks[i, tip_rows[:, :, None], np.arange(k)] = directions[i]  # d tip / d l_m = e_m
        blocks[i, tip_rows, k + np.arange(2)] = 1.0  # d tip / d x_0 = I
        blocks[i, tip_rows[:, :, None], columns[:, None, :]] = position_jacobian(theta[i], links[i])  # d tip / d theta = J
    blocks[:, 2 * s, :k] = 1.0  # d (sum l) / d l
    tool_rows = 2 * s + np.arange(1, s)  # phi_s - phi_0, s >= 1
    blocks[:, tool_rows[:, None], columns[1:]] = 1.0
    blocks[:, tool_rows[:, None], columns[:1]] = -1.0
    return _place_blocks(blocks, layout)


def smallest_singular_values(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """``sigma_min(J_i)`` of every PL at every design pose, shape (m, S) [m/rad]."""
    _, links, _, theta = context.layout.split(z)
    jacobians, _ = _informations(links, theta)
    return np.sqrt(np.linalg.eigvalsh(jacobian_gram(jacobians))[..., 0])


def singularity_margins(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """Inequality constraints ``sigma_min(J_i(theta_s)) - floor >= 0``, shape (m S,) [m/rad]."""
    return (smallest_singular_values(z, context) - context.problem.singular_value_floor_m).ravel()


def singularity_margin_jacobian(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """``d(singularity_margins)/dz``: ``d sigma_min/dJ = v v^T J / sigma_min``, v the weak eigenvector of J J^T.

    Returns
    -------
    ndarray, shape (m S, size)
    """
    layout = context.layout
    _, links, _, theta = layout.split(z)
    columns = _theta_columns(layout)
    poses = np.arange(layout.poses)
    blocks = np.zeros((layout.pls, layout.poses, layout.block))
    for i in range(layout.pls):  # a few PLs
        jacobian = position_jacobian(theta[i], links[i])
        eigenvalues, eigenvectors = np.linalg.eigh(jacobian_gram(jacobian))
        weak = eigenvectors[..., :, 0]  # v, shape (S, 2)
        gradient = np.einsum("sa,sb,sbk->sak", weak, weak, jacobian) / np.sqrt(eigenvalues[:, 0])[:, None, None]
        grad_theta, grad_links = jacobian_pullback(gradient, theta[i], links[i])
        blocks[i, :, :layout.joints] = grad_links
        blocks[i, poses[:, None], columns] = grad_theta
    return _place_blocks(blocks, layout)


def joint_bounds(elbow: int, joints: int, margin: float) -> list[tuple[float | None, float | None]]:
    """Bounds of one posture: theta_1 free, theta_2 on its elbow side, theta_3.. unfolded.

    Parameters
    ----------
    elbow : int
        Sign of theta_2 (+1 or -1).
    joints : int
        k.
    margin : float
        Margin from 0 (theta_2 only) and +-pi [rad].

    Returns
    -------
    list of (low, high), length k
        [rad]; None for no bound.
    """
    elbow_side = (margin, np.pi - margin) if elbow > 0 else (-np.pi + margin, -margin)
    return [(None, None), elbow_side] + [(-np.pi + margin, np.pi - margin)] * (joints - 2)


def design_bounds(context: DesignContext) -> list[tuple[float | None, float | None]]:
    """Bounds of every entry of z, in layout order."""
    problem, layout = context.problem, context.layout
    bounds: list[tuple[float | None, float | None]] = [tuple(problem.alpha_range)]
    for spec in problem.pls:
        bounds += [tuple(spec.link_range_m)] * layout.joints + [tuple(spec.base_x_range_m), tuple(spec.base_y_range_m)]
        bounds += joint_bounds(spec.initial.elbow, layout.joints, problem.joint_margin_rad) * layout.poses
    return bounds


def postures(geometries: Sequence[PlGeometry], context: DesignContext, key: str) -> np.ndarray:
    """Joint angles of PLs that hold their last-link angle at every design pose (inverse kinematics).

    Parameters
    ----------
    geometries : sequence of PlGeometry, length m
    context : DesignContext
    key : str
        Config key of the geometries (``links_initial_m``, ``table_i``) for errors.

    Returns
    -------
    ndarray, shape (m, S, k)
        [rad], unwrapped along the poses so that ``sum theta`` is the same at
        every pose (the rigid-tool constraint holds exactly).

    Raises
    ------
    OutOfReachError
        A PL cannot reach a design pose (names ``pl[i].<key>``).
    """
    angles = []
    for index, geometry in enumerate(geometries):  # a few PLs
        try:
            angles.append(inverse_kinematics(context.x, context.y, np.full_like(context.x, geometry.phi_rad), geometry.links_m, geometry.base_m, 0.0, geometry.elbow))
        except PlpipeError as error:
            raise _wrap_chain_error(error, f"pl[{index}].{key}", f"PL '{context.problem.pls[index].name}' cannot hold that posture") from error
    return np.unwrap(np.stack(angles), axis=1)


def optimal_alpha(z: np.ndarray, context: DesignContext) -> float:
    """The alpha that minimises Eq. 13 for a fixed geometry, within the alpha bounds.

    I is quadratic in ``beta = alpha^2``: ``dI/dbeta = 2 <beta A_r - mean M, A_r> - w_alpha = 0``
    gives ``beta = (<mean M, A_r> + w_alpha / 2) / <A_r, A_r>``, clipped to the bounds.

    Returns
    -------
    float
        alpha [1].
    """
    reference = context.reference_information
    mean_fused = fused_information(z, context).mean(axis=0)
    beta = (np.sum(mean_fused * reference) + 0.5 * context.problem.weights.alpha) / np.sum(reference * reference)
    low, high = context.problem.alpha_range
    return float(np.sqrt(np.clip(beta, low * low, high * high)))


def _vector(alpha: float, geometries: Sequence[PlGeometry], theta: np.ndarray, context: DesignContext) -> np.ndarray:
    """Design vector of PLs with the given geometry and postures."""
    links = np.array([g.links_m for g in geometries], dtype=float)
    base = np.array([g.base_m for g in geometries], dtype=float)
    return context.layout.join(np.asarray(alpha, dtype=float), links, base, theta)


def initial_vector(context: DesignContext) -> np.ndarray:
    """z at the initial design (Eq. 21-23), postures by inverse kinematics at the initial last-link angles."""
    initial = [spec.initial for spec in context.problem.pls]
    return _vector(context.problem.alpha_initial, initial, postures(initial, context, "links_initial_m"), context)


def comparison_vector(context: DesignContext) -> np.ndarray:
    """z at the comparison design (Table I), alpha optimised for it alone."""
    designs = context.problem.comparison
    z = _vector(context.problem.alpha_initial, designs, postures(designs, context, "table_i"), context)
    z[0] = optimal_alpha(z, context)
    return z


def within_bounds(z: np.ndarray, context: DesignContext) -> bool:
    """Whether z meets its bounds and the singular-value floor (within the tolerances)."""
    low, high = np.array(design_bounds(context), dtype=float).T
    inside = np.all((np.isnan(low) | (z >= low - EQUALITY_TOLERANCE)) & (np.isnan(high) | (z <= high + EQUALITY_TOLERANCE)))
    return bool(inside and np.all(singularity_margins(z, context) >= -INEQUALITY_TOLERANCE_M))


def score(z: np.ndarray, context: DesignContext) -> DesignPoint:
    """A design vector as a :class:`DesignPoint`: geometry, objective and residuals."""
    layout = context.layout
    alpha, links, base, theta = layout.split(z)
    residuals = equality_constraints(z, context).reshape(layout.pls, 3 * layout.poses)
    ee = residuals[:, :2 * layout.poses].reshape(layout.pls, layout.poses, 2)
    pls = tuple(
        PlDesign(spec.name, tuple(map(float, links[i])), tuple(map(float, base[i])), tuple(map(float, wrap_angle(theta[i, 0]))))
        for i, spec in enumerate(context.problem.pls)
    )
    return DesignPoint(
        alpha=float(alpha),
        pls=pls,
        terms=evaluation_terms(z, context),
        ee_error_m=float(np.max(np.linalg.norm(ee, axis=-1))),
        length_sum_error_m=float(np.max(np.abs(residuals[:, 2 * layout.poses]))),
        singular_values_m=tuple(float(v) for v in smallest_singular_values(z, context).min(axis=1)),
        vector=np.array(z, dtype=float),
    )


def _scaled_objective(z: np.ndarray, context: DesignContext, scale: float) -> float:
    """``scale * I``: SLSQP converges cleanly on an objective of order 1."""
    return scale * evaluation_function(z, context)


def _scaled_gradient(z: np.ndarray, context: DesignContext, scale: float) -> np.ndarray:
    """``scale * dI/dz``."""
    return scale * evaluation_gradient(z, context)


def _run_slsqp(z0: np.ndarray, context: DesignContext):
    """One SLSQP run with analytic gradients from z0.

    The objective is divided by ``max(1, |I(z0)|)`` (equality residuals are
    in metres, of order 1 at worst; without this SLSQP stalls on a line
    search with residuals near 1e-7).
    """
    scale = 1.0 / max(1.0, abs(evaluation_function(z0, context)))
    constraints = [
        {"type": "eq", "fun": equality_constraints, "jac": equality_jacobian, "args": (context,)},
        {"type": "ineq", "fun": singularity_margins, "jac": singularity_margin_jacobian, "args": (context,)},
    ]
    return minimize(
        _scaled_objective,
        z0,
        args=(context, scale),
        jac=_scaled_gradient,
        method="SLSQP",
        bounds=design_bounds(context),
        constraints=constraints,
        options={"maxiter": SLSQP_MAX_ITERATIONS, "ftol": SLSQP_FTOL},
    )


def _feasible(z: np.ndarray, context: DesignContext) -> bool:
    """Whether z meets the equality constraints, the bounds and the floor within the tolerances."""
    return bool(np.max(np.abs(equality_constraints(z, context))) <= EQUALITY_TOLERANCE and within_bounds(z, context))


def _residual_objective(z: np.ndarray, context: DesignContext) -> float:
    """Half the squared equality residuals [m^2]."""
    residual = equality_constraints(z, context)
    return 0.5 * float(residual @ residual)


def _residual_gradient(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """Gradient of :func:`_residual_objective`: ``c^T dc/dz`` [m]."""
    return equality_constraints(z, context) @ equality_jacobian(z, context)


def _least_residual(context: DesignContext, floor: bool) -> float:
    """Smallest largest-equality-residual SLSQP finds within the bounds (and the floor) [m].

    Least squares of the equality residuals, from the initial design and
    from the comparison design when there is one.
    """
    constraints = [{"type": "ineq", "fun": singularity_margins, "jac": singularity_margin_jacobian, "args": (context,)}] if floor else []
    starts = [initial_vector(context)] + ([] if context.problem.comparison is None else [comparison_vector(context)])
    best = np.inf
    for z0 in starts:
        run = minimize(
            _residual_objective, z0, args=(context,), jac=_residual_gradient, method="SLSQP", bounds=design_bounds(context),
            constraints=constraints, options={"maxiter": FEASIBILITY_MAX_ITERATIONS, "ftol": FEASIBILITY_FTOL},
        )
        if within_bounds(run.x, context) or not floor:
            best = min(best, float(np.max(np.abs(equality_constraints(run.x, context)))))
    return best


def check_feasible(context: DesignContext) -> None:
    """Raise NumericalError naming what excludes every design: a PL's bounds, or the singular-value floor.

    The constraints and bounds are separate for every PL, so each PL's
    feasibility is tested alone (least squares of its equality residuals
    within its bounds), with and then without the floor.

    Raises
    ------
    NumericalError
        Naming ``bounds.singular_value_floor_m`` when only the floor excludes
        a PL's designs, else ``pl[i]``.
    """
    problem = context.problem
    for index, spec in enumerate(problem.pls):
        comparison = None if problem.comparison is None else (problem.comparison[index],)
        alone = prepare(dataclasses.replace(problem, pls=(spec,), comparison=comparison))
        if _least_residual(alone, floor=True) <= EQUALITY_TOLERANCE:
            continue
        if _least_residual(alone, floor=False) <= EQUALITY_TOLERANCE:
            raise NumericalError(
                f"no design of PL '{spec.name}' within its bounds keeps sigma_min(J) >= {problem.singular_value_floor_m} m/rad",
                where="bounds.singular_value_floor_m",
            )
        raise NumericalError(
            f"no design of PL '{spec.name}' within its bounds reaches the pose with its links summing to L; "
            "widen its link_range_m, base region or length_sum_m, or lower bounds.joint_margin_rad",
            where=f"pl[{index}]",
        )


def optimise_design(problem: DesignProblem) -> DesignResult:
    """Minimise Eq. 13 under the constraints and bounds with SLSQP (Section III-B).

    SLSQP starts from the initial design (Eq. 21-23) and, when the problem
    has a comparison design within the bounds, also from it; the better
    feasible optimum is kept, so the result is never worse than the
    comparison under the same function and bounds.

    Parameters
    ----------
    problem : DesignProblem

    Returns
    -------
    DesignResult

    Raises
    ------
    ConfigError, NumericalError, OutOfReachError
        Inconsistent or infeasible set-up (see :func:`prepare` and
        :func:`check_feasible`), an initial posture out of reach, or no start
        reaching a feasible design.
    """
    context = prepare(problem)
    check_feasible(context)
    starts = {"initial": initial_vector(context)}
    comparison = None
    if problem.comparison is not None:
        z_comparison = comparison_vector(context)
        comparison = score(z_comparison, context)
        if within_bounds(z_comparison, context):
            starts["comparison"] = z_comparison
    runs = {name: _run_slsqp(z0, context) for name, z0 in starts.items()}
    feasible = {name: run for name, run in runs.items() if _feasible(run.x, context)}
    if not feasible:
        raise NumericalError("SLSQP found no feasible design although every PL has one alone; try another initial guess", where="pl")
    start = min(feasible, key=lambda name: evaluation_function(feasible[name].x, context))
    best = feasible[start]
    return DesignResult(
        initial=score(starts["initial"], context),
        optimum=score(best.x, context),
        comparison=comparison,
        start=start,
        iterations=int(best.nit),
        message=str(best.message),
    )


@dataclass(frozen=True)
class WeaveResolution:
    """Resolution of the manipulator and of the fusion across the weave (Eq. 29).

    Attributes
    ----------
    x_m : ndarray, shape (n,)
        Reference x across the weaving range [m].
    manipulator, mle : ndarray, shape (n, 2)
        x and y resolution ``sqrt(Sigma_aa)`` (Fig. 6) [m].
    singular_values_m : ndarray, shape (m, n)
        Smallest singular value of every PL's J [m/rad].
    """

    x_m: np.ndarray
    manipulator: np.ndarray
    mle: np.ndarray
    singular_values_m: np.ndarray


def weave_resolution(chains: Sequence[Chain], pose: Pose, weave: Weave) -> WeaveResolution:
    """Manipulator and fused resolution at ``weave.report_points`` poses across the weaving range.

    Parameters
    ----------
    chains : sequence of Chain
        The manipulator first, then the PLs (tools following the reference).
    pose : Pose
        Weaving centre.
    weave : Weave
        Range of x and number of poses.

    Returns
    -------
    WeaveResolution

    Raises
    ------
    OutOfReachError, NumericalError
        A chain cannot follow the weave (key ``weave.amplitude_m``).
    """
    x = pose.x_m + weave.amplitude_m * np.linspace(-1.0, 1.0, weave.report_points)
    y, phi = np.full_like(x, pose.y_m), np.full_like(x, pose.phi_rad)
    try:
        angles = [chain_joint_angles(chain, x, y, phi) for chain in chains]  # a few chains
    except PlpipeError as error:
        raise _wrap_chain_error(error, "weave.amplitude_m", "the design cannot follow the weave") from error
    covariances = np.array([chain_covariance(chain, theta) for chain, theta in zip(chains, angles)])  # (N, 3, n)
    fused = fuse_mle(
        np.tile(x, (len(chains), 1)), np.tile(y, (len(chains), 1)), *covariances.transpose(1, 0, 2),
        [chain.weight for chain in chains], [chain.name for chain in chains],
    )
    gram = np.stack([jacobian_gram(position_jacobian(theta, chain.links_m, chain.base_angle_rad)) for chain, theta in zip(chains[1:], angles[1:])])
    return WeaveResolution(
        x_m=x,
        manipulator=np.sqrt(covariances[0, [0, 2]].T),  # sqrt(Sigma_xx), sqrt(Sigma_yy)
        mle=np.sqrt(np.stack([fused.sxx, fused.syy], -1)),
        singular_values_m=np.sqrt(np.linalg.eigvalsh(gram)[..., 0]),
    )

