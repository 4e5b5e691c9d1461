"""Checking a PL design problem and computing what does not depend on the design.

The clear errors of an infeasible or inconsistent set-up (pose out of reach,
L too small, bounds that exclude the initial guess) come from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from plpipe.core.ik import wrap_angle
from plpipe.core.kinematics import Chain, joint_positions, joint_resolutions, position_jacobian
from plpipe.core.resolution import chain_joint_angles
from plpipe.design.jacobian import jacobian_gram
from plpipe.design.problem import DesignProblem, PlSpec, VectorLayout, design_offsets
from plpipe.errors import ConfigError, NumericalError, PlpipeError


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
        ``n (J_0 S_0^2 J_0^T)^-1`` at every pose [rad^2/m^2].
    manipulator_joints : ndarray, shape (k + 1, 2)
        Manipulator base and joint positions at the centre [m].
    reference_information : ndarray, shape (2, 2)
        ``Sigma_r^-1`` [1].
    joint_scales : ndarray, shape (m, k)
        ``S_i = diag(r_ij / r_0)`` of every PL [1] (:func:`reference_resolution`);
        with equal encoders ``1 / rho_i`` on every joint.
    """

    problem: DesignProblem
    layout: VectorLayout
    x: np.ndarray
    y: np.ndarray
    manipulator_information: np.ndarray
    manipulator_joints: np.ndarray
    reference_information: np.ndarray
    joint_scales: np.ndarray


def reference_resolution(manipulator: Chain) -> float:
    """r_0, the resolution factored out of the design's covariances: ``sqrt(mean_j r_0j^2)`` [rad].

    The manipulator's encoder resolution when its joints share one; with
    per-joint encoders the root mean square of its r_j (Eq. 3).
    """
    return float(np.sqrt(np.mean(np.square(manipulator.joint_resolutions_rad))))


def joint_scales(resolution_rad: float | tuple[float, ...], joints: int, r0: float) -> np.ndarray:
    """``diag(S) = r_j / r_0`` of a chain's encoders (one r, or r_j per joint [rad]), shape (k,) [1]."""
    return joint_resolutions(resolution_rad, joints) / r0


def reworded_error(error: PlpipeError, where: str, what: str) -> PlpipeError:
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
    theta0, jacobian0 = _manipulator_postures(manipulator, x, y, phi)
    for index, spec in enumerate(problem.pls):
        _check_reach(spec, index, x, y)
    _check_initial(problem)
    joints0 = joint_positions(theta0[:1], manipulator.links_m, manipulator.base_m, manipulator.base_angle_rad)[0]
    r0, k = reference_resolution(manipulator), len(manipulator.links_m)
    return DesignContext(
        problem=problem,
        layout=VectorLayout(len(problem.pls), k, x.size),
        x=x,
        y=y,
        # n (J0 S0^2 J0^T)^-1
        manipulator_information=manipulator.weight * np.linalg.inv(jacobian_gram(jacobian0, joint_scales(manipulator.resolution_rad, k, r0))),
        manipulator_joints=joints0,
        reference_information=np.linalg.inv(np.asarray(problem.reference_covariance, dtype=float)),
        joint_scales=np.stack([joint_scales(spec.resolution_rad, k, r0) for spec in problem.pls]),  # S_i = diag(r_ij / r_0)
    )


def _manipulator_postures(manipulator: Chain, x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Manipulator joint angles (S, k) and Jacobians (S, 2, k) at the design poses, the centre checked first.

    Raises
    ------
    OutOfReachError, NumericalError
        A pose out of reach or singular: key ``pose`` for the centre,
        ``weave.amplitude_m`` for the other design poses.
    """
    for where, poses in (("pose", slice(0, 1)), ("weave.amplitude_m", slice(None))):
        try:
            theta = chain_joint_angles(manipulator, x[poses], y[poses], phi[poses])
        except PlpipeError as error:
            raise reworded_error(error, where, "the manipulator cannot reach the design pose") from error
        jacobian = position_jacobian(theta, manipulator.links_m, manipulator.base_angle_rad)
        _check_manipulator_regular(jacobian, where)
    return theta, jacobian


def _check_range(values: tuple[float, float], where: str, low_limit: float | None = None, high_limit: float | None = None) -> None:
    """Raise ConfigError unless ``low < high`` (and ``low >= low_limit``, ``high <= high_limit`` if given)."""
    low, high = values
    if not low < high:
        raise ConfigError(f"range must have low < high, got [{low}, {high}]", where=where)
    if low_limit is not None and low < low_limit:
        raise ConfigError(f"range must start at or above {low_limit}, got [{low}, {high}]", where=where)
    if high_limit is not None and high > high_limit:
        raise ConfigError(f"range must end at or below {high_limit}, got [{low}, {high}]", where=where)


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
    _check_encoders(problem.manipulator.resolution_rad, k, "manipulator.pulses_per_rev")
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
    _check_range(spec.tool_angle_offset_range_rad, f"{key}.tool_angle_offset_range_rad", -np.pi, np.pi)
    low, high = spec.link_range_m
    if not joints * low <= spec.length_sum_m <= joints * high:
        raise ConfigError(
            f"L = {spec.length_sum_m} m cannot be split into {joints} links within link_range_m [{low}, {high}] m",
            where=f"{key}.length_sum_m",
        )
    _check_encoders(spec.resolution_rad, joints, f"{key}.pulses_per_rev")


def _check_encoders(resolution_rad: float | tuple[float, ...], joints: int, where: str) -> None:
    """Raise ConfigError unless the encoders give one positive r_j per joint."""
    try:
        resolutions = joint_resolutions(resolution_rad, joints)
    except ConfigError as error:
        raise ConfigError(error.message, where=where) from error
    if not np.all(resolutions > 0.0):
        raise ConfigError(f"encoder resolution must be positive, got {resolutions.tolist()}", where=where)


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
        offset, (lo, hi) = float(wrap_angle(spec.initial.phi_rad - problem.pose.phi_rad)), spec.tool_angle_offset_range_rad
        if not lo <= offset <= hi:
            raise ConfigError(
                f"tool angle offset {offset:.4g} rad (phi_initial_rad minus pose.phi_rad) lies outside "
                f"tool_angle_offset_range_rad [{lo}, {hi}]",
                where=f"{key}.phi_initial_rad",
            )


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
