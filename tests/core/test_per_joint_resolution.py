"""Encoders with a resolution of their own per joint: Sigma = J diag(r_j^2) J^T (Eq. 3-5) against the closed form."""

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.kinematics import Chain, encoder_resolution, joint_resolutions, pose_and_covariance, position_jacobian, resolution_covariance
from plpipe.core.resolution import chain_covariance, resolution_at_pose
from plpipe.errors import ConfigError

from tests.helpers.builders import two_link_by_hand

pytestmark = pytest.mark.usefixtures("each_kinematics_kernel")  # every test with the compiled kernel and with numpy

LINKS = (0.4, 0.3)  # [m]
R1 = encoder_resolution(1000, 4, 100)  # [rad] 9.0e-4 deg on joint 1
R2 = encoder_resolution(300_000, 4, 1)  # [rad] 3.0e-4 deg on joint 2
REL = 1e-12  # [1] the tolerance


POSES = [(0.3, 1.2), (0.0, math.pi / 2), (2.1, -1.7), (-0.8, 0.45)]


@pytest.mark.parametrize(("t1", "t2"), POSES)
@pytest.mark.parametrize(("r1", "r2"), [(R1, R2), (R2, R1), (1e-3, 7e-6)])
def test_unequal_resolutions_match_the_closed_form(t1, t2, r1, r2):
    theta = np.array([[t1, t2]])
    expected = two_link_by_hand(t1, t2, *LINKS, r1, r2)
    from_jacobian = resolution_covariance(position_jacobian(theta, LINKS), (r1, r2))
    from_pose = pose_and_covariance(theta, LINKS, [r1, r2])[3:]
    chain = Chain("arm", LINKS, resolution_rad=(r1, r2))
    for got in (from_jacobian, from_pose, chain_covariance(chain, theta)):
        for value, reference in zip(got, expected):
            assert value[0] == pytest.approx(reference, rel=REL)


def test_unequal_resolutions_are_not_a_common_one():
    """The hand value differs from either uniform r, so the per-joint test can fail."""
    theta = np.array([[0.3, 1.2]])
    mixed = resolution_covariance(position_jacobian(theta, LINKS), (R1, R2))[0][0]
    for r in (R1, R2):
        assert abs(resolution_covariance(position_jacobian(theta, LINKS), r)[0][0] - mixed) > 0.05 * mixed


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.floats(1e-7, 1e-2),
    st.floats(1e-7, 1e-2),
)
def test_closed_form_everywhere(t1, t2, r1, r2):
    sxx, sxy, syy = pose_and_covariance(np.array([t1, t2]), LINKS, (r1, r2))[3:]
    hxx, hxy, hyy = two_link_by_hand(t1, t2, *LINKS, r1, r2)
    scale = hxx + hyy  # trace: sxy may cancel to nothing
    assert sxx == pytest.approx(hxx, rel=REL, abs=REL * scale)
    assert sxy == pytest.approx(hxy, rel=REL, abs=REL * scale)
    assert syy == pytest.approx(hyy, rel=REL, abs=REL * scale)


def test_uniform_list_is_the_number_bit_for_bit():
    theta = np.random.default_rng(7).uniform(-3, 3, (1000, 3))
    links = (0.335, 0.4395, 0.25)
    as_number = pose_and_covariance(theta, links, R1)
    as_list = pose_and_covariance(theta, links, [R1] * 3)
    for a, b in zip(as_number, as_list):
        np.testing.assert_array_equal(a, b)


def test_resolution_at_pose_uses_each_joint():
    """Table II (``plpipe resolution``, check.json) of a chain with unequal r_j, against the closed form."""
    t1, t2 = 0.7, 1.1
    x = LINKS[0] * math.cos(t1) + LINKS[1] * math.cos(t1 + t2)
    y = LINKS[0] * math.sin(t1) + LINKS[1] * math.sin(t1 + t2)
    chain = Chain("arm", LINKS, resolution_rad=(R1, R2), elbow=1)
    analysis = resolution_at_pose([chain], x, y, t1 + t2)
    covariance = analysis.systems[0].covariance
    for value, reference in zip((covariance.sxx, covariance.sxy, covariance.syy), two_link_by_hand(t1, t2, *LINKS, R1, R2)):
        assert value == pytest.approx(reference, rel=REL)


@pytest.mark.parametrize(("resolution", "words"), [((R1, R2, R1), "one encoder resolution per joint (2), got 3"), ((R1, 0.0), "must be positive")])
def test_resolution_at_pose_refuses_bad_resolutions(resolution, words):
    chain = Chain("arm", LINKS, resolution_rad=resolution)
    with pytest.raises(ConfigError, match=re.escape(words)) as caught:
        resolution_at_pose([chain], 0.5, 0.2, 1.0)
    assert caught.value.where == "arm.resolution_rad"


def test_joint_resolutions():
    np.testing.assert_array_equal(joint_resolutions(2.0, 3), [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(joint_resolutions((1.0, 2.0), 2), [1.0, 2.0])
    with pytest.raises(ConfigError, match="per joint"):
        joint_resolutions((1.0, 2.0), 3)


def test_encoder_resolution_per_joint():
    r = encoder_resolution((1000, 300_000), 4, (100, 1))
    np.testing.assert_allclose(np.degrees(r), [9.0e-4, 3.0e-4], rtol=1e-12)
    assert isinstance(encoder_resolution(1000, 4, 100), float)
