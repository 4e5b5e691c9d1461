"""Constraints and bounds of the PL design, with their Jacobians (Section III-A and the added bounds).

Equalities: every PL's end-effector on the reference at every design pose,
``sum_j l^i_j = L^i`` and a rigid tool (``phi^i`` the same at every pose).
Inequalities: ``sigma_min(J_i) >= floor`` at every pose and
``low_i <= phi^i - phi <= high_i`` (the tool angle offset). Bounds: alpha,
link lengths, base region and joint-angle margins.
"""

from __future__ import annotations

import numpy as np
from plpipe.core.ik import wrap_angle
from plpipe.core.kinematics import position_jacobian
from plpipe.design.jacobian import jacobian_gram, jacobian_pullback, link_unit_vectors, pl_jacobians
from plpipe.design.problem import VectorLayout
from plpipe.design.setup import DesignContext

EQUALITY_TOLERANCE = 1e-6  # [m] or [rad]: largest accepted residual of an equality constraint
INEQUALITY_TOLERANCE_M = 1e-6  # [m/rad] accepted violation of the singular-value floor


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
    directions, _ = link_unit_vectors(theta)  # (m, S, 2, k)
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
    directions, _ = link_unit_vectors(theta)  # (m, S, 2, k)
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
    return np.sqrt(np.linalg.eigvalsh(jacobian_gram(pl_jacobians(links, theta)))[..., 0])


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


def tool_angle_offsets(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """``phi^i - phi`` of every PL at the centre, wrapped to (-pi, pi], shape (m,) [rad]."""
    _, _, _, theta = context.layout.split(z)
    return wrap_angle(theta[:, 0].sum(axis=-1) - context.problem.pose.phi_rad)  # phi^i = sum_j theta_j


def tool_angle_margins(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """Inequality constraints ``offset_i - low_i >= 0`` and ``high_i - offset_i >= 0``, PL by PL, shape (2 m,) [rad].

    The wrap of the offset jumps at +-pi only, outside every allowed range,
    so the margins are smooth wherever they are not both violated.
    """
    offsets = tool_angle_offsets(z, context)
    ranges = np.array([spec.tool_angle_offset_range_rad for spec in context.problem.pls], dtype=float)  # (m, 2)
    return np.stack([offsets - ranges[:, 0], ranges[:, 1] - offsets], -1).ravel()


def tool_angle_margin_jacobian(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """``d(tool_angle_margins)/dz``: +-1 on every joint angle of the centre pose.

    Returns
    -------
    ndarray, shape (2 m, size)
    """
    layout = context.layout
    blocks = np.zeros((layout.pls, 2, layout.block))
    centre = _theta_columns(layout)[0]
    blocks[:, 0, centre] = 1.0  # d(offset - low)/dtheta_0j
    blocks[:, 1, centre] = -1.0  # d(high - offset)/dtheta_0j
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


def within_bounds(z: np.ndarray, context: DesignContext, floor: bool = True) -> bool:
    """Whether z meets its bounds, the tool angle offset bounds and (with ``floor``) the singular-value floor, within the tolerances."""
    low, high = np.array(design_bounds(context), dtype=float).T
    inside = np.all((np.isnan(low) | (z >= low - EQUALITY_TOLERANCE)) & (np.isnan(high) | (z <= high + EQUALITY_TOLERANCE)))
    inside = inside and np.all(tool_angle_margins(z, context) >= -EQUALITY_TOLERANCE)
    return bool(inside and (not floor or np.all(singularity_margins(z, context) >= -INEQUALITY_TOLERANCE_M)))


def inequalities(context: DesignContext, floor: bool = True) -> list[dict]:
    """SLSQP inequality constraints: the tool angle offset bounds and (with ``floor``) the singular-value floor."""
    constraints = [{"type": "ineq", "fun": tool_angle_margins, "jac": tool_angle_margin_jacobian, "args": (context,)}]
    if floor:
        constraints.append({"type": "ineq", "fun": singularity_margins, "jac": singularity_margin_jacobian, "args": (context,)})
    return constraints
