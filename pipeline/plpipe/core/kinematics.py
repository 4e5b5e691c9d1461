"""Planar serial-chain kinematics, vectorised over samples (paper Section II-A).

Conventions, for a chain of k revolute joints:

- absolute link angles ``a_j = base_angle + theta_1 + ... + theta_j``;
- end-effector ``x = base_x + sum_j l_j cos a_j``, ``y = base_y + sum_j l_j sin a_j``;
- posture angle ``phi = a_k`` (the last link's absolute angle).

Angles in [rad], lengths in [m]. Arrays of samples come first: ``theta`` has
shape (n, k). Inside, every quantity is held joint-major, one contiguous
column over the samples per joint (whole-column operations, no strided
writes); the Jacobian is returned as a samples-first view of that buffer.
Rows are written as ``out[j, ...]``, which stays an array view even for a
single pose (theta of shape (k,)).

The per-sample work of the Jacobian and of the pose with its covariance runs
in the compiled kernel when it is installed, else in the numpy code here,
which it reproduces bit for bit (:mod:`plpipe.core.kinematics_kernel`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from plpipe.core.kinematics_kernel import compiled_kernel
from plpipe.core.tiles import TILE_SAMPLES, tiles
from plpipe.errors import ConfigError

TWO_PI = 2.0 * np.pi  # [rad] per revolution


def encoder_resolution(
    pulses_per_rev: float | np.ndarray, quadrature: float | np.ndarray = 4.0, gear_ratio: float | np.ndarray = 1.0
) -> float | np.ndarray:
    """Joint-angle resolution of incremental encoders (Section IV-A, the r_j of Eq. 3).

    Parameters
    ----------
    pulses_per_rev : float or ndarray, shape (k,)
        Encoder lines per motor revolution [1], one number or one per joint.
    quadrature : float or ndarray, shape (k,)
        Edge multiplication of the counter [1].
    gear_ratio : float or ndarray, shape (k,)
        Motor revolutions per joint revolution [1].

    Returns
    -------
    float or ndarray, shape (k,)
        ``r_j = 2 pi / (pulses_per_rev_j * quadrature_j * gear_ratio_j)``
        [rad/count]; a float when every argument is a number.
    """
    counts_per_rev = np.multiply(np.multiply(pulses_per_rev, quadrature), gear_ratio)
    with np.errstate(over="ignore", divide="ignore"):  # a subnormal product gives inf: the config check names it
        resolution = TWO_PI / counts_per_rev
    return float(resolution) if np.ndim(resolution) == 0 else resolution


def joint_resolutions(resolution: float | Sequence[float] | np.ndarray, joints: int) -> np.ndarray:
    """The encoder resolution of every joint, ``diag(R)`` of Eq. 3.

    Parameters
    ----------
    resolution : float or sequence of float, length k
        r of every joint (one number), or r_j per joint [rad/count].
    joints : int
        Number of joints k.

    Returns
    -------
    ndarray, shape (k,)
        r_j [rad/count].

    Raises
    ------
    ConfigError
        A sequence whose length is not k.
    """
    values = np.asarray(resolution, dtype=float)
    if values.ndim == 0:
        return np.full(joints, float(values))
    if values.shape != (joints,):
        raise ConfigError(f"needs one encoder resolution per joint ({joints}), got {values.size}")
    return values


def _link_angle_rows(theta: np.ndarray, base_angle: float, out: np.ndarray) -> np.ndarray:
    """Absolute link angles written joint-major into ``out``, shape (k, ...): row j is a_j.

    Each row is contiguous, so the running sum over the joints adds whole
    columns instead of walking the short joint axis of every sample.
    """
    out[0, ...] = theta[..., 0]
    for j in range(1, out.shape[0]):
        np.add(out[j - 1], theta[..., j], out=out[j, ...])  # s_j = s_(j-1) + theta_j
    out += base_angle  # a_j = base_angle + s_j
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
        ``a_j = base_angle + theta_1 + ... + theta_j`` [rad] (a view of a
        joint-major array).
    """
    theta = np.asarray(theta, dtype=float)
    rows = np.empty((theta.shape[-1],) + theta.shape[:-1])
    return np.moveaxis(_link_angle_rows(theta, base_angle, rows), 0, -1)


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
    a = absolute_link_angles(theta, base_angle)
    lengths = np.asarray(link_lengths, dtype=float)
    steps = np.stack([lengths * np.cos(a), lengths * np.sin(a)], axis=-1)  # (n, k, 2)
    base = np.broadcast_to(np.asarray(base_xy, dtype=float), steps[..., :1, :].shape)
    return np.concatenate([base, base + np.cumsum(steps, axis=-2)], axis=-2)


def _fill_jacobian_rows(theta: np.ndarray, link_lengths: np.ndarray, base_angle: float, rows: np.ndarray, phi: np.ndarray) -> None:
    """Write the Jacobian joint-major into ``rows`` (2, k, ...) and the posture angle into ``phi`` (...) (Eq. 1-2).

    ``rows[0, j] = dx/dtheta_j`` and ``rows[1, j] = dy/dtheta_j``, each a
    contiguous column over the samples. Joint j moves every link from j on,
    so column j sums the link terms from the last link back to j; column 0
    sums them all, which is the end-effector offset from the base.
    """
    k = theta.shape[-1]
    dx, dy = rows[0], rows[1]
    _link_angle_rows(theta, base_angle, out=dx)  # dx holds a_j until its sines replace it
    np.copyto(phi, dx[-1])  # phi = a_k
    lengths = np.asarray(link_lengths, dtype=float).reshape((k,) + (1,) * (theta.ndim - 1))
    np.cos(dx, out=dy)
    np.sin(dx, out=dx)
    dy *= lengths  # l_m cos a_m
    dx *= -lengths  # -l_m sin a_m
    for j in range(k - 2, -1, -1):
        np.add(dx[j + 1], dx[j], out=dx[j, ...])  # dx/dtheta_j = -sum_{m>=j} l_m sin a_m
        np.add(dy[j + 1], dy[j], out=dy[j, ...])  # dy/dtheta_j = sum_{m>=j} l_m cos a_m


def _kernel_arguments(flat: np.ndarray, link_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """theta (n, k) joint-major (k, n) and the link lengths (k,), C-contiguous float64 as the compiled kernel reads them.

    No copy for the angles of :func:`plpipe.io.columns.theta_matrix`, whose joints are already contiguous columns.
    """
    return np.ascontiguousarray(flat.T), np.ascontiguousarray(link_lengths, dtype=float)


def _jacobian_rows(theta: np.ndarray, link_lengths: np.ndarray, base_angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Posture angle phi (...) and the joint-major Jacobian (2, k, ...) in new arrays (see :func:`_fill_jacobian_rows`).

    By the compiled kernel, or filled a cache-sized tile of samples at a time (:mod:`plpipe.core.tiles`).
    """
    theta = np.asarray(theta, dtype=float)
    flat = theta.reshape(-1, theta.shape[-1])  # (n, k), samples of any leading shape in a row
    rows = np.empty((2, flat.shape[1], flat.shape[0]))
    phi = np.empty(flat.shape[0])
    kernel = compiled_kernel()
    if kernel is not None:
        kernel.jacobian(*_kernel_arguments(flat, link_lengths), float(base_angle), rows, phi, *flat.shape)
    else:
        for tile in tiles(flat.shape[0]):  # a cache-sized tile at a time
            _fill_jacobian_rows(flat[tile], link_lengths, base_angle, rows[:, :, tile], phi[tile])
    # phi[()]: a scalar for a single pose, as indexing gives
    return phi.reshape(theta.shape[:-1])[()], rows.reshape(rows.shape[:2] + theta.shape[:-1])


def _pose(
    phi: np.ndarray, rows: np.ndarray, base_xy: tuple[float, float], out: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, y, phi from the joint-major Jacobian: its column 0 sums every link (x, y into ``out`` if given)."""
    x_out, y_out = (None, None) if out is None else out
    x = np.add(base_xy[0], rows[1, 0], out=x_out)  # x = x0 + sum_j l_j cos a_j
    y = np.subtract(base_xy[1], rows[0, 0], out=y_out)  # y = y0 + sum_j l_j sin a_j
    return x, y, phi


def _as_samples_first(rows: np.ndarray) -> np.ndarray:
    """The joint-major (2, k, ...) Jacobian viewed with the samples first, shape (..., 2, k)."""
    return np.moveaxis(rows, (0, 1), (-2, -1))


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
    return _pose(*_jacobian_rows(theta, link_lengths, base_angle), base_xy)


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
        Jacobian [m/rad]; a view of a joint-major array (each ``J[:, i, j]``
        is contiguous), so not C-contiguous.
    """
    return _as_samples_first(_jacobian_rows(theta, link_lengths, base_angle)[1])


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
        Jacobian [m/rad], laid out as by :func:`position_jacobian`.
    """
    phi, rows = _jacobian_rows(theta, link_lengths, base_angle)
    return (*_pose(phi, rows, base_xy), _as_samples_first(rows))


def _fill_covariance_rows(jx: np.ndarray, jy: np.ndarray, r2: np.ndarray, out: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """``(J_x R^2 J_x, J_x R^2 J_y, J_y R^2 J_y)`` from joint-major rows (k, m) into ``out`` (Eq. 3-5).

    ``r2`` holds r_j^2 (k,). Element-wise products added joint by joint, so
    every sample's sums are the same whatever the layout or the tiling
    (einsum's are not). r_1^2 is factored out; a joint whose r_j equals r_1
    (every joint of a uniform encoder set) is scaled by exactly nothing.
    """
    scale = r2 / r2[0]  # (r_j / r_1)^2
    term = np.empty_like(out[0])
    for entry, u, v in zip(out, (jx, jx, jy), (jx, jy, jy)):
        np.multiply(u[0], v[0], out=entry)
        for j in range(1, u.shape[0]):
            np.multiply(u[j], v[j], out=term)
            if scale[j] != 1.0:
                term *= scale[j]
            entry += term  # sum_j (r_j / r_1)^2 u_j v_j
        entry *= r2[0]  # Sigma = J R R^T J^T, R = diag(r_j)


def resolution_covariance(
    jacobian: np.ndarray, resolution: float | Sequence[float] | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resolution covariance ``Sigma = J R R^T J^T`` with ``R = diag(r_1 ... r_k)`` (Eq. 3-5).

    Parameters
    ----------
    jacobian : ndarray, shape (n, 2, k)
        Position Jacobian [m/rad].
    resolution : float or sequence of float, length k
        Encoder resolution r of every joint, or r_j per joint [rad].

    Returns
    -------
    sxx, sxy, syy : ndarray, shape (n,)
        The three distinct entries of the symmetric 2x2 Sigma [m^2].
    """
    jacobian = np.asarray(jacobian, dtype=float)
    r2 = np.square(joint_resolutions(resolution, jacobian.shape[-1]))
    rows = np.moveaxis(jacobian, (-2, -1), (0, 1)).reshape(2, jacobian.shape[-1], -1)  # (2, k, n), joint-major
    entries = [np.empty(rows.shape[-1]) for _ in range(3)]
    for tile in tiles(rows.shape[-1]):  # a cache-sized tile at a time, as pose_and_covariance
        _fill_covariance_rows(rows[0, :, tile], rows[1, :, tile], r2, [entry[tile] for entry in entries])
    sxx, sxy, syy = (entry.reshape(jacobian.shape[:-2]) for entry in entries)
    return sxx, sxy, syy


def pose_and_covariance(
    theta: np.ndarray,
    link_lengths: np.ndarray,
    resolution: float | Sequence[float] | np.ndarray,
    base_xy: tuple[float, float] = (0.0, 0.0),
    base_angle: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """End-effector pose and resolution covariance, without keeping the Jacobian (Eq. 1-5).

    The same numbers as :func:`pose_and_jacobian` followed by
    :func:`resolution_covariance`, computed a cache-sized tile of samples at
    a time (:mod:`plpipe.core.tiles`): only a tile's Jacobian ever exists.

    Parameters
    ----------
    theta : ndarray, shape (n, k)
        Joint angles [rad].
    link_lengths : ndarray, shape (k,)
        Link lengths [m].
    resolution : float or sequence of float, length k
        Encoder resolution r of every joint, or r_j per joint [rad].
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
    sxx, sxy, syy : ndarray, shape (n,)
        Entries of the resolution covariance Sigma [m^2].
    """
    theta = np.asarray(theta, dtype=float)
    flat = theta.reshape(-1, theta.shape[-1])  # (n, k), samples of any leading shape in a row
    r2 = np.square(joint_resolutions(resolution, flat.shape[1]))
    results = [np.empty(flat.shape[0]) for _ in range(6)]  # x, y, phi, sxx, sxy, syy
    kernel = compiled_kernel()
    if kernel is not None:
        base = np.array(base_xy, dtype=float)
        kernel.pose_and_covariance(*_kernel_arguments(flat, link_lengths), float(base_angle), base, r2 / r2[0], float(r2[0]), *results, *flat.shape)
    else:
        _numpy_pose_and_covariance(flat, link_lengths, r2, base_xy, base_angle, results)
    x, y, phi, sxx, sxy, syy = (result.reshape(theta.shape[:-1]) for result in results)
    return x, y, phi, sxx, sxy, syy


def _numpy_pose_and_covariance(
    flat: np.ndarray, link_lengths: np.ndarray, r2: np.ndarray, base_xy: tuple[float, float], base_angle: float, results: list[np.ndarray]
) -> None:
    """:func:`pose_and_covariance` of theta (n, k) into ``results`` (six arrays (n,)) in numpy, a cache-sized tile at a time.

    The specification of the compiled kernel: only a tile's Jacobian ever exists.
    """
    scratch = np.empty((2, flat.shape[1], TILE_SAMPLES))  # one tile's Jacobian, reused
    for tile in tiles(flat.shape[0]):
        x, y, phi, sxx, sxy, syy = (result[tile] for result in results)
        rows = scratch[:, :, : x.size]
        _fill_jacobian_rows(flat[tile], link_lengths, base_angle, rows, phi)
        _pose(phi, rows, base_xy, out=(x, y))
        _fill_covariance_rows(rows[0], rows[1], r2, (sxx, sxy, syy))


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
    resolution_rad : float or tuple of float, length k
        Encoder resolution r of every joint, or r_j per joint (Eq. 3) [rad].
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
    resolution_rad: float | tuple[float, ...] = 0.0
    weight: float = 1.0
    tool_angle_offset_rad: float = 0.0
    elbow: int = -1

    @property
    def n_joints(self) -> int:
        """Number of joints k."""
        return len(self.links_m)

    @property
    def joint_resolutions_rad(self) -> np.ndarray:
        """r_j of every joint, shape (k,) [rad] (:func:`joint_resolutions`)."""
        return joint_resolutions(self.resolution_rad, self.n_joints)
