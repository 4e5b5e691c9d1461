"""Closed-form inverse kinematics of planar 2- and 3-link chains (Section II-A).

The inverse of :func:`plpipe.core.kinematics.forward_kinematics`, vectorised
over samples. Supported chain lengths:

- k = 3: position and posture angle ``phi`` (the last link's absolute angle);
- k = 2: position only, ``phi`` is ignored.

Other lengths raise :class:`~plpipe.errors.ConfigError` (a 1-link chain only
reaches a circle, a longer one has infinitely many solutions).

All returned joint angles are wrapped to (-pi, pi].
"""

from __future__ import annotations

import numpy as np
from plpipe.errors import ConfigError, InputError, OutOfReachError, plain

SUPPORTED_LINK_COUNTS = (2, 3)  # chain lengths k with a closed-form solution
REACH_TOLERANCE = 1e-12  # [1] slack on the reach annulus, relative to l1 + l2
ELBOW_BRANCHES = (-1, 1)  # sign of theta_2


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi].

    Parameters
    ----------
    angle : ndarray
        Angles [rad].

    Returns
    -------
    ndarray
        The same angles in (-pi, pi] [rad]; -pi maps to +pi.
    """
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    # np.mod can round a tiny negative argument up to exactly 2 pi, giving -pi: fold it back
    return np.where(wrapped <= -np.pi, wrapped + 2.0 * np.pi, wrapped)


def _check_chain(link_lengths: np.ndarray, elbow: int) -> None:
    """Raise ConfigError for an unsupported chain length, a bad length or a bad branch."""
    if link_lengths.ndim != 1 or link_lengths.size not in SUPPORTED_LINK_COUNTS:
        raise ConfigError(
            f"inverse kinematics supports chains of {' or '.join(map(str, SUPPORTED_LINK_COUNTS))} links, "
            f"got link lengths of shape {link_lengths.shape}",
            where="links_m",
        )
    if not np.all(np.isfinite(link_lengths)) or np.any(link_lengths <= 0.0):
        raise ConfigError(f"link lengths must be finite and positive, got {link_lengths.tolist()}", where="links_m")
    if elbow not in ELBOW_BRANCHES:
        raise ConfigError(f"elbow must be +1 or -1, got {plain(elbow)}", where="elbow")


def _check_finite(x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> None:
    """Raise InputError naming the first sample whose pose is not finite."""
    bad = ~(np.isfinite(x) & np.isfinite(y) & np.isfinite(phi))
    if np.any(bad):
        first = int(np.argmax(bad))
        raise InputError(
            f"pose is not finite: x={x[first]}, y={y[first]}, phi={phi[first]}",
            where=f"sample {first}",
        )


def _two_link(
    u: np.ndarray, v: np.ndarray, l1: float, l2: float, elbow: int, point: str
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles of a 2-link chain whose tip is at (u, v) in the base frame.

    Raises OutOfReachError naming the first sample outside the annulus
    ``|l1 - l2| <= |(u, v)| <= l1 + l2``.
    """
    distance = np.hypot(u, v)  # |(u, v)| [m]
    reach_min, reach_max = abs(l1 - l2), l1 + l2
    slack = REACH_TOLERANCE * reach_max
    outside = (distance > reach_max + slack) | (distance < reach_min - slack)
    if np.any(outside):
        first = int(np.argmax(outside))
        raise OutOfReachError(
            f"pose out of reach: the {point} is {distance[first]:.6g} m from the base, "
            f"reach is [{reach_min:.6g}, {reach_max:.6g}] m",
            where=f"sample {first}",
        )
    # cos theta_2 = (d^2 - l1^2 - l2^2) / (2 l1 l2)  (law of cosines)
    cos_theta2 = np.clip((distance * distance - l1 * l1 - l2 * l2) / (2.0 * l1 * l2), -1.0, 1.0)
    theta2 = elbow * np.arccos(cos_theta2)
    # theta_1 = atan2(v, u) - atan2(l2 sin theta_2, l1 + l2 cos theta_2)
    theta1 = np.arctan2(v, u) - np.arctan2(l2 * np.sin(theta2), l1 + l2 * np.cos(theta2))
    return theta1, theta2


def inverse_kinematics(
    x: np.ndarray,
    y: np.ndarray,
    phi: np.ndarray,
    link_lengths: np.ndarray,
    base_xy: tuple[float, float] = (0.0, 0.0),
    base_angle: float = 0.0,
    elbow: int = -1,
) -> np.ndarray:
    """Joint angles that put the end-effector at (x, y) with posture angle phi.

    For k = 3 the wrist (end of link 2) is ``(x, y) - l3 (cos phi, sin phi)``;
    links 1-2 reach it by the law of cosines with ``sign(theta_2) = elbow``,
    and ``theta_3 = phi - base_angle - theta_1 - theta_2``. For k = 2 the tip
    itself is solved and ``phi`` is ignored. Every angle is wrapped to
    (-pi, pi]; a fully folded or stretched elbow gives ``theta_2 = pi`` or 0
    on either branch.

    Parameters
    ----------
    x, y : ndarray, shape (n,) or scalar
        End-effector position [m].
    phi : ndarray, shape (n,) or scalar
        Absolute angle of the last link [rad] (ignored when k = 2).
    link_lengths : ndarray, shape (k,)
        Link lengths [m], k = 2 or 3.
    base_xy : (float, float)
        Base position [m].
    base_angle : float
        Base frame angle [rad].
    elbow : int
        Branch: +1 or -1, the sign of theta_2.

    Returns
    -------
    ndarray, shape (n, k)
        Joint angles [rad] in (-pi, pi]; scalar poses give n = 1.

    Raises
    ------
    ConfigError
        Unsupported chain length, non-positive link length or bad ``elbow``.
    InputError
        A pose is not finite (names the first sample).
    OutOfReachError
        Any pose is out of reach (names the first sample, its distance and
        the reach annulus).
    """
    lengths = np.asarray(link_lengths, dtype=float)
    _check_chain(lengths, elbow)
    x, y, phi = (np.atleast_1d(np.asarray(value, dtype=float)) for value in np.broadcast_arrays(x, y, phi))
    _check_finite(x, y, phi)
    # express the pose in the base frame: rotate (p - base) by -base_angle
    cos_b, sin_b = np.cos(base_angle), np.sin(base_angle)
    dx, dy = x - base_xy[0], y - base_xy[1]
    u = cos_b * dx + sin_b * dy
    v = -sin_b * dx + cos_b * dy
    if lengths.size == 2:
        theta1, theta2 = _two_link(u, v, lengths[0], lengths[1], elbow, "end-effector")
        return wrap_angle(np.stack([theta1, theta2], axis=-1))
    local_phi = phi - base_angle  # last-link angle in the base frame
    wrist_u = u - lengths[2] * np.cos(local_phi)  # wrist = tip - l3 (cos phi, sin phi)
    wrist_v = v - lengths[2] * np.sin(local_phi)
    theta1, theta2 = _two_link(wrist_u, wrist_v, lengths[0], lengths[1], elbow, "wrist (end of link 2)")
    theta3 = local_phi - theta1 - theta2  # a_3 = theta_1 + theta_2 + theta_3
    return wrap_angle(np.stack([theta1, theta2, theta3], axis=-1))
