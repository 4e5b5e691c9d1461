"""Kinematics on joint-major buffers in cache-sized tiles (issue 7): the textbook numbers, whatever the layout or length."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.kinematics import (
    absolute_link_angles,
    forward_kinematics,
    pose_and_covariance,
    pose_and_jacobian,
    position_jacobian,
    resolution_covariance,
)
from plpipe.core.tiles import TILE_SAMPLES

pytestmark = pytest.mark.usefixtures("each_kinematics_kernel")  # every test with the compiled kernel and with numpy

ANGLE_TOL = 1e-15  # [rad] a running sum of a few angles below pi: exact up to the order of the additions
POSITION_TOL = 1e-15  # [m] sums of a few link terms below 1 m
COVARIANCE_RTOL = 1e-14  # [1] relative to the largest entry of Sigma (sxy may cancel to near zero)


def textbook(theta: np.ndarray, links: np.ndarray, base_xy, base_angle):
    """x, y, phi and J (n, 2, k) written out sample-first with cumsum (Eq. 1-2), an independent reference."""
    a = base_angle + np.cumsum(theta, axis=-1)
    cos_a, sin_a = np.cos(a), np.sin(a)
    x = base_xy[0] + np.sum(links * cos_a, axis=-1)
    y = base_xy[1] + np.sum(links * sin_a, axis=-1)
    later = np.triu(np.ones((links.size, links.size)))  # later[j, m] = 1 for m >= j
    jacobian = np.stack([-(links * sin_a) @ later.T, (links * cos_a) @ later.T], axis=-2)
    return x, y, a[..., -1], jacobian


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5), st.integers(1, 30), st.floats(-3.0, 3.0), st.integers(0, 2**32 - 1))
def test_matches_textbook_formulas(joints, samples, base_angle, seed):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.pi, np.pi, (samples, joints))
    links = rng.uniform(0.1, 1.0, joints)
    x, y, phi, jacobian = pose_and_jacobian(theta, links, (0.3, -0.1), base_angle)
    tx, ty, tphi, tjacobian = textbook(theta, links, (0.3, -0.1), base_angle)
    np.testing.assert_allclose(x, tx, rtol=0, atol=POSITION_TOL * joints)
    np.testing.assert_allclose(y, ty, rtol=0, atol=POSITION_TOL * joints)
    np.testing.assert_allclose(phi, tphi, rtol=0, atol=ANGLE_TOL * (joints + 3))
    assert jacobian.shape == (samples, 2, joints)
    np.testing.assert_allclose(jacobian, tjacobian, rtol=0, atol=POSITION_TOL * joints)
    np.testing.assert_allclose(absolute_link_angles(theta, base_angle), base_angle + np.cumsum(theta, axis=-1), rtol=0, atol=ANGLE_TOL * (joints + 3))


@pytest.mark.parametrize("shape", [(3,), (4, 3), (2, 5, 3)], ids=["one pose", "samples", "batches of samples"])
def test_any_leading_shape_gives_the_per_pose_values(shape):
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, shape)
    links = np.array([0.335, 0.4395, 0.25])
    x, y, phi, jacobian = pose_and_jacobian(theta, links, (0.1, 0.2), 0.3)
    assert np.shape(x) == shape[:-1] and jacobian.shape == shape[:-1] + (2, 3)
    flat = theta.reshape(-1, 3)
    fx, fy, fphi, fjacobian = pose_and_jacobian(flat, links, (0.1, 0.2), 0.3)
    np.testing.assert_array_equal(np.reshape(x, -1), fx)
    np.testing.assert_array_equal(np.reshape(y, -1), fy)
    np.testing.assert_array_equal(np.reshape(phi, -1), fphi)
    np.testing.assert_array_equal(jacobian.reshape(-1, 2, 3), fjacobian)


def test_column_major_angles_give_the_same_numbers():
    # the stages hand over (n, k) views of a (k, n) stack; the values must not depend on it
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, (50, 3))
    links = (0.246, 0.681, 0.223)
    by_rows = pose_and_jacobian(theta, links, (0.008, -0.025), 0.1)
    by_columns = pose_and_jacobian(np.asfortranarray(theta), links, (0.008, -0.025), 0.1)
    for rows_value, columns_value in zip(by_rows, by_columns):
        np.testing.assert_array_equal(rows_value, columns_value)


def test_covariance_does_not_depend_on_the_jacobian_layout():
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, (40, 3))
    jacobian = position_jacobian(theta, (0.538, 0.364, 0.248), 0.2)
    resolution = 2 * np.pi / 1.2e6  # [rad]
    explicit = resolution**2 * np.einsum("nik,njk->nij", jacobian, jacobian)  # J R R^T J^T with R = r I
    scale = np.max(np.abs(explicit), axis=(1, 2))
    for layout in (jacobian, np.ascontiguousarray(jacobian), jacobian.tolist()):
        sxx, sxy, syy = resolution_covariance(layout, resolution)
        for value, reference in zip((sxx, sxy, syy), (explicit[:, 0, 0], explicit[:, 0, 1], explicit[:, 1, 1])):
            np.testing.assert_allclose(value / scale, reference / scale, rtol=0, atol=COVARIANCE_RTOL)



LONG = 2 * TILE_SAMPLES + 3  # samples: two full tiles and a short one


@pytest.mark.parametrize("samples", [1, TILE_SAMPLES - 1, LONG], ids=["one", "under a tile", "tiles and a tail"])
def test_pose_and_covariance_is_pose_and_jacobian_then_covariance(samples):
    rng = np.random.default_rng(0)
    theta = np.asfortranarray(rng.uniform(-np.pi, np.pi, (samples, 3)))  # column-major, as the stages pass it
    links, base_xy, base_angle, resolution = (0.335, 0.4395, 0.25), (0.01, -0.02), 0.05, 2 * np.pi / 4e5
    x, y, phi, jacobian = pose_and_jacobian(theta, links, base_xy, base_angle)
    expected = (x, y, phi, *resolution_covariance(jacobian, resolution))
    for value, reference in zip(pose_and_covariance(theta, links, resolution, base_xy, base_angle), expected):
        assert value.shape == (samples,)
        np.testing.assert_array_equal(value, reference)


def test_long_columns_match_the_textbook_formulas_across_tile_edges():
    rng = np.random.default_rng(1)
    theta = rng.uniform(-np.pi, np.pi, (LONG, 3))
    links = np.array([0.246, 0.681, 0.223])
    resolution = 2 * np.pi / 1.2e6  # [rad]
    tx, ty, tphi, tjacobian = textbook(theta, links, (0.008, -0.025), 0.0)
    x, y, phi, sxx, sxy, syy = pose_and_covariance(theta, links, resolution, (0.008, -0.025))
    np.testing.assert_allclose(x, tx, rtol=0, atol=3 * POSITION_TOL)
    np.testing.assert_allclose(y, ty, rtol=0, atol=3 * POSITION_TOL)
    np.testing.assert_allclose(phi, tphi, rtol=0, atol=6 * ANGLE_TOL)
    explicit = resolution**2 * np.einsum("nik,njk->nij", tjacobian, tjacobian)
    scale = np.max(np.abs(explicit), axis=(1, 2))
    for value, reference in zip((sxx, sxy, syy), (explicit[:, 0, 0], explicit[:, 0, 1], explicit[:, 1, 1])):
        np.testing.assert_allclose(value / scale, reference / scale, rtol=0, atol=COVARIANCE_RTOL)
    np.testing.assert_array_equal(forward_kinematics(theta, links, (0.008, -0.025))[0], x)  # one path for every entry point


def test_pose_and_covariance_of_batches_and_of_one_pose():
    rng = np.random.default_rng(2)
    theta = rng.uniform(-np.pi, np.pi, (4, 5, 3))
    links, resolution = (0.538, 0.364, 0.248), 1e-5
    batched = pose_and_covariance(theta, links, resolution, (0.03, 0.0), 0.2)
    flat = pose_and_covariance(theta.reshape(-1, 3), links, resolution, (0.03, 0.0), 0.2)
    for value, reference in zip(batched, flat):
        assert value.shape == (4, 5)
        np.testing.assert_array_equal(value.reshape(-1), reference)
    single = pose_and_covariance(theta[1, 2], links, resolution, (0.03, 0.0), 0.2)
    for value, reference in zip(single, batched):
        assert np.shape(value) == ()
        assert float(value) == reference[1, 2]
