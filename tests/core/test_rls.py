"""RLS bias removal (Section IV-C/IV-D, Eq. 32-36): regressors, engines, chunking, diagnostics."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core import rls, rls_diagnostics, rls_state
from plpipe.core.rls_settings import RlsEngine, RlsKernel, RlsMode
from plpipe.core.kinematics import Chain, encoder_resolution, forward_kinematics, position_jacobian, resolution_covariance
from plpipe.core.resolution import chain_joint_angles
from plpipe.errors import ConfigError, NumericalError

from tests.helpers.rls_kernels import IMPLEMENTATION_IDS, IMPLEMENTATIONS, forced_kernel

MANIPULATOR_R = encoder_resolution(1000, 4, 100)  # [rad] 9.0e-4 deg, Section IV-A
PL_R = encoder_resolution(300_000, 4, 1)  # [rad] 3.0e-4 deg, Section IV-A
PAPER_CHAINS = (  # Table I
    Chain("manipulator", (0.335, 0.4395, 0.25), (0.0, 0.0), 0.0, MANIPULATOR_R, 0.5, 0.0, -1),
    Chain("pl1", (0.246, 0.681, 0.223), (0.008, -0.025), 0.0, PL_R, 1.0, -1.751 + 1.571, -1),
    Chain("pl2", (0.538, 0.364, 0.248), (0.032, 0.0), 0.0, PL_R, 1.0, -1.563 + 1.571, -1),
)
COMMON_BASE_CHAINS = tuple(dataclasses.replace(chain, base_m=(0.0, 0.0)) for chain in PAPER_CHAINS)
JOINTS = (3, 3, 3)
LABELS = rls.unknown_labels([c.name for c in PAPER_CHAINS], JOINTS)
BIASES = ((1e-3, -2e-3, 5e-4), (-1e-3, 1e-3, 2e-3), (5e-4, 5e-4, -1e-3))  # [rad] true minus measured
PL_ONLY_BIASES = ((0.0, 0.0, 0.0),) + BIASES[1:]
PAPER_LAMBDA = 1.0 - 1e-6  # Eq. 36
P0 = 0.15  # [rad^2] Eq. 36
PINNED_P0 = 1e-14  # [rad^2] a reference trusted to ~1e-7 rad pins the common offset
LOOSE_P0 = 1e2  # [rad^2] a prior that does not shrink the weakest PL direction (Eq. 36's 0.15 does, on 4000 samples)
LAMBDAS = (1.0, 1.0 - 1e-6, 0.9999, 0.999)
KERNELS = tuple(RlsKernel)
AGREEMENT_RAD = 1e-10  # FAST vs FILTERPY (the requirement)


def poses(n: int, rng: np.random.Generator, still_from: int | None = None) -> tuple[np.ndarray, ...]:
    """Random poses in a box every paper chain reaches; constant from ``still_from`` on."""
    x = 0.47 + 0.05 * rng.uniform(-1, 1, n)  # [m]
    y = 0.10 + 0.05 * rng.uniform(-1, 1, n)  # [m]
    phi = -np.pi / 2 + 0.3 * rng.uniform(-1, 1, n)  # [rad]
    if still_from is not None:
        for value in (x, y, phi):
            value[still_from:] = value[still_from - 1]
    return x, y, phi


def measured_angles(chains, biases, pose) -> list[np.ndarray]:
    """Encoder readings: the true angles minus the bias, quantised to each chain's resolution."""
    angles = []
    for chain, bias in zip(chains, biases):
        sensed = chain_joint_angles(chain, *pose) - np.asarray(bias)
        angles.append(np.round(sensed / chain.resolution_rad) * chain.resolution_rad)
    return angles


def positions_of(chains, angles) -> list[np.ndarray]:
    """End-effector (x, y) of every chain at its angles, shape (n, 2) each."""
    return [np.stack(forward_kinematics(a, c.links_m, c.base_m, c.base_angle_rad)[:2], axis=-1) for c, a in zip(chains, angles)]


def regressors(chains, angles) -> tuple[np.ndarray, np.ndarray]:
    """H and z of Eq. 32 at the measured angles."""
    jacobians = [position_jacobian(a, c.links_m, c.base_angle_rad) for c, a in zip(chains, angles)]
    return rls.bias_regressors(jacobians, positions_of(chains, angles))


def synthetic(n: int, seed: int = 0, chains=PAPER_CHAINS, biases=BIASES, still_from=None):
    """(angles, H, z) of a seeded well-excited log."""
    angles = measured_angles(chains, biases, poses(n, np.random.default_rng(seed), still_from))
    return (angles, *regressors(chains, angles))


@pytest.fixture(scope="module")
def excited():
    """3000 random poses of the paper set-up with biases in every system."""
    return synthetic(3000)


def literal_rls(H, z, forgetting_factor, p0):
    """The issue's recursion transcribed literally (covariance form, explicit inverse)."""
    theta = np.zeros(H.shape[2])
    P = np.diag(p0)
    history, variances = [], []
    for Hn, zn in zip(H, z):
        K = P @ Hn.T @ np.linalg.inv(forgetting_factor * np.eye(Hn.shape[0]) + Hn @ P @ Hn.T)  # K_n
        theta = theta + K @ (zn - Hn @ theta)  # Theta_n
        P = (P - K @ Hn @ P) / forgetting_factor  # P_n
        history.append(theta)
        variances.append(np.diag(P))
    return np.array(history), P, np.array(variances)


def weighted_information(H, forgetting_factor):
    """S_N = sum_t lambda^(N-t) H_t^T H_t, directly."""
    weights = forgetting_factor ** np.arange(H.shape[0] - 1, -1, -1.0)
    return np.einsum("t,tri,trj->ij", weights, H, H)


# --- regressors (Eq. 32-33) ---------------------------------------------------------------


def test_regressors_two_systems_by_hand():
    J0 = np.array([[[1.0, 2.0], [3.0, 4.0]]])  # k0 = 2
    J1 = np.array([[[5.0, 6.0, 7.0], [8.0, 9.0, 10.0]]])  # k1 = 3
    H, z = rls.bias_regressors([J0, J1], [np.array([[1.0, 2.0]]), np.array([[4.0, 8.0]])])
    np.testing.assert_array_equal(H, [[[1, 2, -5, -6, -7], [3, 4, -8, -9, -10]]])
    np.testing.assert_array_equal(z, [[3.0, 6.0]])


def test_regressors_three_systems_by_hand():
    rng = np.random.default_rng(0)
    J = [rng.normal(size=(2, 2, k)) for k in (3, 2, 1)]
    x = [rng.normal(size=(2, 2)) for _ in range(3)]
    H, z = rls.bias_regressors(J, x)
    assert H.shape == (2, 4, 6) and z.shape == (2, 4)
    for n in range(2):  # Eq. 32: [[J0, -J1, 0], [J0, 0, -J2]]
        expected = np.block([[J[0][n], -J[1][n], np.zeros((2, 1))], [J[0][n], np.zeros((2, 2)), -J[2][n]]])
        np.testing.assert_array_equal(H[n], expected)
        np.testing.assert_array_equal(z[n], np.r_[x[1][n] - x[0][n], x[2][n] - x[0][n]])


def test_regressors_written_into_used_memory_are_the_fresh_ones_exactly():
    rng = np.random.default_rng(0)
    J = [rng.normal(size=(5, 2, k)) for k in (3, 2, 1)]
    x = [rng.normal(size=(5, 2)) for _ in range(3)]
    fresh, z = rls.bias_regressors(J, x)
    used = np.full((4, 6, 5), np.nan)  # what an earlier part left: nothing of it may remain, the zero blocks included
    H, z_out = rls.bias_regressors(J, x, out=used)
    assert np.shares_memory(H, used)
    np.testing.assert_array_equal(H, fresh)
    np.testing.assert_array_equal(z_out, z)
    for wrong in (np.zeros((4, 6, 4)), np.zeros((4, 6, 5), dtype=np.float32), np.zeros((4, 5, 6)).transpose(0, 2, 1)):
        with pytest.raises(NumericalError, match="out must be C-contiguous float64"):
            rls.bias_regressors(J, x, out=wrong)


def test_regressors_linearise_the_position_differences():
    # z(theta + d) - z(theta) = -H d to first order: H is the derivative of -z w.r.t. the biases
    angles, H, z = synthetic(5)
    step = 1e-7 * np.random.default_rng(1).normal(size=9)
    moved = [a + d for a, d in zip(angles, rls.split_unknowns(step, JOINTS))]
    _, z_moved = regressors(PAPER_CHAINS, moved)
    np.testing.assert_allclose(z_moved - z, -H @ step, rtol=0, atol=1e-13)  # second order: l |step|^2 ~ 1e-14 m


# --- engines ---------------------------------------------------------------------------------


@pytest.mark.parametrize("forgetting_factor", [1.0, 0.999])
def test_filterpy_engine_is_the_literal_recursion(excited, forgetting_factor):
    _, H, z = excited
    H, z = H[:1500], z[:1500]
    p0 = np.full(9, P0)
    expected, P, variances = literal_rls(H, z, forgetting_factor, p0)
    result = rls.rls_bias(H, z, forgetting_factor, p0, engine=RlsEngine.FILTERPY)
    np.testing.assert_allclose(result.bias, expected, rtol=0, atol=1e-12)  # [rad]
    np.testing.assert_allclose(result.state.covariance(), P, rtol=1e-8, atol=1e-14)  # [rad^2]
    count = np.arange(1, 1501)  # diag(P) is probed every GROWTH_PROBE_STRIDE samples, at trace block ends and at the end
    stride = rls_state.trace_stride_for(1500)
    probed = (count % rls.GROWTH_PROBE_STRIDE == 0) | (count % stride == 0) | (count == 1500)
    growth = np.where(probed, (variances / p0).max(axis=1), 0.0)
    diagnostics = result.diagnostics
    assert diagnostics.peak_variance_growth == pytest.approx(growth.max(), rel=1e-8)
    assert diagnostics.peak_variance_growth_sample == int(np.argmax(growth))
    assert diagnostics.peak_variance_growth_label == f"unknown{int(np.argmax(variances[np.argmax(growth)]))}"
    np.testing.assert_allclose(diagnostics.trace_variance_growth, np.maximum.reduceat(growth, np.arange(0, 1500, stride)), rtol=1e-8)


@pytest.mark.parametrize("kernel", KERNELS, ids=str)
@pytest.mark.parametrize("forgetting_factor", LAMBDAS)
def test_fast_engine_matches_filterpy(excited, forgetting_factor, kernel):
    _, H, z = excited
    p0 = np.full(9, P0)
    with forced_kernel(kernel):
        fast = rls.rls_bias(H, z, forgetting_factor, p0, engine=RlsEngine.FAST)
    reference = rls.rls_bias(H, z, forgetting_factor, p0, engine=RlsEngine.FILTERPY)
    assert np.abs(fast.bias - reference.bias).max() <= AGREEMENT_RAD
    np.testing.assert_allclose(fast.state.covariance(), reference.state.covariance(), rtol=1e-8, atol=1e-14)
    assert fast.diagnostics.peak_variance_growth == pytest.approx(reference.diagnostics.peak_variance_growth, rel=1e-8)
    assert fast.diagnostics.settled_after == reference.diagnostics.settled_after


def test_information_form_quantities(excited):
    # P_N^-1 = sum lambda^(N-t) H^T H + lambda^N P_0^-1 and Theta_N = P_N sum lambda^(N-t) H^T z
    _, H, z = excited
    forgetting_factor, n = 0.9999, H.shape[0]
    result = rls.rls_bias(H, z, forgetting_factor, np.full(9, P0))
    information = weighted_information(H, forgetting_factor) + forgetting_factor**n / P0 * np.eye(9)
    vector = np.einsum("t,tri,tr->i", forgetting_factor ** np.arange(n - 1, -1, -1.0), H, z)
    np.testing.assert_allclose(np.linalg.inv(result.state.covariance()), information, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(result.state.theta, np.linalg.solve(information, vector), rtol=0, atol=1e-11)


@pytest.mark.parametrize(("engine", "kernel"), IMPLEMENTATIONS, ids=IMPLEMENTATION_IDS)
def test_chunked_equals_one_piece(engine, kernel):
    n = 20_000 if engine is RlsEngine.FAST else 2_000  # FAST crosses its internal blocks
    _, H, z = synthetic(n, seed=3)
    with forced_kernel(kernel):
        whole = rls.rls_bias(H, z, 0.9999, np.full(9, P0), engine=engine, chunk_size=n)
        chunked = rls.rls_bias(H, z, 0.9999, np.full(9, P0), engine=engine, chunk_size=n // 7 + 3)
    np.testing.assert_allclose(chunked.bias, whole.bias, rtol=0, atol=1e-13)
    np.testing.assert_allclose(chunked.state.covariance(), whole.state.covariance(), rtol=1e-10, atol=0)
    assert chunked.diagnostics.trace_samples == whole.diagnostics.trace_samples
    assert chunked.diagnostics.settled_after == whole.diagnostics.settled_after
    assert chunked.diagnostics.peak_variance_growth == pytest.approx(whole.diagnostics.peak_variance_growth, rel=1e-10)


def test_empty_chunk_changes_nothing(excited):
    _, H, z = excited
    state, _ = rls.rls_update(rls_state.rls_initial_state(np.full(9, P0)), H[:100], z[:100], 1.0)
    same, history = rls.rls_update(state, H[:0], z[:0], 1.0)
    assert history.shape == (0, 9) and same is state


@settings(max_examples=15, deadline=None)
@given(cuts=st.lists(st.integers(1, 1199), min_size=1, max_size=5), forgetting_factor=st.sampled_from(LAMBDAS))
def test_any_chunking_gives_the_same_history(excited, cuts, forgetting_factor):
    _, H, z = excited
    H, z = H[:1200], z[:1200]
    p0 = np.full(9, P0)
    _, whole = rls.rls_update(rls_state.rls_initial_state(p0), H, z, forgetting_factor)
    state, pieces = rls_state.rls_initial_state(p0), []
    for start, stop in zip([0] + sorted(cuts), sorted(cuts) + [1200]):
        state, piece = rls.rls_update(state, H[start:stop], z[start:stop], forgetting_factor)
        pieces.append(piece)
    np.testing.assert_allclose(np.concatenate(pieces), whole, rtol=0, atol=1e-13)


@settings(max_examples=15, deadline=None)
@given(a=st.floats(-10, 10), b=st.floats(-10, 10), forgetting_factor=st.sampled_from(LAMBDAS), engine=st.sampled_from(tuple(RlsEngine)))
def test_estimate_is_linear_in_the_position_differences(excited, a, b, forgetting_factor, engine):
    # Theta_0 = 0 and a fixed H: Theta(a z1 + b z2) = a Theta(z1) + b Theta(z2)
    _, H, z = excited
    H, z1 = H[:300], z[:300]
    z2 = np.random.default_rng(2).normal(scale=1e-3, size=z1.shape)
    p0 = np.full(9, P0)
    theta = [rls.rls_bias(H, zz, forgetting_factor, p0, engine=engine).bias for zz in (z1, z2, a * z1 + b * z2)]
    np.testing.assert_allclose(theta[2], a * theta[0] + b * theta[1], rtol=0, atol=1e-11 * (1 + abs(a) + abs(b)))


def test_order_of_the_other_systems_does_not_matter(excited):
    _, H, z = excited
    swapped = synthetic(3000, chains=PAPER_CHAINS[::2] + PAPER_CHAINS[1:2], biases=BIASES[::2] + BIASES[1:2])
    theta = rls.rls_bias(H, z, PAPER_LAMBDA, np.full(9, P0)).bias
    theta_swapped = rls.rls_bias(swapped[1], swapped[2], PAPER_LAMBDA, np.full(9, P0)).bias
    np.testing.assert_allclose(theta_swapped, theta[:, [0, 1, 2, 6, 7, 8, 3, 4, 5]], rtol=0, atol=1e-12)


# --- recovery of injected biases (Eq. 35) ---------------------------------------------------


def test_recovers_injected_biases_and_the_systems_agree():
    angles, H, z = synthetic(4000, seed=5, biases=PL_ONLY_BIASES)
    prior = rls.prior_variances([PINNED_P0, LOOSE_P0, LOOSE_P0], JOINTS)  # pins the common offset to the manipulator
    result = rls.rls_bias(H, z, PAPER_LAMBDA, prior, mode=RlsMode.OFFLINE, labels=LABELS)
    # Eq. 32 neglects the second order (l |bias|^2 ~ 2e-6 m): divided by |J| ~ 0.5 m/rad and amplified ~30x in
    # the weakest PL direction (information 1e-3 of the largest) it leaves ~4e-6 rad; quantisation adds ~1e-7
    np.testing.assert_allclose(result.state.theta, np.ravel(PL_ONLY_BIASES), rtol=0, atol=1e-5)
    weak = result.diagnostics.weak_directions  # only the directions the pinned manipulator holds
    assert weak and all(d.held_by_prior and d.prior_information > 1e12 for d in weak)
    assert not any("bias direction" in w for w in result.diagnostics.warnings)
    corrected = [a + d for a, d in zip(angles, rls.split_unknowns(result.bias, JOINTS))]
    xy = positions_of(PAPER_CHAINS, corrected)
    spread = []
    for chain, a in zip(PAPER_CHAINS, corrected):
        sxx, _, syy = resolution_covariance(position_jacobian(a, chain.links_m, chain.base_angle_rad), chain.resolution_rad)
        spread.append(np.sqrt(np.stack([sxx, syy], axis=-1)))  # 1-sigma resolution in x and y [m]
    for i in (1, 2):  # quantisation moves a chain by at most sqrt(3)/2 of its resolution
        assert np.all(np.abs(xy[i] - xy[0]) <= spread[0] + spread[i])


def test_online_mode_converges_to_the_same_agreement():
    angles, H, z = synthetic(4000, seed=6, biases=PL_ONLY_BIASES)
    result = rls.rls_bias(H, z, PAPER_LAMBDA, rls.prior_variances([PINNED_P0, LOOSE_P0, LOOSE_P0], JOINTS))
    online = result.bias
    late = slice(2000, None)  # Theta_n after half the log: twice the final tolerance of the test above
    np.testing.assert_allclose(online[late], np.broadcast_to(np.ravel(PL_ONLY_BIASES), online[late].shape), rtol=0, atol=2e-5)


@pytest.mark.parametrize("chunk_size", [3000, 701])
def test_offline_mode_corrects_every_sample_with_the_final_estimate(excited, chunk_size):
    _, H, z = excited
    p0 = np.full(9, P0)
    online = rls.rls_bias(H, z, 0.9999, p0, mode=RlsMode.ONLINE, chunk_size=chunk_size)
    offline = rls.rls_bias(H, z, 0.9999, p0, mode=RlsMode.OFFLINE, chunk_size=chunk_size)
    np.testing.assert_array_equal(offline.bias, np.tile(online.bias[-1], (H.shape[0], 1)))
    np.testing.assert_array_equal(offline.state.theta, online.state.theta)
    assert offline.diagnostics == online.diagnostics  # the same recursion, only the correction differs
    assert not np.allclose(online.bias[0], online.bias[-1])


def test_the_driver_hands_back_each_block_with_its_bias(excited):
    # blocks of uneven length, each block's regressors in pieces of uneven length
    _, H, z = excited
    edges = [0, 5, 1000, 1001, 2999, 3000]
    blocks = [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]
    calls = []

    def pieces(block):
        middle = (block.start + block.stop) // 2
        return [(H[block.start : middle], z[block.start : middle]), (H[middle : block.stop], z[middle : block.stop])]

    def log():
        calls.append(len(calls))
        return iter(blocks)

    whole = rls.rls_bias(H, z, 0.999, np.full(9, P0))
    for mode, passes in ((RlsMode.ONLINE, 1), (RlsMode.OFFLINE, 2)):
        calls.clear()
        stream = rls.RlsStream(log, pieces, 0.999, np.full(9, P0), mode, RlsEngine.FAST, H.shape[0])
        handed = list(stream)
        assert [block for block, _ in handed] == blocks and len(calls) == passes
        expected = [whole.bias[block] if mode is RlsMode.ONLINE else whole.state.theta for block in blocks]
        for (_, bias), wanted in zip(handed, expected):
            np.testing.assert_allclose(bias, wanted, rtol=0, atol=1e-13)
            if mode is RlsMode.ONLINE:  # each unknown's column contiguous, as Eq. 35 and the table read it
                assert bias.flags.f_contiguous and bias.shape == (wanted.shape[0], 9)
        assert stream.state.samples == H.shape[0]
        diagnostics = stream.diagnostics()
        assert diagnostics.trace_samples == whole.diagnostics.trace_samples
        np.testing.assert_allclose(diagnostics.information_eigenvalues, whole.diagnostics.information_eigenvalues, rtol=1e-10)


def test_the_driver_wants_its_enums():
    with pytest.raises(TypeError, match="RlsMode"):
        rls.RlsStream(list, list, 1.0, np.ones(2), "offline", RlsEngine.FAST, 10)
    with pytest.raises(TypeError, match="RlsEngine"):
        rls.rls_bias(np.ones((4, 2, 2)), np.ones((4, 2)), 1.0, np.ones(2), engine="fast")


# --- excitation diagnostics ----------------------------------------------------------------


def test_common_offset_is_unobservable_with_a_common_base():
    # with every base at the origin, turning all first joints by the same angle rotates every chain's
    # end-effector identically about it: Eq. 32 sees it only through the chains' disagreement (second order)
    _, H, z = synthetic(3000, chains=COMMON_BASE_CHAINS)
    result = rls.rls_bias(H, z, PAPER_LAMBDA, np.full(9, P0), labels=LABELS)
    weakest = result.diagnostics.weak_directions[0]
    assert weakest.unobservable and weakest.relative <= rls_diagnostics.UNOBSERVABLE_RATIO and not weakest.held_by_prior
    common = np.zeros(9)
    common[[0, 3, 6]] = 1 / np.sqrt(3)
    assert np.dot(weakest.components, common) > 0.9999  # within ~1 deg of the common offset
    assert result.diagnostics.condition_number == pytest.approx(np.linalg.cond(weighted_information(H, PAPER_LAMBDA)), rel=1e-4)
    assert result.diagnostics.condition_number > 1 / rls_diagnostics.UNOBSERVABLE_RATIO
    assert any(w.startswith("unobservable bias direction") and "manipulator_bias1" in w for w in result.diagnostics.warnings)


def test_paper_set_up_reports_the_common_offset_as_weak(excited):
    _, H, z = excited
    result = rls.rls_bias(H, z, PAPER_LAMBDA, np.full(9, P0), labels=LABELS)
    diagnostics = result.diagnostics
    np.testing.assert_allclose(diagnostics.information_eigenvalues, np.linalg.eigvalsh(weighted_information(H, PAPER_LAMBDA)), rtol=1e-9, atol=1e-9)
    eig = np.linalg.eigvalsh(weighted_information(H, PAPER_LAMBDA))
    assert diagnostics.condition_number == pytest.approx(eig[-1] / eig[0], rel=1e-6)
    weakest = diagnostics.weak_directions[0]
    assert not weakest.unobservable and weakest.relative < rls_diagnostics.WEAK_DIRECTION_RATIO
    largest = {LABELS[j] for j in np.argsort(np.abs(weakest.components))[-3:]}
    assert largest == {"manipulator_bias1", "pl1_bias1", "pl2_bias1"}  # the bases are only ~3 cm apart
    with_prior = weighted_information(H, PAPER_LAMBDA) + PAPER_LAMBDA**3000 / P0 * np.eye(9)
    assert diagnostics.condition_number_with_prior == pytest.approx(np.linalg.cond(with_prior), rel=1e-6)
    assert diagnostics.condition_number_with_prior < diagnostics.condition_number


# --- wind-up -------------------------------------------------------------------------------


WINDUP_LAMBDA = 0.999


@pytest.fixture(scope="module")
def windup():
    """1500 random poses, then the robot stands still for 18500 samples: (H, z, result per (engine, kernel))."""
    _, H, z = synthetic(20_000, seed=7, still_from=1500)
    results = {}
    for engine, kernel in IMPLEMENTATIONS:
        with forced_kernel(kernel):
            results[engine, kernel] = rls.rls_bias(H, z, WINDUP_LAMBDA, np.full(9, P0), engine=engine, labels=LABELS)
    return H, z, results


@pytest.mark.parametrize("implementation", IMPLEMENTATIONS, ids=IMPLEMENTATION_IDS)
def test_windup_is_bounded_and_warned(windup, implementation):
    # lambda^n erases the prior in the 5 directions the still posture does not excite
    forgetting_factor = WINDUP_LAMBDA
    H, z, results = windup
    result = results[implementation]
    diagnostics = result.diagnostics
    assert diagnostics.windup and diagnostics.peak_variance_growth > rls_diagnostics.WINDUP_GROWTH
    assert any("covariance wind-up" in w for w in diagnostics.warnings)
    # the floor: first sample j with lambda^(j+1) < 1 / COVARIANCE_CAP
    assert diagnostics.prior_floor_sample == math.floor(math.log(1 / rls_state.COVARIANCE_CAP) / math.log(forgetting_factor))
    assert np.all(np.isfinite(result.bias)) and np.all(np.isfinite(result.state.covariance()))
    scaled = result.state.covariance() / np.sqrt(np.outer(np.full(9, P0), np.full(9, P0)))
    assert np.linalg.eigvalsh(scaled).max() <= rls_state.COVARIANCE_CAP * (1 + 1e-6)
    assert diagnostics.final_covariance_growth == pytest.approx(np.linalg.eigvalsh(scaled).max(), rel=1e-6)
    # the excited directions keep the chains consistent at the still posture
    assert np.abs(z[-1] - H[-1] @ result.state.theta).max() < 1e-5  # [m], PL/manipulator resolution scale


@pytest.mark.parametrize("kernel", KERNELS, ids=str)
def test_windup_engines_agree(windup, kernel):
    fast, reference = windup[2][RlsEngine.FAST, kernel], windup[2][RlsEngine.FILTERPY, None]
    # P reaches 1e6 P0 in 5 directions: the covariance-form reference loses digits there
    np.testing.assert_allclose(fast.bias, reference.bias, rtol=0, atol=1e-8)
    assert fast.diagnostics.peak_variance_growth == pytest.approx(reference.diagnostics.peak_variance_growth, rel=1e-4)


def test_no_overflow_where_exact_rls_would():
    # lambda^-n overflows after 709 / (1 - lambda) = 7090 samples at lambda = 0.9
    _, H, z = synthetic(8000, seed=8, still_from=200)
    result = rls.rls_bias(H, z, 0.9, np.full(9, P0))
    assert np.all(np.isfinite(result.bias)) and result.diagnostics.windup
    assert result.diagnostics.peak_variance_growth <= rls_state.COVARIANCE_CAP * (1 + 1e-6)
    assert json.dumps(result.diagnostics.to_dict(), allow_nan=False)


def test_no_windup_without_forgetting(excited):
    _, H, z = excited
    diagnostics = rls.rls_bias(H, z, 1.0, np.full(9, P0)).diagnostics
    assert not diagnostics.windup and diagnostics.prior_floor_sample is None
    assert diagnostics.peak_variance_growth <= 1.0  # lambda = 1: information only grows
    assert not any("wind-up" in w for w in diagnostics.warnings)


# --- convergence trace and export ------------------------------------------------------------


def test_convergence_trace_and_settling(excited):
    _, H, z = excited
    tolerance = 2e-5
    result = rls.rls_bias(H, z, PAPER_LAMBDA, np.full(9, P0), convergence_tolerance=tolerance)
    diagnostics, history = result.diagnostics, result.bias
    stride = rls_state.trace_stride_for(3000)
    assert diagnostics.trace_samples == tuple(range(stride - 1, 3000, stride))
    np.testing.assert_array_equal(diagnostics.trace_theta, history[list(diagnostics.trace_samples)])
    for j in range(9):  # brute force: the block after the last sample outside the band
        outside = np.flatnonzero(np.abs(history[:, j] - history[-1, j]) > tolerance)
        expected = 0 if outside.size == 0 else min((outside[-1] // stride + 1) * stride, 3000)
        assert diagnostics.settled_after[j] == expected


def test_diagnostics_to_dict_is_plain_json(excited):
    _, H, z = excited
    diagnostics = rls.rls_bias(H, z, 0.999, np.full(9, P0), labels=LABELS).diagnostics
    plain = diagnostics.to_dict()
    assert json.loads(json.dumps(plain, allow_nan=False)) == plain
    assert plain["labels"][0] == "manipulator_bias1" and plain["samples"] == 3000
    assert isinstance(plain["weak_directions"][0]["components"], list)
    assert len(plain["trace_theta"]) == len(plain["trace_samples"]) == len(plain["trace_variance_growth"])


def test_helpers_lay_out_the_unknowns():
    assert rls.unknown_labels(["m", "pl1"], [2, 1]) == ("m_bias1", "m_bias2", "pl1_bias1")
    np.testing.assert_array_equal(rls.prior_variances([1e-6, 0.15], [2, 1]), [1e-6, 1e-6, 0.15])
    parts = rls.split_unknowns(np.arange(6.0).reshape(2, 3), [2, 1])
    np.testing.assert_array_equal(parts[0], [[0, 1], [3, 4]])
    np.testing.assert_array_equal(parts[1], [[2], [5]])


# --- bad input -------------------------------------------------------------------------------


@settings(max_examples=20, deadline=None)
@given(sample=st.integers(0, 299), row=st.integers(0, 3), column=st.integers(0, 8),
       value=st.sampled_from([math.nan, math.inf, -math.inf]), implementation=st.sampled_from(IMPLEMENTATIONS))
def test_non_finite_regressor_names_its_sample(excited, sample, row, column, value, implementation):
    _, H, z = excited
    H = H[:300].copy()
    H[sample, row, column] = value
    engine, kernel = implementation
    with forced_kernel(kernel), pytest.raises(NumericalError, match="H is not finite") as error:
        rls.rls_bias(H, z[:300], 0.999, np.full(9, P0), engine=engine)
    assert error.value.where == f"sample {sample}"


@settings(max_examples=20, deadline=None)
@given(sample=st.integers(0, 299), value=st.sampled_from([math.nan, math.inf]))
def test_non_finite_position_difference_names_its_sample(excited, sample, value):
    _, H, z = excited
    z = z[:300].copy()
    z[sample, 1] = value
    with pytest.raises(NumericalError, match="z is not finite") as error:
        rls.rls_bias(H[:300], z, 1.0, np.full(9, P0))
    assert error.value.where == f"sample {sample}"


@settings(max_examples=25, deadline=None)
@given(shape_h=st.lists(st.integers(0, 5), min_size=1, max_size=4), shape_z=st.lists(st.integers(0, 5), min_size=1, max_size=3))
def test_wrong_shapes_are_numerical_errors(shape_h, shape_z):
    H, z = np.zeros(shape_h), np.zeros(shape_z)
    valid = len(shape_h) == 3 and shape_h[0] > 0 and shape_h[1] > 0 and shape_h[2] == 4 and list(shape_z) == shape_h[:2]
    if valid:  # a well-formed problem is accepted (and gives Theta = 0 for z = 0)
        np.testing.assert_array_equal(rls.rls_bias(H, z, 1.0, np.full(4, P0)).state.theta, 0.0)
    else:
        with pytest.raises(NumericalError):
            rls.rls_bias(H, z, 1.0, np.full(4, P0))


@settings(max_examples=20, deadline=None)
@given(p0=st.lists(st.one_of(st.floats(max_value=0.0), st.just(math.nan), st.just(math.inf)), min_size=1, max_size=3))
def test_bad_prior_variance(p0):
    with pytest.raises(ConfigError, match="finite and positive"):
        rls_state.rls_initial_state(np.r_[np.full(2, P0), p0])


@settings(max_examples=20, deadline=None)
@given(n=st.lists(st.integers(1, 4), min_size=2, max_size=3), k=st.integers(1, 3))
def test_regressors_reject_mismatched_systems(n, k):
    jacobians = [np.zeros((count, 2, k)) for count in n]
    positions = [np.zeros((count, 2)) for count in n]
    if len(set(n)) == 1:
        assert rls.bias_regressors(jacobians, positions)[0].shape == (n[0], 2 * (len(n) - 1), k * len(n))
    else:
        with pytest.raises(NumericalError, match="expected a Jacobian"):
            rls.bias_regressors(jacobians, positions)


def test_regressors_need_two_systems_and_finite_values():
    with pytest.raises(NumericalError, match="at least 2 systems"):
        rls.bias_regressors([np.zeros((1, 2, 3))], [np.zeros((1, 2))])
    with pytest.raises(NumericalError, match="system 1 position is not finite") as error:
        rls.bias_regressors([np.zeros((3, 2, 3))] * 2, [np.zeros((3, 2)), np.array([[0, 0], [0, np.nan], [0, 0]])])
    assert error.value.where == "sample 1"


def test_bad_engine_and_settings():
    _, H, z = synthetic(20)
    with pytest.raises(ConfigError, match="finite and positive"):
        rls.rls_bias(H, z, 1.0, ["a"] * 9)
    with pytest.raises(ConfigError, match="chunk size"):
        rls.rls_bias(H, z, 1.0, np.full(9, P0), chunk_size=0)
    with pytest.raises(ConfigError, match="finite and positive"):
        rls.rls_bias(H, z, 1.0, np.full(9, P0), convergence_tolerance=-1.0)
    with pytest.raises(NumericalError, match="no samples"):
        rls.rls_bias(H[:0], z[:0], 1.0, np.full(9, P0))


def test_final_variance_is_the_diagonal_of_the_literal_covariance(excited):
    _, H, z = excited
    diagnostics = rls.rls_bias(H, z, PAPER_LAMBDA, np.full(9, P0), engine=rls.RlsEngine.FILTERPY).diagnostics
    _, covariance, _ = literal_rls(H, z, PAPER_LAMBDA, np.full(9, P0))
    np.testing.assert_allclose(diagnostics.final_variance, np.diag(covariance), rtol=1e-6)
    assert max(diagnostics.final_variance) < P0  # excited data: every variance shrank below its prior
