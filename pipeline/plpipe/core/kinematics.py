"""Planar serial-chain kinematics, vectorised over samples (paper Section II-A).

Conventions, for a chain of k revolute joints:

- absolute link angles ``a_j = base_angle + theta_1 + ... + theta_j``;
- end-effector ``x = base_x + sum_j l_j cos a_j``, ``y = base_y + sum_j l_j sin a_j``;
- posture angle ``phi = a_k`` (the last link's absolute angle).

Angles in [rad], lengths in [m]. Arrays of samples come first: ``theta`` has
shape (n, k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * np.pi  # [rad] per revolution


def encoder_resolution(pulses_per_rev: float, quadrature: float = 4.0, gear_ratio: float = 1.0) -> float:
    """Joint-angle resolution of an incremental encoder (Section IV-A).

    Parameters
    ----------
    pulses_per_rev : float
        Encoder lines per motor revolution [1].
    quadrature : float
        Edge multiplication of the counter [1].
    gear_ratio : float
        Motor revolutions per joint revolution [1].

    Returns
    -------
    float
        ``r = 2 pi / (pulses_per_rev * quadrature * gear_ratio)`` [rad/count].
    """
    return TWO_PI / (pulses_per_rev * quadrature * gear_ratio)


def _running_sum(values: np.ndarray) -> np.ndarray:
    """Cumulative sums along the last axis, one column at a time.

    The same sums in the same order as ``np.cumsum``, but on (n, k) arrays
    with a handful of joints k the column additions run much faster than
    the row-by-row cumulative sum over the short axis.
    """
    out = np.empty_like(values)
    out[..., 0] = values[..., 0]
    for j in range(1, values.shape[-1]):
        np.add(out[..., j - 1], values[..., j], out=out[..., j])  # s_j = s_(j-1) + v_j
    return out


def absolute_link_angles(theta: np.ndarray, base_angle: float = 0.0) -> np.ndarray:
    """Absolute angle of every link.

    Parameters
    ----------
    theta : ndarray, shape (n, k)
        Joint angles [rad].
    base_angle : float
        Angle of the base frame [rad].

    Returns
    -------
    ndarray, shape (n, k)
        ``a_j = base_angle + theta_1 + ... + theta_j`` [rad].
    """
    return base_angle + _running_sum(np.asarray(theta, dtype=float))


def _link_cos_sin(theta: np.ndarray, base_angle: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Absolute link angles a and their cosines and sines, each shape (n, k)."""
    a = absolute_link_angles(theta, base_angle)
    return a, np.cos(a), np.sin(a)


def joint_positions(
    theta: np.ndarray,
    link_lengths: np.ndarray,
    base_xy: tuple[float, float] = (0.0, 0.0),
    base_angle: float = 0.0,
) -> np.ndarray:
    """Positions of the base, every joint and the end-effector (Fig. 2).

    Parameters
    ----------
    theta : ndarray, shape (n, k)
        Joint angles [rad].
    link_lengths : ndarray, shape (k,)
        Link lengths [m].
    base_xy : (float, float)
        Base position [m].
    base_angle : float
        Base frame angle [rad].

    Returns
    -------
    ndarray, shape (n, k + 1, 2)
        ``[..., 0, :]`` is the base, ``[..., j, :]`` the end of link j [m].
    """
    _, cos_a, sin_a = _link_cos_sin(theta, base_angle)
    lengths = np.asarray(link_lengths, dtype=float)
    steps = np.stack([lengths * cos_a, lengths * sin_a], axis=-1)  # (n, k, 2)
    base = np.broadcast_to(np.asarray(base_xy, dtype=float), steps[..., :1, :].shape)
    return np.concatenate([base, base + np.cumsum(steps, axis=-2)], axis=-2)


def _end_effector(
    a: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray, lengths: np.ndarray, base_xy: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, y, phi from the link angles and their cosines and sines."""
    x = base_xy[0] + cos_a @ lengths  # x = x0 + sum l_j cos a_j
    y = base_xy[1] + sin_a @ lengths  # y = y0 + sum l_j sin a_j
    return x, y, a[..., -1]


def _jacobian(cos_a: np.ndarray, sin_a: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """J (n, 2, k) from the link cosines and sines: column j sums the links m >= j, from the last link back."""
    k = cos_a.shape[-1]
    length_cos, length_sin = lengths * cos_a, lengths * sin_a  # l_m cos a_m, l_m sin a_m
    jacobian = np.empty(cos_a.shape[:-1] + (2, k))
    dx, dy = jacobian[..., 0, :], jacobian[..., 1, :]
    np.negative(length_sin[..., k - 1], out=dx[..., k - 1])
    dy[..., k - 1] = length_cos[..., k - 1]
    for j in range(k - 2, -1, -1):
        np.subtract(dx[..., j + 1], length_sin[..., j], out=dx[..., j])  # dx/dtheta_j = -sum_{m>=j} l_m sin a_m
        np.add(dy[..., j + 1], length_cos[..., j], out=dy[..., j])  # dy/dtheta_j = sum_{m>=j} l_m cos a_m
    return jacobian


def forward_kinematics(
    theta: np.ndarray,
    link_lengths: np.ndarray,
    base_xy: tuple[float, float] = (0.0, 0.0),
    base_angle: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """End-effector position and posture angle.

    Parameters
    ----------
    theta : ndarray, shape (n, k)
        Joint angles [rad].
    link_lengths : ndarray, shape (k,)
        Link lengths [m].
    base_xy : (float, float)
        Base position [m].
    base_angle : float
        Base frame angle [rad].

    Returns
    -------
    x, y : ndarray, shape (n,)
        End-effector position [m].
    phi : ndarray, shape (n,)
        Absolute angle of the last link [rad].
    """
    a, cos_a, sin_a = _link_cos_sin(theta, base_angle)
    return _end_effector(a, cos_a, sin_a, np.asarray(link_lengths, dtype=float), base_xy)


def position_jacobian(theta: np.ndarray, link_lengths: np.ndarray, base_angle: float = 0.0) -> np.ndarray:
    """Position Jacobian ``J = d(x, y) / d(theta)`` (Eq. 1-2).

    Joint j moves every link from j on, so column j sums the link terms from j
    to k: ``dx/dtheta_j = -sum_{m>=j} l_m sin a_m``, ``dy/dtheta_j = sum_{m>=j} l_m cos a_m``.

    Parameters
    ----------
    theta : ndarray, shape (n, k)
        Joint angles [rad].
    link_lengths : ndarray, shape (k,)
        Link lengths [m].
    base_angle : float
        Base frame angle [rad].

    Returns
    -------
    ndarray, shape (n, 2, k)
        Jacobian [m/rad].
    """
    _, cos_a, sin_a = _link_cos_sin(theta, base_angle)
    return _jacobian(cos_a, sin_a, np.asarray(link_lengths, dtype=float))


def pose_and_jacobian(
    theta: np.ndarray,
    link_lengths: np.ndarray,
    base_xy: tuple[float, float] = (0.0, 0.0),
    base_angle: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`forward_kinematics` and :func:`position_jacobian` sharing one evaluation of cos and sin.

    The cosines and sines of the link angles are most of the cost of both;
    the results are identical to the two separate calls (Eq. 1-2).

    Parameters
    ----------
    theta : ndarray, shape (n, k)
        Joint angles [rad].
    link_lengths : ndarray, shape (k,)
        Link lengths [m].
    base_xy : (float, float)
        Base position [m].
    base_angle : float
        Base frame angle [rad].

    Returns
    -------
    x, y : ndarray, shape (n,)
        End-effector position [m].
    phi : ndarray, shape (n,)
        Absolute angle of the last link [rad].
    jacobian : ndarray, shape (n, 2, k)
        Jacobian [m/rad].
    """
    a, cos_a, sin_a = _link_cos_sin(theta, base_angle)
    lengths = np.asarray(link_lengths, dtype=float)
    return (*_end_effector(a, cos_a, sin_a, lengths, base_xy), _jacobian(cos_a, sin_a, lengths))


def resolution_covariance(jacobian: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resolution covariance ``Sigma = J R R^T J^T`` with ``R = r I`` (Eq. 3-5).

    Parameters
    ----------
    jacobian : ndarray, shape (n, 2, k)
        Position Jacobian [m/rad].
    resolution : float
        Encoder resolution r of every joint of the chain [rad].

    Returns
    -------
    sxx, sxy, syy : ndarray, shape (n,)
        The three distinct entries of the symmetric 2x2 Sigma [m^2].
    """
    jx = jacobian[..., 0, :]
    jy = jacobian[..., 1, :]
    r2 = resolution * resolution
    sxx = r2 * np.einsum("...k,...k->...", jx, jx)  # r^2 J_x . J_x
    sxy = r2 * np.einsum("...k,...k->...", jx, jy)  # r^2 J_x . J_y
    syy = r2 * np.einsum("...k,...k->...", jy, jy)  # r^2 J_y . J_y
    return sxx, sxy, syy


@dataclass(frozen=True)
class Chain:
    """Geometry and encoders of one planar link system.

    Attributes
    ----------
    name : str
        System name (``"manipulator"``, ``"pl1"``, ...).
    links_m : tuple of float, length k
        Link lengths [m], base link first.
    base_m : (float, float)
        Base position [m].
    base_angle_rad : float
        Base frame angle [rad].
    resolution_rad : float
        Encoder resolution r of every joint [rad].
    weight : float
        Weight n_i of the chain in the MLE (Eq. 6, 11-12) [1].
    tool_angle_offset_rad : float
        This chain's last-link angle minus the reference's at the same pose [rad].
    elbow : int
        Sign of theta_2 chosen by inverse kinematics (+1 or -1).
    """

    name: str
    links_m: tuple[float, ...]
    base_m: tuple[float, float] = (0.0, 0.0)
    base_angle_rad: float = 0.0
    resolution_rad: float = 0.0
    weight: float = 1.0
    tool_angle_offset_rad: float = 0.0
    elbow: int = -1

    @property
    def n_joints(self) -> int:
        """Number of joints k."""
        return len(self.links_m)
