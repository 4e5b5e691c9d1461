"""Resolution-ellipse outlines (Eq. 5) and their display magnification."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from plpipe.errors import NumericalError
from plpipe.report.ellipses import display_scale, ellipse_outline, largest_semi_axis

SETTINGS = settings(max_examples=50, deadline=None)


@st.composite
def covariances(draw):
    """A positive-definite 2x2 Sigma from random J R R^T J^T (r = 1e-5 rad) [m^2]."""
    jacobian = np.asarray(draw(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6))).reshape(2, 3)
    sigma = 1e-10 * jacobian @ jacobian.T
    assume(np.linalg.cond(sigma) < 1e6)  # a resolution ellipse, not a singular posture
    return sigma[0, 0], sigma[0, 1], sigma[1, 1]


@SETTINGS
@given(covariances(), st.floats(0.5, 1e4))
def test_outline_lies_on_the_scaled_ellipse(cov, scale):
    sxx, sxy, syy = cov
    dx, dy = ellipse_outline(sxx, sxy, syy, scale=scale, points=91)
    inverse = np.linalg.inv(np.array([[sxx, sxy], [sxy, syy]]))
    quadratic = inverse[0, 0] * dx**2 + 2 * inverse[0, 1] * dx * dy + inverse[1, 1] * dy**2
    np.testing.assert_allclose(quadratic, scale**2, rtol=1e-8)  # dx^T Sigma^-1 dx = scale^2
    assert dx[0] == pytest.approx(dx[-1], abs=1e-12 * scale) and dy[0] == pytest.approx(dy[-1], abs=1e-12 * scale)


def test_projections_on_the_axes_are_the_standard_deviations():
    sxx, sxy, syy = 4.0e-12, 1.5e-12, 9.0e-12  # [m^2]
    dx, dy = ellipse_outline(sxx, sxy, syy, scale=3.0, points=20001)
    assert dx.max() == pytest.approx(3.0 * math.sqrt(sxx), rel=1e-6)  # Fig. 6 projection on x
    assert dy.max() == pytest.approx(3.0 * math.sqrt(syy), rel=1e-6)
    assert dy.min() == pytest.approx(-3.0 * math.sqrt(syy), rel=1e-6)


def test_many_ellipses_at_once_match_one_at_a_time():
    sxx, sxy, syy = np.array([4.0, 1.0, 2.0]), np.array([1.0, 0.0, -0.5]), np.array([2.0, 1.0, 3.0])
    dx, dy = ellipse_outline(sxx, sxy, syy, scale=2.0)
    for k in range(3):
        one_x, one_y = ellipse_outline(sxx[k], sxy[k], syy[k], scale=2.0)
        np.testing.assert_allclose(dx[k], one_x, atol=1e-12)
        np.testing.assert_allclose(dy[k], one_y, atol=1e-12)


def test_a_rank_one_covariance_gives_a_segment():
    dx, dy = ellipse_outline(1.0, 1.0, 1.0)  # Sigma = [1 1; 1 1]: all points on the line y = x
    np.testing.assert_allclose(dx, dy, atol=1e-12)
    assert np.abs(dx).max() == pytest.approx(1.0, rel=1e-3)


def test_an_indefinite_matrix_is_refused():
    with pytest.raises(NumericalError, match="positive semi-definite"):
        ellipse_outline(1.0, 2.0, 1.0)


@SETTINGS
@given(covariances())
def test_largest_semi_axis_is_the_root_of_the_largest_eigenvalue(cov):
    sxx, sxy, syy = cov
    expected = math.sqrt(np.linalg.eigvalsh(np.array([[sxx, sxy], [sxy, syy]])).max())
    assert largest_semi_axis(np.array([sxx]), np.array([sxy]), np.array([syy])) == pytest.approx(expected, rel=1e-10)


@SETTINGS
@given(st.floats(1e-9, 1e-3), st.floats(1e-6, 10.0), st.floats(0.01, 0.5))
def test_display_scale_is_the_largest_nice_value_that_fits(semi_axis, span, fraction):
    scale = display_scale(semi_axis, span, fraction)
    mantissa = scale / 10.0 ** math.floor(math.log10(scale) + 1e-9)
    assert min(abs(mantissa - m) for m in (1.0, 2.0, 5.0)) < 1e-9
    assert scale * semi_axis <= fraction * span * (1 + 1e-9)
    assert scale * semi_axis > fraction * span / 2.5 * (1 - 1e-9)  # next nice value would not fit


@pytest.mark.parametrize(
    ("semi_axis", "span", "expected"),
    [(1e-5, 1.6e-3, 10.0), (1e-5, 2e-3, 20.0), (3e-6, 2e-3, 50.0), (1e-5, 1e-4, 1.0), (1e-5, 1e-5, 0.1)],
)
def test_display_scale_examples(semi_axis, span, expected):
    assert display_scale(semi_axis, span) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(("semi_axis", "span"), [(0.0, 1.0), (1.0, 0.0), (np.nan, 1.0), (1.0, np.inf)])
def test_display_scale_refuses_degenerate_input(semi_axis, span):
    with pytest.raises(NumericalError):
        display_scale(semi_axis, span)
