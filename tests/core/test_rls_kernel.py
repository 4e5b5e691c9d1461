"""The information-form recursion of the fast engine: both kernels (plpipe/core/_rls_kernel.c and its numpy
fallback) against a literal numpy loop and against each other; the choice of kernel."""

import numpy as np
import pytest
from plpipe.core import rls_kernel
from plpipe.core.rls_kernel import KERNEL_VARIABLE, NO_FAILURE, numpy_recursion, selected_kernel
from plpipe.core.rls_settings import RlsKernel
from plpipe.errors import ConfigError

from tests.helpers.extensions import not_installed
from tests.helpers.rls_kernels import forced_kernel

_rls_kernel = pytest.importorskip("plpipe.core._rls_kernel", reason="the compiled kernel is not installed")
BLOCK_SAMPLES = _rls_kernel.BLOCK_SAMPLES  # the C kernel's blocks
SAMPLES = 2 * BLOCK_SAMPLES + 300  # three blocks, the last one partial
UNKNOWNS = 5
ROWS = 4
KERNELS = {RlsKernel.COMPILED: rls_kernel._compiled(_rls_kernel), RlsKernel.NUMPY: numpy_recursion}
AGREEMENT = 1e-12  # [1] relative: the two kernels give the same numbers


def samples_last(run):
    """A kernel called on H (m, q, p), z (m, q) and theta (m, p), passing them samples last as it works on them."""

    def information_recursion(H, z, forgetting_factor, prior_information, weights, S, b, probes, theta, variance):
        history = np.empty(theta.shape[::-1])
        failed = run(
            np.ascontiguousarray(H.transpose(1, 2, 0)), np.ascontiguousarray(z.T), forgetting_factor, prior_information,
            weights, S, b, probes, history, variance,
        )
        theta[...] = history.T
        return failed

    return information_recursion


@pytest.fixture(params=list(KERNELS), ids=str)
def kernel(request):
    """Each kernel in turn."""
    return samples_last(KERNELS[request.param])


def _problem(rng):
    H = rng.normal(size=(SAMPLES, ROWS, UNKNOWNS))
    H[:, :2, 3:] = 0.0  # columns that share no row with the first two rows (the structure of Eq. 32)
    z = rng.normal(size=(SAMPLES, ROWS))
    return H, z


def _literal(H, z, forgetting_factor, prior_information, weights, S, b):
    """Theta_n = (S_n + w_n P_0^-1)^-1 b_n and diag(P_n), sample by sample with numpy."""
    theta, variance = [], []
    for n in range(H.shape[0]):
        S = forgetting_factor * S + H[n].T @ H[n]  # S_n = lambda S_{n-1} + H_n^T H_n
        b = forgetting_factor * b + H[n].T @ z[n]  # b_n = lambda b_{n-1} + H_n^T z_n
        A = S + np.diag(weights[n] * prior_information)
        theta.append(np.linalg.solve(A, b))
        variance.append(np.diag(np.linalg.inv(A)))
    return S, b, np.array(theta), np.array(variance)


def _inputs(rng, forgetting_factor):
    """Prior information, prior weights, S and b carried from an earlier chunk, and probes."""
    prior_information = rng.uniform(0.5, 2.0, size=UNKNOWNS)
    weights = np.maximum(forgetting_factor ** np.arange(1.0, SAMPLES + 1.0), 1e-3)
    S0 = rng.normal(size=(UNKNOWNS, UNKNOWNS))
    S0 = S0 @ S0.T  # symmetric, positive semi-definite
    b0 = rng.normal(size=UNKNOWNS)
    probes = np.array([0, 15, BLOCK_SAMPLES - 1, BLOCK_SAMPLES, SAMPLES - 1], dtype=np.int64)
    return prior_information, weights, S0, b0, probes


def _run(kernel, H, z, forgetting_factor, prior_information, weights, S0, b0, probes):
    """(failed, S, b, theta, variance) of one kernel call; S0 and b0 are left as they were."""
    S, b = S0.copy(), b0.copy()
    theta = np.empty((H.shape[0], H.shape[2]))
    variance = np.empty((probes.size, H.shape[2]))
    failed = kernel(H, z, forgetting_factor, prior_information, weights, S, b, probes, theta, variance)
    return failed, S, b, theta, variance


@pytest.mark.parametrize("forgetting_factor", [1.0, 0.9999, 0.99, 0.5])
def test_recursion_matches_the_literal_loop(kernel, forgetting_factor):
    rng = np.random.default_rng(0)
    H, z = _problem(rng)
    prior_information, weights, S0, b0, probes = _inputs(rng, forgetting_factor)
    failed, S, b, theta, variance = _run(kernel, H, z, forgetting_factor, prior_information, weights, S0, b0, probes)
    S_ref, b_ref, theta_ref, variance_ref = _literal(H, z, forgetting_factor, prior_information, weights, S0, b0)
    assert failed == NO_FAILURE
    np.testing.assert_allclose(S, S_ref, rtol=1e-12, atol=1e-9)  # sums of O(1e3) terms of O(1)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(theta, theta_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(variance, variance_ref[probes], rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("forgetting_factor", [1.0, 0.999, 0.5])
def test_many_rows_and_unknowns_match_the_literal_loop(kernel, forgetting_factor):
    """More rows than are summed in a register, more unknowns than one pass of subtractions, an odd number of
    samples and probes that do not fill the vector lanes."""
    rng = np.random.default_rng(8)
    samples, rows, unknowns = 2 * BLOCK_SAMPLES + 37, 7, 11
    H, z = rng.normal(size=(samples, rows, unknowns)), rng.normal(size=(samples, rows))
    H[:, 5] = 0.0  # a row that is zero throughout
    prior_information = rng.uniform(0.5, 2.0, size=unknowns)
    weights = np.maximum(forgetting_factor ** np.arange(1.0, samples + 1.0), 1e-3)
    S0 = rng.normal(size=(unknowns, unknowns))
    S0, b0 = S0 @ S0.T, rng.normal(size=unknowns)
    probes = np.array([0, 1, 2, 3, 4, BLOCK_SAMPLES + 1, samples - 1], dtype=np.int64)
    failed, S, b, theta, variance = _run(kernel, H, z, forgetting_factor, prior_information, weights, S0, b0, probes)
    S_ref, b_ref, theta_ref, variance_ref = _literal(H, z, forgetting_factor, prior_information, weights, S0, b0)
    assert failed == NO_FAILURE
    np.testing.assert_allclose(S, S_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(theta, theta_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(variance, variance_ref[probes], rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("forgetting_factor", [1.0, 1.0 - 1e-6, 0.9999, 0.999, 0.99, 0.7, 0.5, 0.1])
def test_the_kernels_give_the_same_numbers(forgetting_factor):
    # stretches of the scaled sums: one for the whole call (lambda near 1), some hundreds, one per sample (lambda <= 0.5)
    rng = np.random.default_rng(3)
    H, z = _problem(rng)
    H[SAMPLES // 2 :] *= 1e-3  # a weakly excited second half: P grows (wind-up)
    inputs = _inputs(rng, forgetting_factor)
    compiled = _run(samples_last(KERNELS[RlsKernel.COMPILED]), H, z, forgetting_factor, *inputs)
    fallback = _run(samples_last(KERNELS[RlsKernel.NUMPY]), H, z, forgetting_factor, *inputs)
    assert compiled[0] == fallback[0] == NO_FAILURE
    for ours, theirs in zip(fallback[1:], compiled[1:]):
        np.testing.assert_allclose(ours, theirs, rtol=AGREEMENT, atol=AGREEMENT * np.abs(theirs).max())


@pytest.mark.parametrize("kernel_name", list(KERNELS), ids=str)
def test_kernels_leave_the_state_alone_without_samples(kernel_name):
    S, b = np.eye(3), np.ones(3)
    args = (np.zeros((2, 3, 0)), np.zeros((2, 0)), 0.5, np.ones(3), np.zeros(0), S, b, np.empty(0, dtype=np.int64))
    assert KERNELS[kernel_name](*args, np.empty((3, 0)), np.empty((0, 3))) == NO_FAILURE
    np.testing.assert_array_equal(S, np.eye(3))
    np.testing.assert_array_equal(b, np.ones(3))


def test_reports_the_first_sample_without_positive_definite_information(kernel):
    rng = np.random.default_rng(1)
    H, z = _problem(rng)
    bad = BLOCK_SAMPLES + 7
    H[bad, 0, 0] = np.nan  # NaN spreads into every later A_n
    theta = np.empty((SAMPLES, UNKNOWNS))
    variance = np.empty((0, UNKNOWNS))
    args = (1.0, np.ones(UNKNOWNS), np.ones(SAMPLES), np.zeros((UNKNOWNS, UNKNOWNS)), np.zeros(UNKNOWNS))
    assert kernel(H, z, *args, np.empty(0, dtype=np.int64), theta, variance) == bad


def test_indefinite_prior_fails_at_the_first_sample(kernel):
    H = np.zeros((10, 2, 3))  # no information from the data
    theta = np.empty((10, 3))
    failed = kernel(
        H, np.zeros((10, 2)), 1.0, -np.ones(3), np.ones(10), np.zeros((3, 3)), np.zeros(3),
        np.empty(0, dtype=np.int64), theta, np.empty((0, 3)),
    )
    assert failed == 0


def _powers(forgetting_factor, samples):
    """The C kernel's table of lambda^s and lambda^-s for `samples` samples."""
    table = np.empty((2, samples))
    _rls_kernel.stretch_powers(forgetting_factor, table)
    return table


def _compiled_call(H, z, theta, weights=None, powers=None, forgetting_factor=1.0):
    """The C kernel on H (q, p, m), z (q, m) and theta (p, m) with no prior, state or probes."""
    p, m = theta.shape
    weights = np.ones(m) if weights is None else weights
    powers = _powers(forgetting_factor, m) if powers is None else powers
    return _rls_kernel.information_recursion(H, z, forgetting_factor, np.ones(p), weights, np.zeros((p, p)), np.zeros(p),
                                             np.empty(0, dtype=np.int64), theta, np.empty((0, p)), powers)


@pytest.mark.parametrize(("forgetting_factor", "samples", "stretch"), [
    (1.0, 700, 700),  # one stretch of all samples
    (0.99, 700, 68),  # floor(ln 2 / -ln 0.99)
    (0.5, 700, 1),
    (0.99, 50, 50),  # shorter than a stretch
    (0.99, 0, 0),
])
def test_the_powers_table_covers_a_stretch_or_the_samples(forgetting_factor, samples, stretch):
    assert _rls_kernel.stretch_samples(forgetting_factor, samples) == stretch
    table = _powers(forgetting_factor, 5)
    np.testing.assert_array_equal(table[0], [forgetting_factor**s for s in range(5)])
    np.testing.assert_array_equal(table[1], [1.0 / forgetting_factor**s for s in range(5)])


def test_the_powers_table_has_two_rows():
    with pytest.raises(ValueError, match="^table: expected 2 rows"):
        _rls_kernel.stretch_powers(0.99, np.empty(3))


def test_compiled_kernel_refuses_more_unknowns_than_it_holds():
    unknowns = 65  # MAX_UNKNOWNS + 1
    with pytest.raises(ValueError, match="1 <= p <= 64 unknowns"):
        _compiled_call(np.zeros((1, unknowns, 3)), np.zeros((1, 3)), np.zeros((unknowns, 3)))


def test_compiled_kernel_refuses_a_short_powers_table():
    H, z, theta = np.zeros((2, 3, 200)), np.zeros((2, 200)), np.zeros((3, 200))
    with pytest.raises(ValueError, match="^powers: expected at least 68 samples, got 67"):
        _compiled_call(H, z, theta, powers=_powers(0.99, 67), forgetting_factor=0.99)
    assert _compiled_call(H, z, theta, powers=_powers(0.99, 68), forgetting_factor=0.99) == NO_FAILURE


def test_the_powers_tables_are_kept_for_the_next_blocks(monkeypatch):
    """The wrapper computes a forgetting factor's table once, lengthens it when a call needs more, and keeps a few."""
    filled = []
    stretch_powers = _rls_kernel.stretch_powers
    monkeypatch.setattr(_rls_kernel, "stretch_powers", lambda factor, table: (filled.append((factor, table.shape[1])), stretch_powers(factor, table)))
    run = rls_kernel._compiled(_rls_kernel)
    rng = np.random.default_rng(5)
    calls = [(0.99, 30), (0.99, 20), (0.99, 60), (0.9, 10), (0.99, 60), *((factor, 5) for factor in (0.95, 0.93, 0.92, 0.91)), (0.99, 5)]
    for factor, samples in calls:
        H, z = rng.normal(size=(samples, ROWS, UNKNOWNS)), rng.normal(size=(samples, ROWS))
        prior_information, _, S, b, _ = _inputs(rng, factor)
        _run(samples_last(run), H, z, factor, prior_information, np.ones(samples), S, b, np.empty(0, dtype=np.int64))
    assert filled == [(0.99, 30), (0.99, 60), (0.9, 6), (0.95, 5), (0.93, 5), (0.92, 5), (0.91, 5), (0.99, 5)]  # 0.99 dropped by the fourth new one


def test_one_wrapper_serves_threads_with_other_forgetting_factors():
    """Threads sharing the wrapper (and its tables of powers) get what each gets alone."""
    from concurrent.futures import ThreadPoolExecutor

    run = rls_kernel._compiled(_rls_kernel)
    rng = np.random.default_rng(6)
    jobs = []
    for index in range(24):
        factor, samples = (0.99, 0.95, 0.9, 0.8, 0.7, 0.6)[index % 6], 200 + 37 * index
        H, z = rng.normal(size=(samples, ROWS, UNKNOWNS)), rng.normal(size=(samples, ROWS))
        prior_information, _, S, b, _ = _inputs(rng, factor)
        jobs.append((H, z, factor, prior_information, np.ones(samples), S, b, np.empty(0, dtype=np.int64)))
    alone = [_run(samples_last(rls_kernel._compiled(_rls_kernel)), *job) for job in jobs]
    with ThreadPoolExecutor(max_workers=4) as pool:
        shared = list(pool.map(lambda job: _run(samples_last(run), *job), jobs))
    for one, other in zip(alone, shared):
        for a, b in zip(one, other):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(("shapes", "name"), [
    (((2, 3, 4), (2, 4), (3, 3)), "theta"),
    (((2, 3, 4), (2, 5), (3, 4)), "z"),
    (((2, 3), (2, 4), (3, 4)), "H"),
])
def test_compiled_kernel_refuses_arrays_of_the_wrong_shape(shapes, name):
    H, z, theta = (np.zeros(shape) for shape in shapes)
    with pytest.raises(ValueError, match=f"^{name}: expected a float64 array"):
        _compiled_call(H, z, theta)


def test_compiled_kernel_refuses_weights_of_the_wrong_size():
    with pytest.raises(ValueError, match="^weights: expected 4 items"):
        _compiled_call(np.zeros((2, 3, 4)), np.zeros((2, 4)), np.zeros((3, 4)), weights=np.ones(5))


@pytest.mark.parametrize("name", ["H", "z", "theta"])
def test_compiled_kernel_refuses_samples_apart_in_memory(name):
    arrays = {"H": np.zeros((2, 3, 4)), "z": np.zeros((2, 4)), "theta": np.zeros((3, 4))}
    arrays[name] = np.zeros(arrays[name].shape[::-1]).T  # samples (last axis) not adjacent
    with pytest.raises(ValueError, match=f"^{name}: the samples"):
        _compiled_call(arrays["H"], arrays["z"], arrays["theta"])


@pytest.mark.parametrize("kernel_name", list(KERNELS), ids=str)
def test_strided_views_give_the_numbers_of_contiguous_arrays(kernel_name):
    """H, z and theta as views into larger arrays (rows apart, samples adjacent) are read and written in place."""
    rng = np.random.default_rng(11)
    H, z = _problem(rng)
    prior_information, weights, S0, b0, probes = _inputs(rng, 0.999)
    run = KERNELS[kernel_name]
    expected = _run(samples_last(run), H, z, 0.999, prior_information, weights, S0, b0, probes)
    wide_H = np.zeros((ROWS + 1, UNKNOWNS + 2, SAMPLES + 7))  # the data sit inside, rows farther apart than m
    wide_z = np.zeros((ROWS + 2, SAMPLES + 3))
    wide_theta = np.full((UNKNOWNS + 1, SAMPLES + 5), np.nan)
    wide_H[1:, 2:, 3 : 3 + SAMPLES] = H.transpose(1, 2, 0)
    wide_z[2:, 1 : 1 + SAMPLES] = z.T
    S, b, variance = S0.copy(), b0.copy(), np.empty((probes.size, UNKNOWNS))
    theta = wide_theta[1:, 2 : 2 + SAMPLES]
    failed = run(wide_H[1:, 2:, 3 : 3 + SAMPLES], wide_z[2:, 1 : 1 + SAMPLES], 0.999, prior_information, weights, S, b, probes,
                 theta, variance)
    assert failed == expected[0]
    for got, want in zip((S, b, theta.T, variance), expected[1:]):
        np.testing.assert_array_equal(got, want)
    assert np.isnan(wide_theta[0]).all() and np.isnan(wide_theta[:, :2]).all() and np.isnan(wide_theta[:, 2 + SAMPLES :]).all()


@pytest.mark.parametrize(("variable", "kernel", "reason"), [
    (None, RlsKernel.COMPILED, "installed"),
    ("", RlsKernel.COMPILED, "installed"),
    ("compiled", RlsKernel.COMPILED, "installed"),
    ("numpy", RlsKernel.NUMPY, "PLPIPE_RLS_KERNEL=numpy"),
])
def test_the_variable_chooses_the_kernel(variable, kernel, reason):
    with forced_kernel(variable):
        choice = selected_kernel()
    assert (choice.kernel, choice.reason) == (kernel, reason)
    assert choice.run is numpy_recursion if kernel is RlsKernel.NUMPY else choice.run is not numpy_recursion


def test_an_unknown_kernel_is_a_config_error():
    with forced_kernel("fortran"), pytest.raises(ConfigError, match="compiled, numpy") as error:
        selected_kernel()
    assert error.value.where == KERNEL_VARIABLE


def test_without_the_compiled_kernel_numpy_runs_unless_compiled_is_required(monkeypatch):
    not_installed(monkeypatch, "_rls_kernel")
    with forced_kernel(None):
        choice = selected_kernel()
    assert choice.kernel is RlsKernel.NUMPY and "not installed" in choice.reason
    with forced_kernel("compiled"), pytest.raises(ConfigError, match="compiled kernel is not installed"):
        selected_kernel()
