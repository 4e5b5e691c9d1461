"""The evaluation function of the PL design (Eq. 12-17), its gradient and its optimal alpha.

With the encoder resolution factored out, i.e. every covariance divided by
the manipulator's ``r_0^2``::

    M_s  = n (J_0 S_0^2 J_0^T)^-1 + sum_i (J_i S_i^2 J_i^T)^-1   fused Sigma^-1 r_0^2 (Eq. 12)
    I1   = mean_s || alpha^2 Sigma_r^-1 - M_s ||_F^2              (Eq. 14)
    I2   = -w_alpha alpha^2                                        (Eq. 15)
    I3.. = sum_i sum_j w_j || x_j^0 - x_j^i ||  at pose 0           (Eq. 16-17)

with ``S_i = diag(r_ij / r_0)``, so that ``r_0^2 J_i S_i^2 J_i^T`` is Sigma_i of
Eq. 3-5 with ``R = diag(r_i1 ... r_ik)``. With one resolution per chain this
is the paper's ``rho_i^2 (J_i J_i^T)^-1``, ``rho_i = r_0 / r_i`` (1 with equal
encoders); r_0 is :func:`plpipe.design.setup.reference_resolution`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from plpipe.core.kinematics import joint_positions
from plpipe.design.jacobian import jacobian_pullback, jacobians_and_informations, joints_pullback
from plpipe.design.setup import DesignContext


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


def fused_information(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """``M_s = r_0^2 Sigma_s^-1 = n (J0 S0^2 J0^T)^-1 + sum_i (J_i S_i^2 J_i^T)^-1`` (Eq. 12).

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
    _, information = jacobians_and_informations(links, theta, context.joint_scales)
    return _fuse(information, context)


def _fuse(information: np.ndarray, context: DesignContext) -> np.ndarray:
    """``M_s`` from the PLs' ``(J S^2 J^T)^-1`` (m, S, 2, 2): their sum added to the manipulator's."""
    return context.manipulator_information + information.sum(axis=0)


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

    ``dI1/dJ_i = (4 / S) A_i E A_i J_i S_i^2`` with ``A_i = (J_i S_i^2 J_i^T)^-1``
    (from ``dA = -A dG A``, ``dG = dJ S^2 J^T + J S^2 dJ^T``; equal encoders:
    ``(4 rho_i^2 / S) A E A J`` with ``A = (J J^T)^-1``); ``dI1/dalpha =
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
    jacobians, information = jacobians_and_informations(links, theta, context.joint_scales)
    error = alpha * alpha * context.reference_information - _fuse(information, context)  # E_s
    grad_alpha = 4.0 * alpha * np.mean(np.einsum("sab,ab->s", error, context.reference_information))  # 2 alpha dI1/dbeta
    grad_alpha -= 2.0 * problem.weights.alpha * alpha  # dI2/dalpha
    scaled = jacobians * np.square(context.joint_scales)[:, None, None, :]  # J_i S_i^2
    # dI1/dJ_i = (4 / S) A_i E A_i J_i S_i^2
    jacobian_gradient = (4.0 / layout.poses) * information @ error[None] @ information @ scaled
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
