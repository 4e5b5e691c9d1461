"""Forward kinematics, Jacobian, resolution covariance (plpipe.core.kinematics) and IK (plpipe.core.ik)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.ik import inverse_kinematics, wrap_angle
from plpipe.core.kinematics import (
    encoder_resolution,
    forward_kinematics,
    joint_positions,
    position_jacobian,
    resolution_covariance,
)
from plpipe.errors import ConfigError, InputError, OutOfReachError

pytestmark = pytest.mark.usefixtures("each_kinematics_kernel")  # every test with the compiled kernel and with numpy

POSITION_TOL = 1e-12  # [m] FK/IK round trip and exact positions
ANGLE_TOL = 1e-12  # [rad]
FD_STEP = 1e-6  # [rad] central-difference step
FD_TOL = 1e-7  # [m/rad] Jacobian vs central differences
TWO_LINK = (1.0, 0.5)  # [m]

angles = st.floats(-np.pi, np.pi)
lengths = st.floats(0.1, 1.0)
offsets = st.floats(-1.0, 1.0)


def rotation(angle: float) -> np.ndarray:
    """2-D rotation matrix."""
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


@pytest.mark.parametrize(
    "theta, position, jacobian",
    [
        # stretched along x: tip (1.5, 0); joint 1 moves the tip up by 1.5 m/rad, joint 2 by 0.5
        ((0.0, 0.0), (1.5, 0.0), [[0.0, 0.0], [1.5, 0.5]]),
        # stretched along y: tip (0, 1.5); moving either joint pushes the tip to -x
        ((np.pi / 2, 0.0), (0.0, 1.5), [[-1.5, -0.5], [0.0, 0.0]]),
        # elbow at 90 deg: link 2 points up from (1, 0)
        ((0.0, np.pi / 2), (1.0, 0.5), [[-0.5, -0.5], [1.0, 0.0]]),
    ],
)
def test_two_link_exact_values(theta, position, jacobian):
    x, y, phi = forward_kinematics(np.array([theta]), TWO_LINK)
    np.testing.assert_allclose([x[0], y[0]], position, rtol=0, atol=POSITION_TOL)
    assert phi[0] == pytest.approx(sum(theta), abs=ANGLE_TOL)
    np.testing.assert_allclose(position_jacobian(np.array([theta]), TWO_LINK)[0], jacobian, rtol=0, atol=POSITION_TOL)


def test_encoder_resolution_of_paper_encoders():
    # 1e5 lines, x4 quadrature: 2 pi / 4e5 rad = 9.0e-4 deg (Section III-C)
    assert np.rad2deg(encoder_resolution(1e5)) == pytest.approx(9.0e-4, rel=1e-12)


@pytest.mark.parametrize("n_links", [3, 5])
def test_jacobian_equals_central_differences(n_links):
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, (20, n_links))
    links = rng.uniform(0.1, 1.0, n_links)
    base_xy, base_angle = (0.3, -0.2), 0.7
    numeric = np.empty((20, 2, n_links))
    for joint in range(n_links):  # one column per joint
        step = np.zeros(n_links)
        step[joint] = FD_STEP
        xp, yp, _ = forward_kinematics(theta + step, links, base_xy, base_angle)
        xm, ym, _ = forward_kinematics(theta - step, links, base_xy, base_angle)
        numeric[:, 0, joint] = (xp - xm) / (2 * FD_STEP)
        numeric[:, 1, joint] = (yp - ym) / (2 * FD_STEP)
    np.testing.assert_allclose(position_jacobian(theta, links, base_angle), numeric, rtol=0, atol=FD_TOL)


def test_joint_positions_start_at_base_and_end_at_fk():
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, (10, 3))
    links, base_xy, base_angle = (0.335, 0.4395, 0.25), (0.008, -0.025), 0.2
    points = joint_positions(theta, links, base_xy, base_angle)
    x, y, _ = forward_kinematics(theta, links, base_xy, base_angle)
    assert points.shape == (10, 4, 2)
    np.testing.assert_allclose(points[:, 0], np.tile(base_xy, (10, 1)), rtol=0, atol=POSITION_TOL)
    np.testing.assert_allclose(points[:, -1], np.stack([x, y], axis=-1), rtol=0, atol=POSITION_TOL)
    # consecutive joints are one link length apart
    np.testing.assert_allclose(np.linalg.norm(np.diff(points, axis=1), axis=-1), np.tile(links, (10, 1)), rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(theta=st.lists(angles, min_size=3, max_size=3), alpha=angles, base_angle=angles, bx=offsets, by=offsets)
def test_rotating_the_setup_rotates_outputs(theta, alpha, base_angle, bx, by):
    links = (0.335, 0.4395, 0.25)
    turn = rotation(alpha)
    theta = np.array([theta])
    x, y, phi = forward_kinematics(theta, links, (bx, by), base_angle)
    rotated_base = turn @ [bx, by]
    xr, yr, phir = forward_kinematics(theta, links, tuple(rotated_base), base_angle + alpha)
    np.testing.assert_allclose([xr[0], yr[0]], turn @ [x[0], y[0]], rtol=0, atol=POSITION_TOL)
    assert wrap_angle(phir - phi - alpha)[0] == pytest.approx(0.0, abs=ANGLE_TOL)
    # the Jacobian rotates with the set-up, so Sigma becomes R Sigma R^T
    jacobian = position_jacobian(theta, links, base_angle)[0]
    rotated_jacobian = position_jacobian(theta, links, base_angle + alpha)[0]
    np.testing.assert_allclose(rotated_jacobian, turn @ jacobian, rtol=0, atol=POSITION_TOL)


@settings(max_examples=40, deadline=None)
@given(theta=st.lists(angles, min_size=3, max_size=3), base_angle=angles, tx=offsets, ty=offsets)
def test_translating_the_setup_translates_outputs(theta, base_angle, tx, ty):
    links = (0.246, 0.681, 0.223)
    theta = np.array([theta])
    x, y, phi = forward_kinematics(theta, links, (0.0, 0.0), base_angle)
    xt, yt, phit = forward_kinematics(theta, links, (tx, ty), base_angle)
    np.testing.assert_allclose([xt[0] - tx, yt[0] - ty], [x[0], y[0]], rtol=0, atol=POSITION_TOL)
    assert phit[0] == phi[0]


def test_resolution_covariance_equals_explicit_product():
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, (8, 3))
    resolution = 2 * np.pi / 4e5  # [rad]
    jacobian = position_jacobian(theta, (0.538, 0.364, 0.248), 0.1)
    r_matrix = resolution * np.eye(3)
    explicit = jacobian @ r_matrix @ r_matrix.T @ np.swapaxes(jacobian, -1, -2)  # J R R^T J^T
    sxx, sxy, syy = resolution_covariance(jacobian, resolution)
    np.testing.assert_allclose(sxx, explicit[:, 0, 0], rtol=1e-12)
    np.testing.assert_allclose(sxy, explicit[:, 0, 1], rtol=1e-12)
    np.testing.assert_allclose(syy, explicit[:, 1, 1], rtol=1e-12)


def test_wrap_angle_never_returns_minus_pi():
    # pi - a is a tiny negative number here, which np.mod rounds up to exactly 2 pi
    assert wrap_angle(np.array([np.pi + 4e-16]))[0] > -np.pi
    theta = np.array([[0.25, 2.0, np.pi]])
    links = np.array([0.5, 0.234375, 0.1875])
    x, y, phi = forward_kinematics(theta, links, (0.0, 1.0), 1.0)
    solved = inverse_kinematics(x, y, phi, links, (0.0, 1.0), 1.0, 1)
    assert np.all((solved > -np.pi) & (solved <= np.pi))


def test_wrap_angle_range():
    wrapped = wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 0.5, -0.5 - 2 * np.pi]))
    np.testing.assert_allclose(wrapped, [np.pi, np.pi, np.pi, 0.5, -0.5], rtol=0, atol=ANGLE_TOL)


@settings(max_examples=60, deadline=None)
@given(
    theta=st.lists(angles, min_size=3, max_size=3),
    links=st.lists(lengths, min_size=3, max_size=3),
    n_links=st.sampled_from([2, 3]),
    elbow=st.sampled_from([-1, 1]),
    base_angle=angles,
    bx=offsets,
    by=offsets,
)
def test_fk_ik_round_trip(theta, links, n_links, elbow, base_angle, bx, by):
    # reachable by construction: the pose comes from forward kinematics
    theta, links = np.array([theta[:n_links]]), np.array(links[:n_links])
    x, y, phi = forward_kinematics(theta, links, (bx, by), base_angle)
    solved = inverse_kinematics(x, y, phi, links, (bx, by), base_angle, elbow)
    assert solved.shape == (1, n_links)
    assert np.all((solved > -np.pi) & (solved <= np.pi))
    assert elbow * solved[0, 1] >= 0.0 or abs(solved[0, 1]) == np.pi
    xs, ys, phis = forward_kinematics(solved, links, (bx, by), base_angle)
    np.testing.assert_allclose([xs[0], ys[0]], [x[0], y[0]], rtol=0, atol=POSITION_TOL)
    if n_links == 3:
        assert wrap_angle(phis - phi)[0] == pytest.approx(0.0, abs=1e-11)
    if elbow * theta[0, 1] > 1e-3 and abs(theta[0, 1]) < np.pi - 1e-3:  # the same branch, away from the singular fold
        np.testing.assert_allclose(wrap_angle(solved - theta), 0.0, rtol=0, atol=1e-9)


def test_ik_is_vectorised_and_matches_per_sample():
    rng = np.random.default_rng(0)
    links = (0.335, 0.4395, 0.25)
    theta = rng.uniform(-np.pi, np.pi, (50, 3))
    theta[:, 1] = rng.uniform(-3.0, -0.1, 50)  # the elbow = -1 branch, away from the folds
    x, y, phi = forward_kinematics(theta, links)
    solved = inverse_kinematics(x, y, phi, links, elbow=-1)
    np.testing.assert_allclose(wrap_angle(solved - theta), 0.0, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(inverse_kinematics(x[7], y[7], phi[7], links, elbow=-1), solved[7:8])


def test_two_link_ik_ignores_phi():
    first = inverse_kinematics(0.8, 0.6, 0.0, TWO_LINK, elbow=1)
    second = inverse_kinematics(0.8, 0.6, 2.5, TWO_LINK, elbow=1)
    np.testing.assert_array_equal(first, second)


@pytest.mark.parametrize(
    "x, point, reach",
    [
        ([1.0, 1.2, 1.6, 3.0], "1.6 m", "[0.5, 1.5]"),  # beyond l1 + l2: sample 2 is the first
        ([1.0, 0.7, 0.2, 0.1], "0.2 m", "[0.5, 1.5]"),  # inside |l1 - l2|
    ],
)
def test_out_of_reach_names_first_sample(x, point, reach):
    with pytest.raises(OutOfReachError) as caught:
        inverse_kinematics(np.array(x), np.zeros(4), np.zeros(4), TWO_LINK)
    message = str(caught.value)
    assert message.startswith("sample 2: ")
    assert point in message and reach in message


def test_three_link_out_of_reach_names_the_wrist():
    with pytest.raises(OutOfReachError, match=r"sample 0: .*wrist .* 1\.3 m from the base"):
        inverse_kinematics(1.8, 0.0, 0.0, (0.4, 0.4, 0.5))


@pytest.mark.parametrize("links", [(1.0,), (0.3, 0.3, 0.3, 0.3)])
def test_unsupported_chain_length(links):
    with pytest.raises(ConfigError, match="supports chains of 2 or 3 links"):
        inverse_kinematics(0.1, 0.1, 0.0, links)


@pytest.mark.parametrize("links, elbow, match", [((0.5, -0.2, 0.1), -1, "positive"), ((0.5, 0.4), 0, "elbow")])
def test_bad_chain_configuration(links, elbow, match):
    with pytest.raises(ConfigError, match=match):
        inverse_kinematics(0.3, 0.1, 0.0, links, elbow=elbow)


def test_non_finite_pose_names_sample():
    with pytest.raises(InputError, match="sample 1: pose is not finite"):
        inverse_kinematics(np.array([0.5, np.nan]), np.array([0.2, 0.2]), np.zeros(2), TWO_LINK)
