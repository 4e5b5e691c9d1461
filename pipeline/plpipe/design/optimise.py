"""Minimising the evaluation function of the PL design with SLSQP (Section III-B), after a feasibility test."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from plpipe.design.constraints import (
    EQUALITY_TOLERANCE,
    design_bounds,
    equality_constraints,
    equality_jacobian,
    inequalities,
    within_bounds,
)
from plpipe.design.objective import evaluation_function, evaluation_gradient
from plpipe.design.points import DesignPoint, comparison_vector, initial_vector, score
from plpipe.design.problem import DesignProblem
from plpipe.design.setup import DesignContext, prepare
from plpipe.errors import NumericalError
from scipy.optimize import minimize

SLSQP_MAX_ITERATIONS = 1000  # [1]; the paper's problem converges in 20-120, an active alpha bound may take 600
FEASIBILITY_MAX_ITERATIONS = 200  # [1] of the per-PL least-squares feasibility test (converges in < 50)
FEASIBILITY_FTOL = 1e-20  # [m^2] its tolerance on half the squared residuals: residuals below 1e-9 m
SLSQP_FTOL = 1e-12  # [1] SLSQP stopping tolerance on the scaled objective


@dataclass(frozen=True)
class DesignResult:
    """Outcome of :func:`optimise_design`.

    Attributes
    ----------
    initial : DesignPoint
        The initial design (Eq. 21-23), scored as it is.
    optimum : DesignPoint
        The optimised design.
    comparison : DesignPoint or None
        The comparison design (Table I), alpha optimised for it alone.
    start : str
        Which start led to the optimum (``"initial"`` or ``"comparison"``).
    iterations : int
        SLSQP iterations of that start.
    message : str
        SLSQP's exit message of that start.
    """

    initial: DesignPoint
    optimum: DesignPoint
    comparison: DesignPoint | None
    start: str
    iterations: int
    message: str


def _scaled_objective(z: np.ndarray, context: DesignContext, scale: float) -> float:
    """``scale * I``: SLSQP converges cleanly on an objective of order 1."""
    return scale * evaluation_function(z, context)


def _scaled_gradient(z: np.ndarray, context: DesignContext, scale: float) -> np.ndarray:
    """``scale * dI/dz``."""
    return scale * evaluation_gradient(z, context)


def _run_slsqp(z0: np.ndarray, context: DesignContext):
    """One SLSQP run with analytic gradients from z0.

    The objective is divided by ``max(1, |I(z0)|)`` (equality residuals are
    in metres, of order 1 at worst; without this SLSQP stalls on a line
    search with residuals near 1e-7).
    """
    scale = 1.0 / max(1.0, abs(evaluation_function(z0, context)))
    constraints = [{"type": "eq", "fun": equality_constraints, "jac": equality_jacobian, "args": (context,)}, *inequalities(context)]
    return minimize(
        _scaled_objective,
        z0,
        args=(context, scale),
        jac=_scaled_gradient,
        method="SLSQP",
        bounds=design_bounds(context),
        constraints=constraints,
        options={"maxiter": SLSQP_MAX_ITERATIONS, "ftol": SLSQP_FTOL},
    )


def _feasible(z: np.ndarray, context: DesignContext) -> bool:
    """Whether z meets the equality constraints, the bounds and the floor within the tolerances."""
    return bool(np.max(np.abs(equality_constraints(z, context))) <= EQUALITY_TOLERANCE and within_bounds(z, context))


def _residual_objective(z: np.ndarray, context: DesignContext) -> float:
    """Half the squared equality residuals [m^2]."""
    residual = equality_constraints(z, context)
    return 0.5 * float(residual @ residual)


def _residual_gradient(z: np.ndarray, context: DesignContext) -> np.ndarray:
    """Gradient of :func:`_residual_objective`: ``c^T dc/dz`` [m]."""
    return equality_constraints(z, context) @ equality_jacobian(z, context)


def _least_residual(context: DesignContext, floor: bool) -> float:
    """Smallest largest-equality-residual SLSQP finds within the bounds (and the floor) [m].

    Least squares of the equality residuals, from the initial design and
    from the comparison design when there is one. The tool angle offset
    bounds always hold.
    """
    constraints = inequalities(context, floor)
    starts = [initial_vector(context)] + ([] if context.problem.comparison is None else [comparison_vector(context)])
    best = np.inf
    for z0 in starts:
        run = minimize(
            _residual_objective, z0, args=(context,), jac=_residual_gradient, method="SLSQP", bounds=design_bounds(context),
            constraints=constraints, options={"maxiter": FEASIBILITY_MAX_ITERATIONS, "ftol": FEASIBILITY_FTOL},
        )
        if within_bounds(run.x, context, floor):
            best = min(best, float(np.max(np.abs(equality_constraints(run.x, context)))))
    return best


def check_feasible(context: DesignContext) -> None:
    """Raise NumericalError naming what excludes every design: a PL's bounds, or the singular-value floor.

    The constraints and bounds are separate for every PL, so each PL's
    feasibility is tested alone (least squares of its equality residuals
    within its bounds), with and then without the floor.

    Raises
    ------
    NumericalError
        Naming ``bounds.singular_value_floor_m`` when only the floor excludes
        a PL's designs, else ``pl[i]``.
    """
    problem = context.problem
    for index, spec in enumerate(problem.pls):
        comparison = None if problem.comparison is None else (problem.comparison[index],)
        alone = prepare(dataclasses.replace(problem, pls=(spec,), comparison=comparison))
        if _least_residual(alone, floor=True) <= EQUALITY_TOLERANCE:
            continue
        if _least_residual(alone, floor=False) <= EQUALITY_TOLERANCE:
            raise NumericalError(
                f"no design of PL '{spec.name}' within its bounds keeps sigma_min(J) >= {problem.singular_value_floor_m} m/rad",
                where="bounds.singular_value_floor_m",
            )
        raise NumericalError(
            f"no design of PL '{spec.name}' within its bounds reaches the pose with its links summing to L; "
            "widen its link_range_m, base region, tool_angle_offset_range_rad or length_sum_m, or lower bounds.joint_margin_rad",
            where=f"pl[{index}]",
        )


def optimise_design(problem: DesignProblem) -> DesignResult:
    """Minimise Eq. 13 under the constraints and bounds with SLSQP (Section III-B).

    SLSQP starts from the initial design (Eq. 21-23) and, when the problem
    has a comparison design within the bounds, also from it; the better
    feasible optimum is kept, so the result is never worse than the
    comparison under the same function and bounds.

    Parameters
    ----------
    problem : DesignProblem

    Returns
    -------
    DesignResult

    Raises
    ------
    ConfigError, NumericalError, OutOfReachError
        Inconsistent or infeasible set-up (see :func:`prepare` and
        :func:`check_feasible`), an initial posture out of reach, or no start
        reaching a feasible design.
    """
    context = prepare(problem)
    starts = {"initial": initial_vector(context)}  # before the per-PL feasibility test: a posture error names the right PL
    comparison = None
    if problem.comparison is not None:
        z_comparison = comparison_vector(context)
        comparison = score(z_comparison, context)
        if within_bounds(z_comparison, context):
            starts["comparison"] = z_comparison
    check_feasible(context)
    runs = {name: _run_slsqp(z0, context) for name, z0 in starts.items()}
    feasible = {name: run for name, run in runs.items() if _feasible(run.x, context)}
    if not feasible:
        raise NumericalError("SLSQP found no feasible design although every PL has one alone; try another initial guess", where="pl")
    start = min(feasible, key=lambda name: evaluation_function(feasible[name].x, context))
    best = feasible[start]
    return DesignResult(
        initial=score(starts["initial"], context),
        optimum=score(best.x, context),
        comparison=comparison,
        start=start,
        iterations=int(best.nit),
        message=str(best.message),
    )
