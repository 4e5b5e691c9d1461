"""Maximum-likelihood fusion, Eq. 11-12 (plpipe.core.fusion)."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.fusion import FusedEstimate, fuse_mle, inverse_symmetric_2x2, singular_samples
from plpipe.core.kinematics import position_jacobian, resolution_covariance
from plpipe.errors import ConfigError, InputError, NumericalError

pytestmark = pytest.mark.usefixtures("each_fusion_kernel")  # every test with the compiled kernel and with numpy

POSITION_TOL = 1e-13  # [m] fused position vs independent solutions
COVARIANCE_RTOL = 1e-9  # [1] fused covariance vs independent solutions
SCALE = 1e-10  # [m^2] typical resolution covariance (encoder steps of ~10 um)


def random_systems(rng: np.random.Generator, n_systems: int, n_samples: int) -> dict[str, np.ndarray]:
    """Positions ~0.5 m and well-conditioned SPD covariances ~SCALE, shape (N, n)."""
    factor = rng.normal(size=(n_systems, n_samples, 2, 2))
    sigma = SCALE * (factor @ np.swapaxes(factor, -1, -2) + 0.1 * np.eye(2))  # A A^T + 0.1 I: SPD
    return {
        "x": 0.5 + 1e-5 * rng.normal(size=(n_systems, n_samples)),
        "y": 0.05 + 1e-5 * rng.normal(size=(n_systems, n_samples)),
        "sxx": sigma[..., 0, 0],
        "sxy": sigma[..., 0, 1],
        "syy": sigma[..., 1, 1],
    }


def matrices(systems: dict[str, np.ndarray], system: int, sample: int) -> tuple[np.ndarray, np.ndarray]:
    """Position vector and 2x2 covariance of one system at one sample."""
    position = np.array([systems["x"][system, sample], systems["y"][system, sample]])
    sxy = systems["sxy"][system, sample]
    sigma = np.array([[systems["sxx"][system, sample], sxy], [sxy, systems["syy"][system, sample]]])
    return position, sigma


def fused_matrices(fused: FusedEstimate, sample: int) -> tuple[np.ndarray, np.ndarray]:
    """Fused position vector and 2x2 covariance at one sample."""
    sigma = np.array([[fused.sxx[sample], fused.sxy[sample]], [fused.sxy[sample], fused.syy[sample]]])
    return np.array([fused.x[sample], fused.y[sample]]), sigma


def inverse_sqrt(sigma: np.ndarray) -> np.ndarray:
    """Sigma^-1/2 of an SPD matrix by eigendecomposition."""
    values, vectors = np.linalg.eigh(sigma)
    return vectors @ np.diag(values**-0.5) @ vectors.T


def test_inverse_symmetric_2x2_matches_numpy():
    rng = np.random.default_rng(0)
    s = random_systems(rng, 1, 6)
    ixx, ixy, iyy = inverse_symmetric_2x2(s["sxx"][0], s["sxy"][0], s["syy"][0])
    for sample in range(6):
        expected = np.linalg.inv(matrices(s, 0, sample)[1])
        np.testing.assert_allclose([[ixx[sample], ixy[sample]], [ixy[sample], iyy[sample]]], expected, rtol=1e-12)


@pytest.mark.parametrize("n_systems", [2, 3, 5])
def test_equals_weighted_least_squares(n_systems):
    rng = np.random.default_rng(0)
    systems = random_systems(rng, n_systems, 8)
    weights = rng.uniform(0.2, 1.5, n_systems)
    fused = fuse_mle(**systems, weights=weights)
    for sample in range(8):
        # stack sqrt(n_i) Sigma_i^-1/2 blocks: min sum_i n_i |Sigma_i^-1/2 (x - x_i)|^2
        blocks, targets = [], []
        for system in range(n_systems):
            position, sigma = matrices(systems, system, sample)
            whitening = np.sqrt(weights[system]) * inverse_sqrt(sigma)
            blocks.append(whitening)
            targets.append(whitening @ position)
        design, target = np.vstack(blocks), np.concatenate(targets)
        solution = np.linalg.lstsq(design, target, rcond=None)[0]
        position, sigma = fused_matrices(fused, sample)
        np.testing.assert_allclose(position, solution, rtol=0, atol=POSITION_TOL)
        np.testing.assert_allclose(sigma, np.linalg.inv(design.T @ design), rtol=COVARIANCE_RTOL)


def test_equals_sequential_kalman_updates():
    # fusing Gaussian measurements one after the other (filterpy) gives the same posterior
    rng = np.random.default_rng(0)
    systems = random_systems(rng, 3, 1)
    weights = np.array([0.5, 1.0, 1.0])
    fused = fuse_mle(**systems, weights=weights)
    position, sigma = matrices(systems, 0, 0)
    kalman = KalmanFilter(dim_x=2, dim_z=2)
    kalman.x, kalman.P, kalman.H = position.reshape(2, 1), sigma / weights[0], np.eye(2)
    for system in (1, 2):
        position, sigma = matrices(systems, system, 0)
        kalman.update(position.reshape(2, 1), R=sigma / weights[system])
    fused_position, fused_sigma = fused_matrices(fused, 0)
    np.testing.assert_allclose(fused_position, kalman.x.ravel(), rtol=0, atol=POSITION_TOL)
    np.testing.assert_allclose(fused_sigma, kalman.P, rtol=1e-8)


@pytest.mark.parametrize("weight", [1.0, 0.5])
def test_one_system_returns_itself(weight):
    systems = random_systems(np.random.default_rng(0), 1, 10)
    fused = fuse_mle(**systems, weights=[weight])
    np.testing.assert_allclose(fused.x, systems["x"][0], rtol=0, atol=POSITION_TOL)
    np.testing.assert_allclose(fused.y, systems["y"][0], rtol=0, atol=POSITION_TOL)
    for key in ("sxx", "sxy", "syy"):  # Sigma_0 / n (Eq. 6)
        np.testing.assert_allclose(getattr(fused, key), systems[key][0] / weight, rtol=1e-12)


def test_sequence_input_equals_array_input():
    systems = random_systems(np.random.default_rng(0), 3, 4)
    as_lists = {key: list(value) for key, value in systems.items()}
    from_arrays = fuse_mle(**systems, weights=(0.5, 1.0, 1.0))
    from_lists = fuse_mle(**as_lists, weights=[0.5, 1.0, 1.0])
    for key in ("x", "y", "sxx", "sxy", "syy"):
        np.testing.assert_array_equal(getattr(from_lists, key), getattr(from_arrays, key))


@settings(max_examples=30, deadline=None)
@given(order=st.permutations(range(4)), seed=st.integers(0, 2**16))
def test_invariant_to_system_order(order, seed):
    rng = np.random.default_rng(seed)
    systems = random_systems(rng, 4, 5)
    weights = rng.uniform(0.2, 1.5, 4)
    fused = fuse_mle(**systems, weights=weights)
    shuffled = fuse_mle(**{key: value[list(order)] for key, value in systems.items()}, weights=weights[list(order)])
    for key in ("x", "y"):
        np.testing.assert_allclose(getattr(shuffled, key), getattr(fused, key), rtol=0, atol=POSITION_TOL)
    for key in ("sxx", "sxy", "syy"):
        np.testing.assert_allclose(getattr(shuffled, key), getattr(fused, key), rtol=1e-12, atol=1e-12 * SCALE)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**16))
def test_fused_covariance_below_each_weighted_input(seed):
    # Loewner order: Sigma_i / n_i - Sigma is positive semi-definite for every i
    rng = np.random.default_rng(seed)
    systems = random_systems(rng, 3, 6)
    weights = rng.uniform(0.2, 1.5, 3)
    fused = fuse_mle(**systems, weights=weights)
    for sample in range(6):
        sigma = fused_matrices(fused, sample)[1]
        for system in range(3):
            gap = matrices(systems, system, sample)[1] / weights[system] - sigma
            assert np.linalg.eigvalsh(gap).min() >= -1e-12 * SCALE


@pytest.mark.parametrize(
    "entries, kind",
    [
        ((1.0, 1.0, 1.0), "rank one"),  # det = 0
        ((0.0, 0.0, 0.0), "zero"),
        ((1.0, 2.0, 1.0), "indefinite"),  # det < 0
        ((-1.0, 0.0, -1.0), "negative definite"),
        ((1.0, 0.0, 1e-13), "condition number 1e13"),
    ],
)
def test_singular_covariance_names_system_and_sample(entries, kind):
    systems = random_systems(np.random.default_rng(0), 3, 6)
    for key, value in zip(("sxx", "sxy", "syy"), entries):
        systems[key][2, 4:] = SCALE * value  # pl2 bad from sample 4 on
    systems["sxx"][1, 5] = 0.0  # pl1 bad later: not the one reported
    with pytest.raises(NumericalError, match=r"^sample 4: covariance of system 'pl2' is singular"):
        fuse_mle(**systems, weights=(0.5, 1.0, 1.0), names=("manipulator", "pl1", "pl2"))


def test_singular_report_is_the_earliest_sample_then_the_first_system():
    systems = random_systems(np.random.default_rng(0), 3, 6)
    systems["sxy"][2, 1] = systems["sxx"][2, 1] + systems["syy"][2, 1]  # pl2 indefinite at sample 1
    systems["syy"][1, 1] = 0.0  # pl1 too: reported, as the first system at that sample
    systems["sxx"][0, 3] = 0.0  # manipulator later
    with pytest.raises(NumericalError, match=r"^sample 1: covariance of system 'pl1'"):
        fuse_mle(**systems, weights=(0.5, 1.0, 1.0), names=("manipulator", "pl1", "pl2"))


def test_singular_rule_threshold():
    # det / trace^2 just above and just below 1e-12
    sxx, sxy, syy = np.array([1.0, 1.0]), np.array([0.0, 0.0]), np.array([1.1e-12, 0.9e-12])
    np.testing.assert_array_equal(singular_samples(sxx, sxy, syy), [False, True])


def test_stretched_chain_is_reported_singular():
    # all links collinear: J has rank one, Sigma is singular (a singular posture)
    postures = (np.array([[0.3, 0.2, -0.1], [0.1, 0.5, 0.2]]), np.array([[0.2, 0.3, 0.1], [0.4, 0.0, 0.0]]))
    resolution = 2 * np.pi / 4e5
    sigma = [
        resolution_covariance(position_jacobian(theta, links), resolution)
        for theta, links in zip(postures, ((0.5, 0.4, 0.3), (0.3, 0.3, 0.3)))
    ]
    with pytest.raises(NumericalError, match=r"^sample 1: covariance of system 'system 1'"):
        fuse_mle(np.zeros((2, 2)), np.zeros((2, 2)), *zip(*sigma), weights=(1.0, 1.0))


def test_non_finite_input_names_system_and_sample():
    systems = random_systems(np.random.default_rng(0), 2, 5)
    systems["y"][1, 3] = np.inf
    with pytest.raises(InputError, match=r"^sample 3: non-finite position or covariance of system 'pl1'"):
        fuse_mle(**systems, weights=(0.5, 1.0), names=("manipulator", "pl1"))


@pytest.mark.parametrize("weights", [(0.5,), (0.5, 0.0), (1.0, -1.0), (1.0, np.nan)])
def test_bad_weights(weights):
    systems = random_systems(np.random.default_rng(0), 2, 3)
    with pytest.raises(ConfigError, match="weights must be 2 finite positive numbers"):
        fuse_mle(**systems, weights=weights)


def test_shape_mismatch_and_names_count():
    systems = random_systems(np.random.default_rng(0), 2, 3)
    with pytest.raises(InputError, match="syy has shape"):
        fuse_mle(**{**systems, "syy": systems["syy"][:, :2]}, weights=(1.0, 1.0))
    with pytest.raises(InputError, match="shape \\(systems, samples\\)"):
        fuse_mle(**{**systems, "x": systems["x"][0]}, weights=(1.0, 1.0))
    with pytest.raises(ConfigError, match="1 names given for 2 systems"):
        fuse_mle(**systems, weights=(1.0, 1.0), names=("manipulator",))
