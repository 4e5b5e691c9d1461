"""The compiled information-form recursion (plpipe/core/_rls_kernel.c) against a literal numpy loop."""

import numpy as np
import pytest
from plpipe.core._rls_kernel import BLOCK_SAMPLES, NO_FAILURE
from plpipe.core._rls_kernel import information_recursion as _compiled

SAMPLES = 2 * BLOCK_SAMPLES + 300  # three blocks, the last one partial
UNKNOWNS = 5
ROWS = 4


def information_recursion(H, z, lam, prior_information, weights, S, b, probes, theta, variance):
    """The kernel on H (m, q, p), z (m, q) and theta (m, p), passed samples last as it works on them."""
    samples_last = np.empty(theta.shape[::-1])
    failed = _compiled(
        np.ascontiguousarray(H.transpose(1, 2, 0)), np.ascontiguousarray(z.T), lam, prior_information, weights, S, b,
        probes, samples_last, variance, *H.shape,
    )
    theta[...] = samples_last.T
    return failed


def _problem(rng):
    H = rng.normal(size=(SAMPLES, ROWS, UNKNOWNS))
    H[:, :2, 3:] = 0.0  # columns that share no row with the first two rows (the structure of Eq. 32)
    z = rng.normal(size=(SAMPLES, ROWS))
    return H, z


def _literal(H, z, lam, prior_information, weights, S, b):
    """Theta_n = (S_n + w_n P_0^-1)^-1 b_n and diag(P_n), sample by sample with numpy."""
    theta, variance = [], []
    for n in range(H.shape[0]):
        S = lam * S + H[n].T @ H[n]  # S_n = lambda S_{n-1} + H_n^T H_n
        b = lam * b + H[n].T @ z[n]  # b_n = lambda b_{n-1} + H_n^T z_n
        A = S + np.diag(weights[n] * prior_information)
        theta.append(np.linalg.solve(A, b))
        variance.append(np.diag(np.linalg.inv(A)))
    return S, b, np.array(theta), np.array(variance)


@pytest.mark.parametrize("lam", [1.0, 0.9999, 0.99, 0.5])
def test_recursion_matches_the_literal_loop(lam):
    rng = np.random.default_rng(0)
    H, z = _problem(rng)
    prior_information = rng.uniform(0.5, 2.0, size=UNKNOWNS)
    weights = np.maximum(lam ** np.arange(1.0, SAMPLES + 1.0), 1e-3)
    S0 = rng.normal(size=(UNKNOWNS, UNKNOWNS))
    S0 = S0 @ S0.T  # carried from an earlier chunk: symmetric, positive semi-definite
    b0 = rng.normal(size=UNKNOWNS)
    probes = np.array([0, 15, BLOCK_SAMPLES - 1, BLOCK_SAMPLES, SAMPLES - 1], dtype=np.int64)
    S, b = S0.copy(), b0.copy()
    theta = np.empty((SAMPLES, UNKNOWNS))
    variance = np.empty((probes.size, UNKNOWNS))
    failed = information_recursion(H, z, lam, prior_information, weights, S, b, probes, theta, variance)
    S_ref, b_ref, theta_ref, variance_ref = _literal(H, z, lam, prior_information, weights, S0, b0)
    assert failed == NO_FAILURE
    np.testing.assert_allclose(S, S_ref, rtol=1e-12, atol=1e-9)  # sums of O(1e3) terms of O(1)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(theta, theta_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(variance, variance_ref[probes], rtol=1e-9, atol=1e-15)


def test_reports_the_first_sample_without_positive_definite_information():
    rng = np.random.default_rng(1)
    H, z = _problem(rng)
    bad = BLOCK_SAMPLES + 7
    H[bad, 0, 0] = np.nan  # NaN spreads into every later A_n
    theta = np.empty((SAMPLES, UNKNOWNS))
    variance = np.empty((0, UNKNOWNS))
    args = (1.0, np.ones(UNKNOWNS), np.ones(SAMPLES), np.zeros((UNKNOWNS, UNKNOWNS)), np.zeros(UNKNOWNS))
    assert information_recursion(H, z, *args, np.empty(0, dtype=np.int64), theta, variance) == bad


def test_indefinite_prior_fails_at_the_first_sample():
    H = np.zeros((10, 2, 3))  # no information from the data
    theta = np.empty((10, 3))
    failed = information_recursion(
        H, np.zeros((10, 2)), 1.0, -np.ones(3), np.ones(10), np.zeros((3, 3)), np.zeros(3),
        np.empty(0, dtype=np.int64), theta, np.empty((0, 3)),
    )
    assert failed == 0


def test_refuses_buffers_of_the_wrong_size():
    H = np.zeros((4, 2, 3))
    with pytest.raises(ValueError, match="theta"):
        _compiled(H, np.zeros((2, 4)), 1.0, np.ones(3), np.ones(4), np.zeros((3, 3)), np.zeros(3),
                  np.empty(0, dtype=np.int64), np.empty((3, 3)), np.empty((0, 3)), 4, 2, 3)
