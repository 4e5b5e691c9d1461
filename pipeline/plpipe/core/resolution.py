"""Resolution ellipses and the analysis of paper Section III-C.

At one pose of the reference end-effector, every chain's joint angles follow
from inverse kinematics, its resolution covariance from Eq. 3-5, and the
fused covariance from Eq. 12. The resolution along x and y is the projection
of the ellipse ``dx^T Sigma^-1 dx = 1`` on each axis (Fig. 6): ``sqrt(Sigma_xx)``
and ``sqrt(Sigma_yy)``. The ratios fused / reference are Eq. 27-28.

``Sigma = J R R^T J^T`` with ``R = diag(r_1 ... r_k)`` (Eq. 3) carries the
squares of the encoder resolutions; the paper prints Eq. 25's factor as r
where its Table II needs r^2 (docs/paper-notes.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from plpipe.core.fusion import fuse_mle
from plpipe.core.ik import inverse_kinematics
from plpipe.core.kinematics import Chain, position_jacobian, resolution_covariance
from plpipe.errors import ConfigError, PlpipeError

MM_PER_M = 1e3  # [mm/m]


def ellipse_axes(sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Semi-axes and orientation of the resolution ellipse (Eq. 5, Fig. 3).

    The ellipse ``dx^T Sigma^-1 dx = 1`` has semi-axes ``sqrt(lambda)`` along
    the eigenvectors of Sigma.

    Parameters
    ----------
    sxx, sxy, syy : ndarray, same shape
        Entries of the symmetric 2x2 Sigma [m^2].

    Returns
    -------
    major, minor : ndarray
        Semi-major and semi-minor axis [m]; a negative rounding residue of
        the small eigenvalue is clipped to 0.
    angle : ndarray
        Angle of the major axis from the x-axis [rad], in (-pi/2, pi/2].
    """
    sxx, sxy, syy = (np.asarray(value, dtype=float) for value in (sxx, sxy, syy))
    mean = 0.5 * (sxx + syy)  # (lambda_1 + lambda_2) / 2
    radius = np.hypot(0.5 * (sxx - syy), sxy)  # (lambda_1 - lambda_2) / 2
    major = np.sqrt(mean + radius)
    minor = np.sqrt(np.maximum(mean - radius, 0.0))
    angle = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # tan 2a = 2 sxy / (sxx - syy)
    return major, minor, angle


def chain_joint_angles(chain: Chain, x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Joint angles of a chain whose tool sits at the reference pose.

    The chain's last-link angle is ``phi + chain.tool_angle_offset_rad``; the
    branch is ``chain.elbow``.

    Parameters
    ----------
    chain : Chain
        Geometry of the chain.
    x, y : ndarray, shape (n,) or scalar
        End-effector position [m].
    phi : ndarray, shape (n,) or scalar
        Posture angle of the reference end-effector [rad].

    Returns
    -------
    ndarray, shape (n, k)
        Joint angles [rad] in (-pi, pi].

    Raises
    ------
    ConfigError, InputError, OutOfReachError
        As :func:`plpipe.core.ik.inverse_kinematics`, the message prefixed
        with the chain's name.
    """
    try:
        return inverse_kinematics(
            x, y, np.asarray(phi, dtype=float) + chain.tool_angle_offset_rad,
            chain.links_m, chain.base_m, chain.base_angle_rad, chain.elbow,
        )
    except PlpipeError as error:  # say which chain, keep the class and the sample
        raise type(error)(f"chain '{chain.name}': {error.message}", error.file, error.where) from error


def chain_covariance(chain: Chain, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resolution covariance of a chain at its joint angles (Eq. 3-5).

    Parameters
    ----------
    chain : Chain
        Geometry and encoder resolution of the chain.
    theta : ndarray, shape (n, k)
        Joint angles [rad].

    Returns
    -------
    sxx, sxy, syy : ndarray, shape (n,)
        Entries of ``Sigma = J R R^T J^T``, ``R = diag(r_1 ... r_k)`` [m^2].
    """
    jacobian = position_jacobian(theta, chain.links_m, chain.base_angle_rad)
    return resolution_covariance(jacobian, chain.resolution_rad)


@dataclass(frozen=True)
class Covariance2:
    """A symmetric 2x2 covariance and its axis resolutions (Fig. 6).

    Attributes
    ----------
    sxx, sxy, syy : float
        Entries [m^2].
    """

    sxx: float
    sxy: float
    syy: float

    @property
    def resolution_x_m(self) -> float:
        """Projection of the ellipse on the x-axis, ``sqrt(sxx)`` [m]."""
        return float(np.sqrt(self.sxx))

    @property
    def resolution_y_m(self) -> float:
        """Projection of the ellipse on the y-axis, ``sqrt(syy)`` [m]."""
        return float(np.sqrt(self.syy))

    def to_dict(self) -> dict:
        """``{"sigma_m2": [[sxx, sxy], [sxy, syy]], "resolution_m": {"x", "y"}}``."""
        return {
            "sigma_m2": [[self.sxx, self.sxy], [self.sxy, self.syy]],
            "resolution_m": {"x": self.resolution_x_m, "y": self.resolution_y_m},
        }


@dataclass(frozen=True)
class SystemResolution:
    """One chain at the analysed pose.

    Attributes
    ----------
    name : str
        Chain name.
    theta_rad : tuple of float, length k
        Joint angles from inverse kinematics [rad].
    covariance : Covariance2
        Resolution covariance Sigma_i [m^2].
    """

    name: str
    theta_rad: tuple[float, ...]
    covariance: Covariance2


@dataclass(frozen=True)
class ResolutionAnalysis:
    """Section III-C at one pose: every chain, the fusion and Eq. 27-28.

    Attributes
    ----------
    x_m, y_m : float
        Reference end-effector position [m].
    phi_rad : float
        Reference posture angle [rad].
    systems : tuple of SystemResolution
        Every chain, the reference (chains[0]) first.
    mle : Covariance2
        Fused covariance Sigma (Eq. 12) [m^2].
    """

    x_m: float
    y_m: float
    phi_rad: float
    systems: tuple[SystemResolution, ...]
    mle: Covariance2

    @property
    def ratio_x(self) -> float:
        """Fused over reference x resolution, R_x (Eq. 27) [1]."""
        return self.mle.resolution_x_m / self.systems[0].covariance.resolution_x_m

    @property
    def ratio_y(self) -> float:
        """Fused over reference y resolution, R_y (Eq. 28) [1]."""
        return self.mle.resolution_y_m / self.systems[0].covariance.resolution_y_m

    def to_dict(self) -> dict:
        """The JSON structure of ``plpipe resolution --json`` (plain floats and lists)."""
        return {
            "pose": {"x_m": self.x_m, "y_m": self.y_m, "phi_rad": self.phi_rad},
            "systems": {
                system.name: {"theta_rad": list(system.theta_rad), **system.covariance.to_dict()}
                for system in self.systems
            },
            "mle": self.mle.to_dict(),
            "ratio": {"x": self.ratio_x, "y": self.ratio_y},
        }


def _check_chains(chains: Sequence[Chain]) -> None:
    """Raise ConfigError for no chains, repeated names, or resolutions that are not one positive r_j per joint."""
    if len(chains) == 0:
        raise ConfigError("the resolution analysis needs at least one chain")
    names = [chain.name for chain in chains]
    if len(set(names)) != len(names):
        raise ConfigError(f"chain names must be unique, got {names}")
    for chain in chains:
        try:
            resolutions = chain.joint_resolutions_rad
        except ConfigError as error:
            raise ConfigError(error.message, where=f"{chain.name}.resolution_rad") from error
        if not np.all(resolutions > 0.0):
            raise ConfigError(
                f"encoder resolution must be positive, got {resolutions.tolist()}", where=f"{chain.name}.resolution_rad"
            )


def resolution_at_pose(chains: Sequence[Chain], x: float, y: float, phi: float) -> ResolutionAnalysis:
    """Resolution of every chain and of their MLE fusion at one pose (Section III-C).

    Parameters
    ----------
    chains : sequence of Chain
        The link systems; ``chains[0]`` is the reference for the ratios.
    x, y : float
        Reference end-effector position [m].
    phi : float
        Reference posture angle [rad].

    Returns
    -------
    ResolutionAnalysis

    Raises
    ------
    ConfigError
        No chains, repeated names or a non-positive encoder resolution.
    OutOfReachError
        The pose is out of some chain's reach.
    NumericalError
        Some chain sits at a singular posture there.
    """
    _check_chains(chains)
    thetas = [chain_joint_angles(chain, x, y, phi) for chain in chains]  # each (1, k)
    sxx, sxy, syy = zip(*(chain_covariance(chain, theta) for chain, theta in zip(chains, thetas)))  # N arrays (1,)
    systems = tuple(
        SystemResolution(chain.name, tuple(theta[0].tolist()), Covariance2(float(a[0]), float(b[0]), float(c[0])))
        for chain, theta, a, b, c in zip(chains, thetas, sxx, sxy, syy)
    )
    positions = np.ones((len(chains), 1))  # every chain's tool is at the pose
    fused = fuse_mle(
        float(x) * positions, float(y) * positions, sxx, sxy, syy,
        [chain.weight for chain in chains], [chain.name for chain in chains],
    )
    mle = Covariance2(float(fused.sxx[0]), float(fused.sxy[0]), float(fused.syy[0]))
    return ResolutionAnalysis(float(x), float(y), float(phi), systems, mle)


def format_resolution_table(analysis: ResolutionAnalysis) -> str:
    """Human-readable Table II: x/y resolution of every chain, the fusion and the ratio.

    Parameters
    ----------
    analysis : ResolutionAnalysis

    Returns
    -------
    str
        Lines of text, resolutions in [mm] to 3 significant digits
        (``6.01e-03``), ratios fused / reference to 3 digits.
    """
    reference = analysis.systems[0].name
    headers = ["resolution [mm]"] + [s.name for s in analysis.systems] + ["MLE fusion", f"ratio (MLE/{reference})"]
    covariances = [s.covariance for s in analysis.systems] + [analysis.mle]
    rows = [
        ["x direction"] + [f"{c.resolution_x_m * MM_PER_M:.2e}" for c in covariances] + [f"{analysis.ratio_x:.3f}"],
        ["y direction"] + [f"{c.resolution_y_m * MM_PER_M:.2e}" for c in covariances] + [f"{analysis.ratio_y:.3f}"],
    ]
    widths = [max(len(line[col]) for line in [headers] + rows) for col in range(len(headers))]
    pose = f"pose: x = {analysis.x_m:.4f} m, y = {analysis.y_m:.4f} m, phi = {analysis.phi_rad:.4f} rad"
    lines = ["  ".join(cell.ljust(width) for cell, width in zip(line, widths)).rstrip() for line in [headers] + rows]
    return "\n".join([pose] + lines)
