"""Optimal PL design (plpipe.design): Eq. 13-19, gradients, constraints, bounds, infeasible set-ups."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe import design
from plpipe.core.ik import inverse_kinematics
from plpipe.core.kinematics import forward_kinematics, joint_positions, position_jacobian
from plpipe.core.resolution import resolution_at_pose
from plpipe.design import (
    DesignScope,
    PlGeometry,
    Pose,
    VectorLayout,
    comparison_vector,
    design_bounds,
    equality_constraints,
    equality_jacobian,
    evaluation_function,
    evaluation_gradient,
    evaluation_terms,
    initial_vector,
    jacobian_pullback,
    joints_pullback,
    optimal_alpha,
    optimise_design,
    prepare,
    singularity_margin_jacobian,
    singularity_margins,
    tool_angle_margin_jacobian,
    tool_angle_margins,
    tool_angle_offsets,
    weave_resolution,
)
from plpipe.design.config import load_design_config
from plpipe.design.setup import reference_resolution
from plpipe.errors import ConfigError, NumericalError, OutOfReachError
from scipy.optimize import minimize_scalar

FD_STEP = 1e-6  # [m], [rad] or [1]: central-difference step
FD_RTOL = 1e-6  # [1] analytic vs central-difference gradient, relative to the largest entry
EQUALITY_TOL = 1e-6  # [m] end-effector and length-sum constraints (the requirement)
BOUND_TOL = 1e-9  # [m], [rad] slack of a bound
FLOOR_TOL = 1e-6  # [m/rad] slack of the singular-value floor
MM = 1e3  # [mm/m]
TABLE_I_PLS = (  # links [m], base [m], phi [rad]
    ((0.246, 0.681, 0.223), (0.008, -0.025), -1.751),
    ((0.538, 0.364, 0.248), (0.032, 0.0), -1.563),
)
TABLE_I_OFFSETS = (-0.180, 0.008)  # [rad] phi^i - phi of Table I's PLs
OFFSET_TOL = 1e-6  # [rad] slack of the tool angle offset bounds


def with_scope(problem, scope, points_per_side=1):
    return dataclasses.replace(problem, weave=dataclasses.replace(problem.weave, scope=scope, points_per_side=points_per_side))


def default_problem(**changes):
    """The built-in problem (``plpipe design`` without a config) with some fields replaced."""
    return dataclasses.replace(load_design_config(None).problem, **changes)


def paper_problem(**changes):
    """The paper's own set-up: the built-in problem optimised at the weaving centre only."""
    return with_scope(default_problem(**changes), DesignScope.CENTRE)


PER_JOINT_RESOLUTIONS_RAD = (  # unequal encoders on every joint (Eq. 3: R = diag(r_1 ... r_k)) [rad]
    (1.6e-5, 2.4e-5, 9.0e-6),
    (5.2e-6, 1.1e-5, 3.0e-6),
    (8.0e-6, 4.0e-6, 1.5e-5),
)


def per_joint_problem():
    """The paper's problem with a different encoder on every joint of every chain."""
    problem = paper_problem()
    manipulator = dataclasses.replace(problem.manipulator, resolution_rad=PER_JOINT_RESOLUTIONS_RAD[0])
    pls = tuple(dataclasses.replace(spec, resolution_rad=r) for spec, r in zip(problem.pls, PER_JOINT_RESOLUTIONS_RAD[1:]))
    return dataclasses.replace(problem, manipulator=manipulator, pls=pls)


PROBLEMS = {"equal encoders": paper_problem, "per-joint encoders": per_joint_problem}


def with_offset_range(problem, offset_range):
    return dataclasses.replace(problem, pls=tuple(dataclasses.replace(spec, tool_angle_offset_range_rad=offset_range) for spec in problem.pls))


@pytest.fixture(scope="module")
def paper_result():
    return optimise_design(paper_problem())


@pytest.fixture(scope="module")
def weave_result():
    return optimise_design(default_problem())


def central_differences(function, z):
    """d function / dz by central differences, shape (outputs, size) or (size,)."""
    columns = [(np.asarray(function(z + FD_STEP * e)) - np.asarray(function(z - FD_STEP * e))) / (2 * FD_STEP) for e in np.eye(z.size)]
    return np.stack(columns, axis=-1)


def independent_terms(z, context):
    """I1, I2 and I3/I4 rebuilt with numpy inverses, one pose and one PL at a time."""
    problem, layout = context.problem, context.layout
    alpha, links, base, theta = layout.split(z)
    manipulator = problem.manipulator
    sigma_r_inv = np.linalg.inv(np.array(problem.reference_covariance))
    k = len(manipulator.links_m)
    r0_squared = np.mean(np.broadcast_to(np.square(manipulator.resolution_rad), (k,)))  # the factored-out r_0^2
    i1 = []
    for s in range(layout.poses):
        theta0 = inverse_kinematics(context.x[s], context.y[s], problem.pose.phi_rad, manipulator.links_m, manipulator.base_m, manipulator.base_angle_rad, manipulator.elbow)
        j0 = position_jacobian(theta0, manipulator.links_m, manipulator.base_angle_rad)[0]
        r_squared = np.diag(np.broadcast_to(np.square(manipulator.resolution_rad), (k,)))  # R R^T of Eq. 3
        information = manipulator.weight * np.linalg.inv(j0 @ r_squared @ j0.T / r0_squared)  # r_0^2 n Sigma_0^-1
        for i, spec in enumerate(problem.pls):
            j = position_jacobian(theta[i, s:s + 1], links[i])[0]
            r_squared = np.diag(np.broadcast_to(np.square(spec.resolution_rad), (k,)))
            information += np.linalg.inv(j @ r_squared @ j.T / r0_squared)  # r_0^2 Sigma_i^-1
        i1.append(np.linalg.norm(alpha**2 * sigma_r_inv - information, "fro") ** 2)
    theta0 = inverse_kinematics(context.x[0], context.y[0], problem.pose.phi_rad, manipulator.links_m, manipulator.base_m, manipulator.base_angle_rad, manipulator.elbow)
    q = joint_positions(theta0, manipulator.links_m, manipulator.base_m, manipulator.base_angle_rad)[0]
    shape = []
    for i in range(layout.pls):
        p = joint_positions(theta[i, :1], links[i], base[i])[0]
        shape.append(sum(w * np.hypot(*(p[j] - q[j])) for j, w in enumerate(problem.weights.joints)))
    return np.mean(i1), -problem.weights.alpha * alpha**2, shape


# --- the paper's set-up ------------------------------------------------------------------------


def test_default_problem_is_the_paper_setup_over_the_weave():
    problem = default_problem()
    assert problem.weave.scope is DesignScope.WEAVE and problem.weave.points_per_side == 1 and problem.weave.amplitude_m == 0.020
    assert all(spec.tool_angle_offset_range_rad == (-0.5, 0.5) for spec in problem.pls)
    assert problem.manipulator.links_m == (0.335, 0.4395, 0.25) and problem.manipulator.weight == 0.5
    assert np.rad2deg(problem.manipulator.resolution_rad) == pytest.approx(9.0e-4, rel=1e-12)
    assert (problem.pose.x_m, problem.pose.y_m, problem.pose.phi_rad) == (0.444, 0.050, -1.571)
    assert problem.weights.joints == (9.0, 0.55, 4.0) and problem.weights.alpha == 40.0
    assert problem.alpha_initial == 3.0 and problem.reference_covariance == ((1.0, 0.0), (0.0, 1.0))
    assert [spec.initial.base_m for spec in problem.pls] == [(0.0, -0.02), (0.0, 0.02)]
    assert all(spec.initial.links_m == (0.5, 0.45, 0.3) and spec.length_sum_m == 1.15 for spec in problem.pls)
    assert [(g.links_m, g.base_m, g.phi_rad) for g in problem.comparison] == list(TABLE_I_PLS)


def test_table_i_design_lies_within_the_default_bounds():
    context = prepare(paper_problem())
    z = comparison_vector(context)
    low, high = np.array(design_bounds(context), dtype=float).T
    assert np.all(np.isnan(low) | (z >= low)) and np.all(np.isnan(high) | (z <= high))
    assert np.all(singularity_margins(z, context) > 0.0)
    assert np.all(tool_angle_margins(z, context) > 0.0)
    np.testing.assert_allclose(tool_angle_offsets(z, context), TABLE_I_OFFSETS, atol=1e-12)  # Table I's phi minus -1.571
    np.testing.assert_allclose(equality_constraints(z, context)[[0, 1, 2]], 0.0, atol=1e-12)  # Table I already meets them


def test_table_i_fused_information_gives_the_known_resolution():
    # r_0^2 M^-1 is the fused Sigma of Eq. 12: Table I gives x 3.22e-3 mm and y 5.66e-3 mm (Table II)
    context = prepare(paper_problem())
    sigma = reference_resolution(context.problem.manipulator) ** 2 * np.linalg.inv(design.fused_information(comparison_vector(context), context)[0])
    assert np.sqrt(sigma[0, 0]) * MM == pytest.approx(3.223e-3, abs=1e-6)
    assert np.sqrt(sigma[1, 1]) * MM == pytest.approx(5.656e-3, abs=1e-6)


def test_table_i_optimal_alpha_by_closed_form_and_by_search():
    context = prepare(paper_problem())
    z = comparison_vector(context)
    m = design.fused_information(z, context)[0]
    # Sigma_r = I: alpha^2 = (trace M + w_alpha / 2) / 2
    assert z[0] ** 2 == pytest.approx((np.trace(m) + 20.0) / 2.0, rel=1e-12)
    assert z[0] == pytest.approx(5.160, abs=1e-3)

    def objective(alpha):
        trial = z.copy()
        trial[0] = alpha
        return evaluation_function(trial, context)

    search = minimize_scalar(objective, bounds=context.problem.alpha_range, method="bounded", options={"xatol": 1e-10})
    assert z[0] == pytest.approx(search.x, abs=1e-6)


@pytest.mark.parametrize("alpha_range, expected", [((1.0, 4.0), 4.0), ((6.0, 10.0), 6.0)])
def test_optimal_alpha_is_clipped_to_its_bounds(alpha_range, expected):
    problem = paper_problem(alpha_range=alpha_range, alpha_initial=alpha_range[0])
    context = prepare(problem)
    assert optimal_alpha(comparison_vector(context), context) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("problem", list(PROBLEMS))
@pytest.mark.parametrize("scope", list(DesignScope))
def test_evaluation_terms_match_an_independent_computation(scope, problem):
    context = prepare(with_scope(PROBLEMS[problem](), scope, points_per_side=2))
    rng = np.random.default_rng(0)
    for z in (initial_vector(context), comparison_vector(context) + rng.normal(0.0, 1e-2, context.layout.size)):
        terms = evaluation_terms(z, context)
        i1, i2, shape = independent_terms(z, context)
        assert terms.resolution == pytest.approx(i1, rel=1e-10)
        assert terms.scale == pytest.approx(i2, rel=1e-14)
        np.testing.assert_allclose(terms.shape, shape, rtol=1e-12)
        assert evaluation_function(z, context) == pytest.approx(i1 + i2 + sum(shape), rel=1e-10)


def test_initial_objective_value():
    # at Eq. 21-23: alpha = 3, so I2 = -40 * 9; the rest from the independent computation
    context = prepare(paper_problem())
    terms = evaluation_terms(initial_vector(context), context)
    assert terms.scale == -360.0
    assert terms.total == pytest.approx(-286.868, abs=1e-3)


# --- gradients against finite differences ---------------------------------------------------------


def design_points(scope, problem=paper_problem):
    """Initial, Table I and a perturbed design of the paper's problem (or another), with a given scope."""
    context = prepare(with_scope(problem(), scope, points_per_side=2))
    rng = np.random.default_rng(0)
    z = comparison_vector(context)
    return context, [initial_vector(context), z, z + rng.normal(0.0, 0.05, z.size)]


@pytest.mark.parametrize("problem", list(PROBLEMS))
@pytest.mark.parametrize("scope", list(DesignScope))
def test_objective_gradient_matches_central_differences(scope, problem):
    context, points = design_points(scope, PROBLEMS[problem])
    for z in points:
        analytic = evaluation_gradient(z, context)
        numeric = central_differences(lambda v: evaluation_function(v, context), z)
        np.testing.assert_allclose(analytic, numeric, rtol=0, atol=FD_RTOL * np.abs(numeric).max())


@pytest.mark.parametrize("scope", list(DesignScope))
@pytest.mark.parametrize(
    "function, jacobian",
    [(equality_constraints, equality_jacobian), (singularity_margins, singularity_margin_jacobian), (tool_angle_margins, tool_angle_margin_jacobian)],
)
def test_constraint_jacobians_match_central_differences(scope, function, jacobian):
    context, points = design_points(scope)
    for z in points:
        numeric = central_differences(lambda v: function(v, context), z)
        np.testing.assert_allclose(jacobian(z, context), numeric, rtol=0, atol=FD_RTOL * np.abs(numeric).max())


def test_pullbacks_match_central_differences():
    rng = np.random.default_rng(0)
    theta, links = rng.uniform(-np.pi, np.pi, (4, 3)), rng.uniform(0.1, 0.8, 3)
    weights = rng.normal(size=(4, 2, 3))  # f = sum <W, J>
    grad_theta, grad_links = jacobian_pullback(weights, theta, links)
    f_theta = lambda t: np.sum(weights * position_jacobian(t.reshape(4, 3), links))  # noqa: E731
    np.testing.assert_allclose(grad_theta.ravel(), central_differences(f_theta, theta.ravel()), atol=1e-8)
    f_links = lambda v: np.sum(weights * position_jacobian(theta, v))  # noqa: E731
    np.testing.assert_allclose(grad_links.sum(axis=0), central_differences(f_links, links), atol=1e-8)
    h = rng.normal(size=(4, 2))  # f = sum <h_j, x_j>
    g_theta, g_links, g_base = joints_pullback(h, theta[0], links)
    f = lambda t, v, b: np.sum(h * joint_positions(t[None], v, b)[0])  # noqa: E731
    np.testing.assert_allclose(g_theta, central_differences(lambda t: f(t, links, (0.1, 0.2)), theta[0]), atol=1e-8)
    np.testing.assert_allclose(g_links, central_differences(lambda v: f(theta[0], v, (0.1, 0.2)), links), atol=1e-8)
    np.testing.assert_allclose(g_base, h.sum(axis=0), rtol=1e-15)


# --- the optimum ---------------------------------------------------------------------------------


@pytest.mark.parametrize("result_name", ["paper_result", "weave_result"])
def test_optimum_meets_constraints_and_bounds(result_name, request):
    result = request.getfixturevalue(result_name)
    problem = default_problem() if result_name == "weave_result" else paper_problem()
    context = prepare(problem)
    _, links, base, theta = context.layout.split(result.optimum.vector)
    for i, spec in enumerate(problem.pls):
        x, y, phi = forward_kinematics(theta[i], links[i], tuple(base[i]))
        assert np.max(np.hypot(x - context.x, y - context.y)) <= EQUALITY_TOL
        assert abs(links[i].sum() - spec.length_sum_m) <= EQUALITY_TOL
        np.testing.assert_allclose(np.cos(phi - phi[0]), 1.0, atol=1e-12)  # rigid tool across the design poses
        offset = np.angle(np.exp(1j * (phi[0] - problem.pose.phi_rad)))  # last link's angle to the tool, in (-pi, pi]
        low, high = spec.tool_angle_offset_range_rad
        assert low - OFFSET_TOL <= offset <= high + OFFSET_TOL
        assert result.optimum.pls[i].tool_angle_offset_rad(problem.pose.phi_rad) == pytest.approx(offset, abs=1e-12)
        assert np.all((links[i] >= spec.link_range_m[0] - BOUND_TOL) & (links[i] <= spec.link_range_m[1] + BOUND_TOL))
        assert spec.base_x_range_m[0] - BOUND_TOL <= base[i, 0] <= spec.base_x_range_m[1] + BOUND_TOL
        assert spec.base_y_range_m[0] - BOUND_TOL <= base[i, 1] <= spec.base_y_range_m[1] + BOUND_TOL
        margin = problem.joint_margin_rad
        assert np.all((theta[i, :, 1] <= -margin + BOUND_TOL) & (theta[i, :, 1] >= -np.pi + margin - BOUND_TOL))  # elbow -1
        assert np.all(np.abs(theta[i, :, 2]) <= np.pi - margin + BOUND_TOL)
        singular = np.linalg.svd(position_jacobian(theta[i], links[i]), compute_uv=False)[:, -1]
        assert np.all(singular >= problem.singular_value_floor_m - FLOOR_TOL)
    low, high = problem.alpha_range
    assert low <= result.optimum.alpha <= high
    assert result.optimum.ee_error_m <= EQUALITY_TOL and result.optimum.length_sum_error_m <= EQUALITY_TOL


def test_optimum_from_the_paper_start_is_no_worse_than_table_i(paper_result):
    assert paper_result.start == "initial"  # the paper's start alone beats Table I
    assert paper_result.optimum.objective <= paper_result.comparison.objective
    assert paper_result.optimum.objective <= paper_result.initial.objective
    assert paper_result.comparison.objective == pytest.approx(-698.379, abs=1e-3)


def test_weave_optimum_is_no_worse_than_table_i(weave_result):
    assert weave_result.optimum.objective <= weave_result.comparison.objective


def test_optimum_is_stationary_along_alpha(paper_result):
    context = prepare(paper_problem())
    assert paper_result.optimum.alpha == pytest.approx(optimal_alpha(paper_result.optimum.vector, context), abs=1e-5)


def test_fused_resolution_beats_the_manipulator(paper_result):
    problem = paper_problem()
    pose = problem.pose
    chains = [problem.manipulator] + [pl.chain(spec.resolution_rad, pose.phi_rad) for pl, spec in zip(paper_result.optimum.pls, problem.pls)]
    analysis = resolution_at_pose(chains, pose.x_m, pose.y_m, pose.phi_rad)
    assert analysis.ratio_x < 1.0 and analysis.ratio_y < 1.0
    # the chains' own IK reproduces the optimised postures (tool offset and elbow are consistent)
    for system, pl in zip(analysis.systems[1:], paper_result.optimum.pls):
        np.testing.assert_allclose(np.cos(np.subtract(system.theta_rad, pl.theta_rad)), 1.0, atol=1e-12)


def test_weave_scope_keeps_the_floor_across_the_weave(weave_result):
    problem = with_scope(paper_problem(), DesignScope.WEAVE)
    chains = [problem.manipulator] + [pl.chain(spec.resolution_rad, problem.pose.phi_rad) for pl, spec in zip(weave_result.optimum.pls, problem.pls)]
    weave = weave_resolution(chains, problem.pose, problem.weave)
    assert weave.singular_values_m.min() >= problem.singular_value_floor_m - FLOOR_TOL
    assert np.all(weave.mle < weave.manipulator)


def test_weave_resolution_at_the_centre_equals_table_ii(weave_result):
    problem = default_problem()
    chains = [problem.manipulator] + [pl.chain(spec.resolution_rad, problem.pose.phi_rad) for pl, spec in zip(weave_result.optimum.pls, problem.pls)]
    weave = weave_resolution(chains, problem.pose, problem.weave)  # 41 poses: the middle one is the centre
    centre = resolution_at_pose(chains, problem.pose.x_m, problem.pose.y_m, problem.pose.phi_rad)
    middle = problem.weave.report_points // 2
    assert weave.x_m[[0, middle, -1]] == pytest.approx([0.424, 0.444, 0.464], abs=1e-12)
    assert weave.manipulator[middle] == pytest.approx([6.0060e-6, 9.7974e-6], abs=1e-10)  # Table II, manipulator column
    assert weave.mle[middle] == pytest.approx([centre.mle.resolution_x_m, centre.mle.resolution_y_m], rel=1e-12)
    np.testing.assert_allclose(weave.ratio[middle], [centre.ratio_x, centre.ratio_y], rtol=1e-12)
    assert weave.pl_names == ("pl1", "pl2")


def test_centre_design_cannot_follow_the_weave(paper_result):
    # optimised at the centre only, PL2 keeps theta_2 at its margin from folding there: 20 mm along x takes its wrist out of reach
    problem = paper_problem()
    chains = [problem.manipulator] + [pl.chain(spec.resolution_rad, problem.pose.phi_rad) for pl, spec in zip(paper_result.optimum.pls, problem.pls)]
    with pytest.raises(OutOfReachError, match="set weave.optimise = true") as error:
        weave_resolution(chains, problem.pose, problem.weave)
    assert error.value.where == "weave.amplitude_m"


def test_tool_angle_offset_bound_holds_the_centre_optimum(paper_result):
    # both PLs end at an offset bound; with the offset free ([-pi, pi]) the optimum turns a last link nearly opposite to the tool
    offsets = sorted(pl.tool_angle_offset_rad(-1.571) for pl in paper_result.optimum.pls)
    assert offsets == pytest.approx([-0.5, 0.5], abs=OFFSET_TOL)
    free = optimise_design(with_offset_range(paper_problem(), (-np.pi, np.pi))).optimum
    assert max(abs(pl.tool_angle_offset_rad(-1.571)) for pl in free.pls) > 3.0
    assert free.objective < paper_result.optimum.objective


@pytest.mark.parametrize("offset_range", [(-0.1, 0.1), (0.0, 0.3)])
def test_optimum_keeps_a_narrower_tool_angle_offset_range(offset_range):
    problem = with_offset_range(paper_problem(), offset_range)
    result = optimise_design(problem)
    context = prepare(problem)
    _, _, _, theta = context.layout.split(result.optimum.vector)
    offsets = np.angle(np.exp(1j * (theta[:, 0].sum(axis=-1) - problem.pose.phi_rad)))
    assert np.all((offsets >= offset_range[0] - OFFSET_TOL) & (offsets <= offset_range[1] + OFFSET_TOL))
    assert result.optimum.ee_error_m <= EQUALITY_TOL and result.optimum.length_sum_error_m <= EQUALITY_TOL
    assert result.optimum.objective <= result.initial.objective


@settings(max_examples=20, deadline=None)
@given(turns=st.integers(-3, 3), pl=st.integers(0, 1))
def test_tool_angle_margins_ignore_whole_turns_of_theta_1(turns, pl):
    context = prepare(paper_problem())
    z = comparison_vector(context)
    alpha, links, base, theta = context.layout.split(z)
    theta = theta.copy()
    theta[pl, 0, 0] += 2.0 * np.pi * turns
    turned = context.layout.join(alpha, links, base, theta)
    np.testing.assert_allclose(tool_angle_offsets(turned, context), TABLE_I_OFFSETS, atol=1e-9)
    # margins are offset - low and high - offset with the default [-0.5, 0.5]
    expected = np.ravel([[offset + 0.5, 0.5 - offset] for offset in TABLE_I_OFFSETS])
    np.testing.assert_allclose(tool_angle_margins(turned, context), expected, atol=1e-9)


def test_weave_postures_keep_one_tool_angle_when_theta_1_crosses_pi():
    # a base at (0.9, -0.098) m puts link 1 at theta_1 = pi at the centre: wrapped IK jumps by 2 pi across the weave
    base = (0.9, -0.098)
    raw = inverse_kinematics(0.444 + np.array([0.0, -0.02, 0.02]), 0.05, -1.571, (0.5, 0.45, 0.3), base, 0.0, -1)
    assert np.ptp(raw.sum(axis=-1)) == pytest.approx(2 * np.pi, abs=1e-9)
    spec = dataclasses.replace(paper_problem().pls[0], base_x_range_m=(0.85, 0.95), base_y_range_m=(-0.15, -0.05), initial=PlGeometry((0.5, 0.45, 0.3), base, -1.571))
    context = prepare(with_scope(paper_problem(pls=(spec,), comparison=None), DesignScope.WEAVE))
    residuals = equality_constraints(initial_vector(context), context)  # 3 poses: ee (6), length (1), tool (2)
    np.testing.assert_allclose(residuals[7:], 0.0, atol=1e-12)


# --- invariance and layout ------------------------------------------------------------------------


def rotate(point, angle):
    c, s = np.cos(angle), np.sin(angle)
    return (c * point[0] - s * point[1], s * point[0] + c * point[1])


@settings(max_examples=15, deadline=None)
@given(angle=st.floats(-np.pi, np.pi))
def test_objective_is_invariant_under_a_rotation_of_the_whole_setup(angle):
    # Sigma_r = I: rotating manipulator, pose and PLs about the origin rotates every M by R, leaving I1 and the distances unchanged
    problem = paper_problem()
    context = prepare(problem)
    z = comparison_vector(context)
    pose = Pose(*rotate((problem.pose.x_m, problem.pose.y_m), angle), problem.pose.phi_rad + angle)
    manipulator = dataclasses.replace(problem.manipulator, base_angle_rad=angle)
    comparison = tuple(dataclasses.replace(g, base_m=rotate(g.base_m, angle), phi_rad=g.phi_rad + angle) for g in problem.comparison)
    pls = tuple(dataclasses.replace(s, base_x_range_m=(-1.0, 1.0), base_y_range_m=(-1.0, 1.0), initial=dataclasses.replace(s.initial, base_m=(0.0, 0.0), phi_rad=s.initial.phi_rad + angle)) for s in problem.pls)
    rotated = prepare(dataclasses.replace(problem, pose=pose, manipulator=manipulator, comparison=comparison, pls=pls))
    assert evaluation_function(comparison_vector(rotated), rotated) == pytest.approx(evaluation_function(z, context), rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(pls=st.integers(1, 4), joints=st.integers(2, 4), poses=st.integers(1, 5), seed=st.integers(0, 2**32 - 1))
def test_layout_split_join_round_trip(pls, joints, poses, seed):
    layout = VectorLayout(pls, joints, poses)
    z = np.random.default_rng(seed).normal(size=layout.size)
    alpha, links, base, theta = layout.split(z)
    assert links.shape == (pls, joints) and base.shape == (pls, 2) and theta.shape == (pls, poses, joints)
    np.testing.assert_array_equal(layout.join(alpha, links, base, theta), z)


# --- infeasible and inconsistent set-ups ----------------------------------------------------------


@pytest.mark.parametrize("scope", list(DesignScope))
def test_pose_out_of_reach_names_the_pose(scope):
    with pytest.raises(OutOfReachError, match="cannot reach the design pose") as error:
        optimise_design(with_scope(paper_problem(pose=Pose(1.5, 0.05, -1.571)), scope))
    assert error.value.where == "pose"


def test_weave_out_of_reach_names_the_amplitude():
    # at (0.70, 0.05, -pi/2) the wrist (0.70, 0.30) is 0.762 m from the base, within the 0.7745 m reach;
    # at x = 0.75, the weave's end, it is 0.808 m: out of reach
    problem = with_scope(paper_problem(pose=Pose(0.70, 0.05, -1.571)), DesignScope.WEAVE)
    problem = dataclasses.replace(problem, weave=dataclasses.replace(problem.weave, amplitude_m=0.05))
    with pytest.raises(OutOfReachError) as error:
        prepare(problem)
    assert error.value.where == "weave.amplitude_m"


def replace_pl(problem, index, **changes):
    pls = list(problem.pls)
    pls[index] = dataclasses.replace(pls[index], **changes)
    return dataclasses.replace(problem, pls=tuple(pls))


def test_length_sum_below_the_link_range_names_l():
    with pytest.raises(ConfigError, match="cannot be split") as error:
        prepare(replace_pl(paper_problem(), 1, length_sum_m=0.4))
    assert error.value.where == "pl[1].length_sum_m"


def test_length_sum_too_short_to_reach_names_l():
    spec = paper_problem().pls[0]
    small = replace_pl(paper_problem(), 0, length_sum_m=0.36, link_range_m=(0.1, 0.3), initial=dataclasses.replace(spec.initial, links_m=(0.12, 0.12, 0.12)))
    with pytest.raises(NumericalError, match="too small") as error:
        prepare(small)
    assert error.value.where == "pl[0].length_sum_m"


def test_unreachable_floor_names_the_floor():
    with pytest.raises(NumericalError, match="sigma_min") as error:
        optimise_design(paper_problem(singular_value_floor_m=0.6))
    assert error.value.where == "bounds.singular_value_floor_m"


def far_pl_problem(phi_initial_rad, offset_range, links_initial_m=(0.5, 0.45, 0.3)):
    """PL2's base region 1.1485-1.1555 m left of the pose, L = 1.15 m: reachable only nearly stretched along x."""
    far = PlGeometry(links_initial_m, (-0.707, 0.05), phi_initial_rad)
    problem = replace_pl(paper_problem(), 1, base_x_range_m=(-0.71, -0.7045), base_y_range_m=(0.045, 0.055), initial=far, tool_angle_offset_range_rad=offset_range)
    return dataclasses.replace(problem, comparison=None)


def test_unreachable_base_region_names_the_pl():
    # the nearest base is 1.1485 m from the pose, within L = 1.15 m, but theta_2 keeps 0.3 rad from stretched:
    # the longest reach is then below 1.145 m
    problem = far_pl_problem(0.0, (-np.pi, np.pi))
    with pytest.raises(NumericalError, match="pl2") as error:
        optimise_design(problem)
    assert error.value.where == "pl[1]"
    # with a 0.01 rad margin it reaches, but nearly stretched: the floor is now what excludes it, and without it all is feasible
    relaxed = dataclasses.replace(problem, joint_margin_rad=0.01)
    with pytest.raises(NumericalError) as error:
        design.check_feasible(prepare(relaxed))
    assert error.value.where == "bounds.singular_value_floor_m"
    design.check_feasible(prepare(dataclasses.replace(relaxed, singular_value_floor_m=0.0)))


def test_initial_posture_out_of_reach_names_its_pl():
    # within +-0.5 rad of the tool's angle the initial links cannot reach the pose from PL2's base region
    with pytest.raises(OutOfReachError, match="PL 'pl2' cannot hold that posture") as error:
        optimise_design(far_pl_problem(-1.571 + 0.5, (-0.5, 0.5)))
    assert error.value.where == "pl[1].links_initial_m"


def test_tool_angle_offset_range_that_excludes_every_design_names_the_pl():
    # stretched along x needs a last-link angle near 0, 1.57 rad from the tool's; within +-0.5 rad the wrist is
    # over 1.04 m from the base, beyond what the first two links reach (L - l3 <= 1.0 m), whatever the margin and floor;
    # the initial links (sum 1.7 m, not L) reach it, so the initial posture exists
    problem = far_pl_problem(-1.571 + 0.5, (-0.5, 0.5), links_initial_m=(0.7, 0.7, 0.3))
    problem = dataclasses.replace(problem, joint_margin_rad=0.01, singular_value_floor_m=0.0)
    with pytest.raises(NumericalError, match="tool_angle_offset_range_rad") as error:
        design.check_feasible(prepare(problem))
    assert error.value.where == "pl[1]"


@pytest.mark.parametrize(
    "changes, where",
    [
        ({"alpha_range": (5.0, 4.0)}, "bounds.alpha"),
        ({"alpha_range": (-1.0, 4.0)}, "bounds.alpha"),
        ({"alpha_initial": 40.0}, "reference.alpha_initial"),
        ({"reference_covariance": ((1.0, 2.0), (2.0, 1.0))}, "reference.sigma_r"),
        ({"joint_margin_rad": 2.0}, "bounds.joint_margin_rad"),
    ],
)
def test_inconsistent_settings_name_their_key(changes, where):
    with pytest.raises(ConfigError) as error:
        prepare(paper_problem(**changes))
    assert error.value.where == where


@settings(max_examples=20, deadline=None)
@given(low=st.floats(0.01, 1.0), width=st.floats(-0.5, 0.0))
def test_empty_link_range_is_refused(low, width):
    with pytest.raises(ConfigError) as error:
        prepare(replace_pl(paper_problem(), 0, link_range_m=(low, low + width)))
    assert error.value.where == "pl[0].link_range_m"


@pytest.mark.parametrize("offset_range", [(0.3, 0.1), (-4.0, 0.0), (0.0, 3.5)])
def test_tool_angle_offset_range_must_be_ordered_within_pi(offset_range):
    with pytest.raises(ConfigError) as error:
        prepare(replace_pl(paper_problem(), 0, tool_angle_offset_range_rad=offset_range))
    assert error.value.where == "pl[0].tool_angle_offset_range_rad"


def test_initial_tool_angle_outside_its_range_is_refused():
    # the initial last-link angle is the pose's: offset 0, outside [0.1, 0.5]
    with pytest.raises(ConfigError, match="tool angle offset 0 rad") as error:
        prepare(replace_pl(paper_problem(), 1, tool_angle_offset_range_rad=(0.1, 0.5)))
    assert error.value.where == "pl[1].phi_initial_rad"


def test_initial_base_outside_its_region_is_refused():
    spec = paper_problem().pls[0]
    with pytest.raises(ConfigError) as error:
        prepare(replace_pl(paper_problem(), 0, initial=dataclasses.replace(spec.initial, base_m=(0.2, 0.0))))
    assert error.value.where == "pl[0].base_initial_m"
