"""Resolution of a design across the weaving range of Eq. 29."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from plpipe.core.fusion import fuse_mle
from plpipe.core.kinematics import Chain, position_jacobian
from plpipe.core.resolution import chain_covariance, chain_joint_angles
from plpipe.design.jacobian import jacobian_gram
from plpipe.design.problem import DesignScope, Pose, Weave
from plpipe.design.setup import reworded_error
from plpipe.errors import PlpipeError


@dataclass(frozen=True)
class WeaveResolution:
    """Resolution of the manipulator and of the fusion across the weave (Eq. 29).

    Attributes
    ----------
    x_m : ndarray, shape (n,)
        Reference x across the weaving range [m].
    manipulator, mle : ndarray, shape (n, 2)
        x and y resolution ``sqrt(Sigma_aa)`` (Fig. 6) [m].
    pl_names : tuple of str, length m
        Names of the PLs, in the order of ``singular_values_m``.
    singular_values_m : ndarray, shape (m, n)
        Smallest singular value of every PL's J [m/rad].
    """

    x_m: np.ndarray
    manipulator: np.ndarray
    mle: np.ndarray
    pl_names: tuple[str, ...]
    singular_values_m: np.ndarray

    @property
    def ratio(self) -> np.ndarray:
        """``R_x, R_y`` (Eq. 27-28) at every pose, shape (n, 2) [1]."""
        return self.mle / self.manipulator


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
        A chain cannot follow the weave (key ``weave.amplitude_m``; with
        :attr:`DesignScope.CENTRE` the message suggests optimising over the weave).
    """
    x = pose.x_m + weave.amplitude_m * np.linspace(-1.0, 1.0, weave.report_points)
    y, phi = np.full_like(x, pose.y_m), np.full_like(x, pose.phi_rad)
    try:
        angles = [chain_joint_angles(chain, x, y, phi) for chain in chains]  # a few chains
    except PlpipeError as error:
        hint = " (it was optimised at the centre only; set weave.optimise = true)" if weave.scope is DesignScope.CENTRE else ""
        raise reworded_error(error, "weave.amplitude_m", f"the design cannot follow the weave{hint}") from error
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
        pl_names=tuple(chain.name for chain in chains[1:]),
        singular_values_m=np.sqrt(np.linalg.eigvalsh(gram)[..., 0]),
    )
