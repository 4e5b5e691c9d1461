"""Scored designs: the initial and comparison design vectors, and a vector as geometry plus objective and residuals."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from plpipe.core.ik import inverse_kinematics, wrap_angle
from plpipe.core.kinematics import Chain
from plpipe.design.constraints import equality_constraints, smallest_singular_values
from plpipe.design.objective import EvaluationTerms, evaluation_terms, optimal_alpha
from plpipe.design.problem import PlGeometry
from plpipe.design.setup import DesignContext, reworded_error
from plpipe.errors import PlpipeError

ELBOW_JOINT = 1  # index of theta_2, whose sign is the elbow branch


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

    def tool_angle_offset_rad(self, reference_phi_rad: float) -> float:
        """``phi^i - phi`` in (-pi, pi]: the last link's angle to the tool [rad]."""
        return float(wrap_angle(self.phi_rad - reference_phi_rad))

    def chain(self, resolution_rad: float | tuple[float, ...], reference_phi_rad: float) -> Chain:
        """The PL as a :class:`Chain` (weight 1, Eq. 7-8) whose tool follows the reference pose."""
        offset = self.tool_angle_offset_rad(reference_phi_rad)
        return Chain(self.name, self.links_m, self.base_m, 0.0, resolution_rad, 1.0, offset, self.elbow)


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
            raise reworded_error(error, f"pl[{index}].{key}", f"PL '{context.problem.pls[index].name}' cannot hold that posture") from error
    return np.unwrap(np.stack(angles), axis=1)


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
