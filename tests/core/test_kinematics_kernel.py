"""The compiled kinematics kernel against the numpy code it follows: the same bits, and the choice between them."""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.kinematics import forward_kinematics, pose_and_covariance, pose_and_jacobian, position_jacobian
from plpipe.core.extensions import Implementation
from plpipe.core.kinematics_kernel import KERNEL_VARIABLE, compiled_kernel
from plpipe.core.tiles import TILE_SAMPLES
from plpipe.errors import ConfigError

from tests.helpers.extensions import not_installed
from tests.helpers.kernels import kinematics_kernel

_kinematics_kernel = pytest.importorskip("plpipe.core._kinematics_kernel", reason="the compiled kinematics kernel is not built")

BLOCK_EDGES = (255, 256, 257, 3 * 256 + 5)  # [1] samples around the C kernel's blocks of 256
LONG = TILE_SAMPLES + 1_000  # [1] the numpy code's tiles and a tail
BASE_XY = (0.25, -0.125)  # [m]


def bits(values) -> np.ndarray:
    """The 64 bits of every float64 value, C-ordered: equal arrays of these are identical numbers (NaNs included)."""
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def both_kernels(function, *args, **kwargs) -> tuple[tuple, tuple]:
    """``function``'s results with the numpy code and with the compiled kernel."""
    results = []
    for kernel in (Implementation.NUMPY, Implementation.COMPILED):
        with kinematics_kernel(kernel), np.errstate(all="ignore"):  # numpy warns of sin(inf); the kernel returns the same NaN
            results.append(function(*args, **kwargs))
    return tuple(results)


def assert_same_bits(function, *args, **kwargs) -> None:
    """Every output of ``function`` is bit for bit the same with both implementations, shapes included."""
    by_numpy, compiled = both_kernels(function, *args, **kwargs)
    assert len(by_numpy) == len(compiled)
    for expected, actual in zip(by_numpy, compiled):
        assert np.shape(expected) == np.shape(actual)
        np.testing.assert_array_equal(bits(actual), bits(expected))


def every_function(theta, links, resolution, base_angle) -> None:
    """The four entry points that run the per-sample work, each compared bit for bit."""
    assert_same_bits(pose_and_covariance, theta, links, resolution, BASE_XY, base_angle)
    assert_same_bits(pose_and_jacobian, theta, links, BASE_XY, base_angle)
    assert_same_bits(forward_kinematics, theta, links, BASE_XY, base_angle)
    assert_same_bits(lambda *a: (position_jacobian(*a),), theta, links, base_angle)


@settings(max_examples=60, deadline=None)
@given(
    joints=st.integers(1, 8),
    samples=st.integers(0, 600),
    spread=st.sampled_from([1.0, 4.0, 100.0, 1e6]),
    base_angle=st.floats(-4.0, 4.0),
    per_joint=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_random_chains_give_the_same_bits(joints, samples, spread, base_angle, per_joint, seed):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-spread, spread, (samples, joints))
    links = rng.uniform(0.05, 1.0, joints)
    # per joint: some r_j equal r_1 (scaled by nothing), others not; else one r for all
    resolution = rng.choice([1e-4, 3e-5, 7e-6], joints) if per_joint else 1e-4
    every_function(theta, links, resolution, base_angle)


@pytest.mark.parametrize("samples", [1, *BLOCK_EDGES, LONG], ids=lambda n: f"{n} samples")
@pytest.mark.parametrize("joints", [1, 3, 40], ids=["one joint", "three joints", "forty joints"])
def test_block_and_tile_edges_give_the_same_bits(samples, joints):
    rng = np.random.default_rng(samples + joints)
    theta = rng.uniform(-np.pi, np.pi, (joints, samples)).T  # joint-major, as the stages hold it
    every_function(theta, rng.uniform(0.1, 0.6, joints), rng.uniform(1e-6, 1e-3, joints), 0.3)


@pytest.mark.parametrize("shape", [(3,), (7, 3), (2, 5, 3)], ids=["one pose", "samples", "batches of samples"])
@pytest.mark.parametrize("order", ["C", "F"])
def test_any_shape_and_memory_order_give_the_same_bits(shape, order):
    theta = np.asarray(np.random.default_rng(1).uniform(-2.0, 2.0, shape), order=order)
    every_function(theta, (0.5, 0.4, 0.3), (1e-4, 1e-4, 2e-5), -0.7)


@pytest.mark.parametrize(
    "values",
    [
        (-0.0, -0.0, -0.0),  # a first angle copied, not added to zero: its sign survives when the base angle is -0.0
        (1e22, -1e22, 3e15),  # the C library's long argument reduction
        (np.nan, 0.1, 0.2),
        (np.inf, -np.inf, 0.0),
        (5e-324, -5e-324, 1.7976931348623157e308),
    ],
    ids=["negative zeros", "huge", "nan", "infinities", "extremes"],
)
@pytest.mark.parametrize("base_angle", [0.0, -0.0, 1.25])
def test_special_values_give_the_same_bits(values, base_angle):
    every_function(np.array([values, values[::-1]]), (0.5, 0.4, 0.3), (1e-4, 2e-4, 1e-4), base_angle)


@pytest.mark.parametrize("resolution", [0.0, (0.0, 1e-4, 1e-4), np.inf], ids=["zero", "first zero", "infinite"])
def test_degenerate_resolutions_give_the_same_bits(resolution):
    # r_1 = 0 makes (r_j / r_1)^2 NaN or inf: both implementations scale by it alike
    every_function(np.random.default_rng(2).uniform(-1.0, 1.0, (9, 3)), (0.5, 0.4, 0.3), resolution, 0.0)


def test_the_kernel_refuses_buffers_that_do_not_fit():
    theta, links, rows, phi = np.zeros((3, 4)), np.ones(3), np.empty((2, 3, 4)), np.empty(4)
    with pytest.raises(ValueError, match="rows: expected 24 float64 items"):
        _kinematics_kernel.jacobian(theta, links, 0.0, np.empty((2, 3, 3)), phi, 4, 3)
    with pytest.raises(ValueError, match="lengths: expected 3 float64 items"):
        _kinematics_kernel.jacobian(theta, np.ones(2), 0.0, rows, phi, 4, 3)
    columns = [np.empty(4) for _ in range(6)]
    with pytest.raises(ValueError, match="k >= 1 joints"):
        _kinematics_kernel.pose_and_covariance(theta, links, 0.0, np.zeros(2), np.ones(3), 1.0, *columns, 4, 0)
    with pytest.raises(ValueError, match="syy: expected 4 float64 items"):
        _kinematics_kernel.pose_and_covariance(theta, links, 0.0, np.zeros(2), np.ones(3), 1.0, *columns[:5], np.empty(3), 4, 3)


@pytest.mark.parametrize(("variable", "compiled"), [(None, True), ("", True), (" compiled ", True), ("numpy", False)])
def test_the_variable_chooses_the_kernel(variable, compiled):
    with kinematics_kernel(variable):
        assert (compiled_kernel() is _kinematics_kernel) is compiled
        assert compiled or compiled_kernel() is None


def test_an_unknown_kernel_is_a_config_error():
    with kinematics_kernel("fortran"), pytest.raises(ConfigError, match="compiled, numpy") as error:
        compiled_kernel()
    assert error.value.where == KERNEL_VARIABLE


def test_without_the_compiled_kernel_numpy_runs_unless_compiled_is_required(monkeypatch):
    not_installed(monkeypatch, "_kinematics_kernel")
    with kinematics_kernel(None):
        assert compiled_kernel() is None
        x, y, phi = forward_kinematics(np.array([[0.0, np.pi / 2]]), (1.0, 0.5))  # the numpy code
        np.testing.assert_allclose([x[0], y[0], phi[0]], [1.0, 0.5, np.pi / 2], rtol=0, atol=1e-15)
    with kinematics_kernel("compiled"), pytest.raises(ConfigError, match="compiled kernel is not installed"):
        compiled_kernel()


def test_the_choice_is_made_once_per_process():
    with kinematics_kernel("numpy"):
        assert compiled_kernel() is None
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv(KERNEL_VARIABLE, "compiled")  # changed after the first use: not seen
            assert compiled_kernel() is None
