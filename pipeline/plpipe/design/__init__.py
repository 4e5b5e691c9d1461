"""Optimal design of passive link systems (paper Section III, Eq. 13-24): the public API.

Design variables (Eq. 18-19). For every PL i: its link lengths ``l^i``
(k,), its base ``x_0^i`` (2,) and its joint angles ``theta^i_s`` (k,) at
every design pose s; plus the scale ``alpha`` shared by all PLs. The PL's
base frame angle is 0, so its last-link angle ``phi^i = sum_j theta^i_j``
is a function of the joint angles, not a separate variable. Design pose 0
is the weaving centre; with :attr:`DesignScope.WEAVE` the poses of the
weave (Eq. 29) follow it.

The evaluation function (Eq. 13-17) is minimised under equality
constraints (end-effector on the reference at every pose, ``sum_j l^i_j =
L^i``, rigid tool across the poses), inequalities (``sigma_min(J_i) >=
floor``, tool angle offset ``phi^i - phi`` within its range) and bounds
(alpha, link lengths, base region, joint-angle margins). Without them the
objective is unbounded below (near-singular PLs make ``M`` arbitrarily
large).

The modules, in dependency order:

- :mod:`plpipe.design.problem`: settings, bounds, vector layout;
- :mod:`plpipe.design.jacobian`: Jacobians and the chain rule through them;
- :mod:`plpipe.design.setup`: checks of the set-up, :func:`prepare`;
- :mod:`plpipe.design.objective`: Eq. 12-17 and the gradient;
- :mod:`plpipe.design.constraints`: constraints, bounds and their Jacobians;
- :mod:`plpipe.design.points`: start vectors and scored designs;
- :mod:`plpipe.design.optimise`: feasibility test and SLSQP;
- :mod:`plpipe.design.weave`: resolution across the weave.
"""

from __future__ import annotations

from plpipe.design.constraints import (
    EQUALITY_TOLERANCE,
    INEQUALITY_TOLERANCE_M,
    design_bounds,
    equality_constraints,
    equality_jacobian,
    inequalities,
    joint_bounds,
    singularity_margin_jacobian,
    singularity_margins,
    smallest_singular_values,
    tool_angle_margin_jacobian,
    tool_angle_margins,
    tool_angle_offsets,
    within_bounds,
)
from plpipe.design.jacobian import jacobian_gram, jacobian_pullback, joints_pullback
from plpipe.design.objective import (
    EvaluationTerms,
    evaluation_function,
    evaluation_gradient,
    evaluation_terms,
    fused_information,
    optimal_alpha,
)
from plpipe.design.optimise import DesignResult, check_feasible, optimise_design
from plpipe.design.points import DesignPoint, PlDesign, comparison_vector, initial_vector, postures, score
from plpipe.design.problem import DesignProblem, DesignScope, PlGeometry, PlSpec, Pose, VectorLayout, Weave, Weights, design_offsets
from plpipe.design.setup import DesignContext, prepare
from plpipe.design.weave import WeaveResolution, weave_resolution

__all__ = [
    "EQUALITY_TOLERANCE",
    "INEQUALITY_TOLERANCE_M",
    "DesignContext",
    "DesignPoint",
    "DesignProblem",
    "DesignResult",
    "DesignScope",
    "EvaluationTerms",
    "PlDesign",
    "PlGeometry",
    "PlSpec",
    "Pose",
    "VectorLayout",
    "Weave",
    "WeaveResolution",
    "Weights",
    "check_feasible",
    "comparison_vector",
    "design_bounds",
    "design_offsets",
    "equality_constraints",
    "equality_jacobian",
    "evaluation_function",
    "evaluation_gradient",
    "evaluation_terms",
    "fused_information",
    "inequalities",
    "initial_vector",
    "jacobian_gram",
    "jacobian_pullback",
    "joint_bounds",
    "joints_pullback",
    "optimal_alpha",
    "optimise_design",
    "postures",
    "prepare",
    "score",
    "singularity_margin_jacobian",
    "singularity_margins",
    "smallest_singular_values",
    "tool_angle_margin_jacobian",
    "tool_angle_margins",
    "tool_angle_offsets",
    "weave_resolution",
    "within_bounds",
]
