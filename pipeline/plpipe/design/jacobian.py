"""Position Jacobians of link systems and the chain rule through them (Eq. 1-5, Fig. 2).

Shared by the evaluation function and the constraints of the PL design.
"""

from __future__ import annotations

import numpy as np
from plpipe.core.kinematics import absolute_link_angles, position_jacobian, resolution_covariance


def symmetric_matrix(sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray) -> np.ndarray:
    """Stack symmetric 2x2 entries (shape (...)) into matrices, shape (..., 2, 2)."""
    return np.stack([np.stack([sxx, sxy], -1), np.stack([sxy, syy], -1)], -2)


def jacobian_gram(jacobian: np.ndarray, scales: np.ndarray | float = 1.0) -> np.ndarray:
    """``J S^2 J^T`` of position Jacobians, ``S = diag(s_j)`` (Eq. 5 with R = S; R = I by default).

    Parameters
    ----------
    jacobian : ndarray, shape (..., 2, k)
        [m/rad].
    scales : float or ndarray, shape (k,)
        s_j of every joint [1] (the encoders' r_j over the reference resolution).

    Returns
    -------
    ndarray, shape (..., 2, 2)
        [m^2/rad^2].
    """
    return symmetric_matrix(*resolution_covariance(jacobian, scales))


def link_unit_vectors(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    _, normals = link_unit_vectors(theta)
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
    directions, normals = link_unit_vectors(theta)
    after = np.flip(np.cumsum(np.flip(position_gradient, 0), 0), 0)[1:]  # H_m = sum_{j>m} h_j, shape (k, 2)
    grad_links = np.einsum("mi,im->m", after, directions)  # df/dl_m = H_m . e_m
    moment = np.asarray(link_lengths, dtype=float) * np.einsum("mi,im->m", after, normals)  # l_m H_m . u_m
    grad_theta = np.flip(np.cumsum(np.flip(moment)))  # df/dtheta_p = sum_{m>=p} l_m H_m . u_m
    return grad_theta, grad_links, position_gradient.sum(axis=0)


def pl_jacobians(links: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Jacobians (m, S, 2, k) of every PL at every pose [m/rad]."""
    return np.stack([position_jacobian(theta[i], links[i]) for i in range(links.shape[0])])  # a few PLs


def jacobians_and_informations(links: np.ndarray, theta: np.ndarray, scales: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians (m, S, 2, k) and ``(J_i S_i^2 J_i^T)^-1`` (m, S, 2, 2) of every PL at every pose.

    ``scales`` (m, k) holds each PL's ``S_i = diag(r_ij / r_0)`` (Eq. 3, see :mod:`plpipe.design.objective`).
    """
    jacobians = pl_jacobians(links, theta)
    grams = np.stack([jacobian_gram(jacobians[i], scales[i]) for i in range(links.shape[0])])  # a few PLs
    return jacobians, np.linalg.inv(grams)
