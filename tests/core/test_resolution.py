"""Resolution ellipses and the Section III-C analysis (plpipe.core.resolution)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.ik import wrap_angle
from plpipe.core.kinematics import Chain, forward_kinematics, position_jacobian
from plpipe.core.resolution import (
    chain_covariance,
    chain_joint_angles,
    ellipse_axes,
    format_resolution_table,
    resolution_at_pose,
)
from plpipe.errors import ConfigError, NumericalError, OutOfReachError

R_PAPER = np.deg2rad(9.0e-4)  # [rad] encoder resolution of Section III-C (= 2 pi / 4e5)
WEAVING_CENTRE = (0.444, 0.050, -1.571)  # [m], [m], [rad]
MM = 1e3  # [mm/m]

# Table I: links [m], base [m], tool angle offset = phi_i - phi_manipulator [rad]
PAPER_CHAINS = (
    Chain("manipulator", (0.335, 0.4395, 0.25), (0.0, 0.0), 0.0, R_PAPER, 0.5, 0.0, -1),
    Chain("pl1", (0.246, 0.681, 0.223), (0.008, -0.025), 0.0, R_PAPER, 1.0, -1.751 + 1.571, -1),
    Chain("pl2", (0.538, 0.364, 0.248), (0.032, 0.0), 0.0, R_PAPER, 1.0, -1.563 + 1.571, -1),
)


def three_digits(value: float) -> float:
    """Round to 3 significant digits, as the paper prints."""
    return float(f"{value:.2e}")


@pytest.fixture(scope="module")
def paper_analysis():
    return resolution_at_pose(PAPER_CHAINS, *WEAVING_CENTRE)


def test_eq25_manipulator_covariance(paper_analysis):
    # Eq. 25 prints Sigma_0 = r [[0.146, 0.103], [0.103, 0.389]]; the factor is r, and Sigma_0 / r^2 = J J^T
    manipulator = paper_analysis.systems[0].covariance.to_dict()["sigma_m2"]
    np.testing.assert_allclose(np.array(manipulator) / R_PAPER**2, [[0.146, 0.103], [0.103, 0.389]], rtol=0, atol=5e-4)


def test_eq25_is_reproduced_by_the_lower_elbow_only():
    upper = dataclasses.replace(PAPER_CHAINS[0], elbow=1)
    sxx, sxy, syy = chain_covariance(upper, chain_joint_angles(upper, *WEAVING_CENTRE))
    assert abs(sxx[0] / R_PAPER**2 - 0.146) > 0.01 and abs(sxy[0] / R_PAPER**2 - 0.103) > 0.01


def test_table2_manipulator_column(paper_analysis):
    manipulator = paper_analysis.systems[0].covariance
    assert three_digits(manipulator.resolution_x_m * MM) == 6.01e-3  # Table II
    # Table II prints 9.83e-3, but Eq. 25's own 0.389 gives sqrt(0.389) r = 9.797e-3 mm: the paper is
    # inconsistent with itself there and the method follows Eq. 25
    assert np.sqrt(0.389) * R_PAPER * MM == pytest.approx(9.797e-3, abs=1e-6)
    assert three_digits(manipulator.resolution_y_m * MM) == 9.80e-3


def test_table2_fusion_column(paper_analysis):
    assert three_digits(paper_analysis.mle.resolution_y_m * MM) == 5.66e-3  # Table II
    # Table II prints 3.43e-3; Table I's geometry gives 3.22e-3 (recorded discrepancy)
    assert three_digits(paper_analysis.mle.resolution_x_m * MM) == 3.22e-3


def test_fused_covariance_from_independent_inverses(paper_analysis):
    # Eq. 12 with numpy inverses of J R R^T J^T built here
    information = np.zeros((2, 2))
    for system, chain in zip(paper_analysis.systems, PAPER_CHAINS):
        jacobian = position_jacobian(np.array([system.theta_rad]), chain.links_m)[0]
        information += chain.weight * np.linalg.inv(R_PAPER**2 * jacobian @ jacobian.T)
    np.testing.assert_allclose(paper_analysis.mle.to_dict()["sigma_m2"], np.linalg.inv(information), rtol=1e-10)


def test_ratios(paper_analysis):
    result = paper_analysis.to_dict()
    reference, fused = result["systems"]["manipulator"]["resolution_m"], result["mle"]["resolution_m"]
    assert result["ratio"]["x"] == pytest.approx(fused["x"] / reference["x"], rel=1e-15)
    assert result["ratio"]["y"] == pytest.approx(fused["y"] / reference["y"], rel=1e-15)
    # Eq. 27-28 print 0.571 and 0.576 from Table II's rounded values; the method gives these
    assert round(result["ratio"]["x"], 3) == 0.537
    assert round(result["ratio"]["y"], 3) == 0.577


def test_joint_angles_put_every_tool_at_the_pose(paper_analysis):
    x, y, phi = WEAVING_CENTRE
    for system, chain in zip(paper_analysis.systems, PAPER_CHAINS):
        theta = np.array([system.theta_rad])
        xs, ys, phis = forward_kinematics(theta, chain.links_m, chain.base_m, chain.base_angle_rad)
        np.testing.assert_allclose([xs[0], ys[0]], [x, y], rtol=0, atol=1e-12)
        assert wrap_angle(phis[0] - phi - chain.tool_angle_offset_rad) == pytest.approx(0.0, abs=1e-12)
        assert system.theta_rad[1] < 0  # elbow = -1


def test_to_dict_structure(paper_analysis):
    result = paper_analysis.to_dict()
    assert json.loads(json.dumps(result)) == result  # plain floats and lists only
    assert set(result) == {"pose", "systems", "mle", "ratio"}
    assert result["pose"] == {"x_m": 0.444, "y_m": 0.05, "phi_rad": -1.571}
    assert list(result["systems"]) == ["manipulator", "pl1", "pl2"]
    for system in result["systems"].values():
        assert set(system) == {"theta_rad", "sigma_m2", "resolution_m"}
        assert len(system["theta_rad"]) == 3
        assert np.array(system["sigma_m2"]).shape == (2, 2)
        assert system["sigma_m2"][0][1] == system["sigma_m2"][1][0]
        assert set(system["resolution_m"]) == {"x", "y"}
        assert system["resolution_m"]["x"] == np.sqrt(system["sigma_m2"][0][0])
    assert set(result["mle"]) == {"sigma_m2", "resolution_m"}
    assert set(result["ratio"]) == {"x", "y"}


def test_format_resolution_table(paper_analysis):
    table = format_resolution_table(paper_analysis)
    lines = table.splitlines()
    assert lines[0] == "pose: x = 0.4440 m, y = 0.0500 m, phi = -1.5710 rad"
    assert lines[1].split()[:5] == ["resolution", "[mm]", "manipulator", "pl1", "pl2"]
    assert lines[2].split() == ["x", "direction", "6.01e-03", "3.85e-03", "8.43e-03", "3.22e-03", "0.537"]
    assert lines[3].split() == ["y", "direction", "9.80e-03", "1.20e-02", "7.89e-03", "5.66e-03", "0.577"]


def test_single_chain_fusion_is_the_chain_over_its_weight():
    analysis = resolution_at_pose(PAPER_CHAINS[:1], *WEAVING_CENTRE)
    own = analysis.systems[0].covariance
    fused = [analysis.mle.sxx, analysis.mle.sxy, analysis.mle.syy]
    np.testing.assert_allclose(fused, np.array([own.sxx, own.sxy, own.syy]) / 0.5, rtol=1e-12)
    assert analysis.ratio_x == pytest.approx(np.sqrt(2.0), rel=1e-12)


@settings(max_examples=20, deadline=None)
@given(alpha=st.floats(-np.pi, np.pi))
def test_rotating_the_setup_rotates_every_ellipse(alpha):
    turn = np.array([[np.cos(alpha), -np.sin(alpha)], [np.sin(alpha), np.cos(alpha)]])
    rotated_chains = [
        dataclasses.replace(chain, base_m=tuple(turn @ chain.base_m), base_angle_rad=alpha) for chain in PAPER_CHAINS
    ]
    x, y, phi = WEAVING_CENTRE
    xr, yr = turn @ [x, y]
    original = resolution_at_pose(PAPER_CHAINS, x, y, phi).to_dict()
    rotated = resolution_at_pose(rotated_chains, xr, yr, phi + alpha).to_dict()
    for name in ("manipulator", "pl1", "pl2"):
        theta, rotated_theta = original["systems"][name]["theta_rad"], rotated["systems"][name]["theta_rad"]
        np.testing.assert_allclose(rotated_theta, theta, rtol=0, atol=1e-9)
        expected = turn @ np.array(original["systems"][name]["sigma_m2"]) @ turn.T  # R Sigma R^T
        np.testing.assert_allclose(rotated["systems"][name]["sigma_m2"], expected, rtol=0, atol=1e-9 * R_PAPER**2)
    expected = turn @ np.array(original["mle"]["sigma_m2"]) @ turn.T
    np.testing.assert_allclose(rotated["mle"]["sigma_m2"], expected, rtol=0, atol=1e-9 * R_PAPER**2)


def test_out_of_reach_pose_names_the_chain():
    with pytest.raises(OutOfReachError, match=r"^sample 0: chain 'manipulator': pose out of reach"):
        resolution_at_pose(PAPER_CHAINS, 1.5, 0.0, 0.0)


def test_singular_posture_names_the_chain():
    # pl2 fully stretched along -y: collinear links, rank-one Sigma
    # (out of the manipulator's reach, so PL1 and PL2 only)
    stretched = sum(PAPER_CHAINS[2].links_m)
    pl2_tip = (0.032, -stretched)
    with pytest.raises(NumericalError, match="system 'pl2' is singular"):
        resolution_at_pose(PAPER_CHAINS[1:], *pl2_tip, -np.pi / 2 - PAPER_CHAINS[2].tool_angle_offset_rad)


@pytest.mark.parametrize(
    "chains, match",
    [
        ((), "at least one chain"),
        ((PAPER_CHAINS[0], PAPER_CHAINS[0]), "unique"),
        ((dataclasses.replace(PAPER_CHAINS[1], resolution_rad=0.0),), "pl1.resolution_rad: encoder resolution"),
    ],
)
def test_bad_chain_sets(chains, match):
    with pytest.raises(ConfigError, match=match):
        resolution_at_pose(chains, *WEAVING_CENTRE)


@settings(max_examples=40, deadline=None)
@given(
    major=st.floats(1e-6, 1e-3),
    ratio=st.floats(0.01, 0.99),
    angle=st.floats(-np.pi / 2, np.pi / 2, exclude_min=True),
)
def test_ellipse_axes_of_a_rotated_diagonal(major, ratio, angle):
    # Sigma = R(angle) diag(a^2, b^2) R(angle)^T has semi-axes a, b at angle
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    sigma = turn @ np.diag([major**2, (ratio * major) ** 2]) @ turn.T
    a, b, direction = ellipse_axes(sigma[0, 0], sigma[0, 1], sigma[1, 1])
    assert a == pytest.approx(major, rel=1e-9)
    assert b == pytest.approx(ratio * major, rel=1e-6)
    assert abs(wrap_angle(2 * (direction - angle))) == pytest.approx(0.0, abs=1e-9)  # axes are lines: modulo pi


def test_ellipse_axes_of_a_singular_covariance():
    # rank one, with the small eigenvalue's rounding residue: a segment of half-length sqrt(2)
    major, minor, angle = ellipse_axes(1.0, 1.0 + 1e-15, 1.0)
    assert major == pytest.approx(np.sqrt(2.0), rel=1e-12)
    assert minor == 0.0
    assert angle == pytest.approx(np.pi / 4, abs=1e-12)


def test_ellipse_axes_match_eigh():
    rng = np.random.default_rng(0)
    factor = rng.normal(size=(30, 2, 2))
    sigma = factor @ np.swapaxes(factor, -1, -2)
    major, minor, angle = ellipse_axes(sigma[:, 0, 0], sigma[:, 0, 1], sigma[:, 1, 1])
    values, vectors = np.linalg.eigh(sigma)  # ascending eigenvalues
    np.testing.assert_allclose(major, np.sqrt(values[:, 1]), rtol=1e-12)
    np.testing.assert_allclose(minor, np.sqrt(values[:, 0]), rtol=1e-8)
    direction = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", direction, vectors[:, :, 1])), 1.0, rtol=0, atol=1e-12)
    assert np.all((angle > -np.pi / 2) & (angle <= np.pi / 2))
