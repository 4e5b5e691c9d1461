"""The compiled fusion kernel against the numpy code it follows: the same bits, the same refusals, and the choice between them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core import fusion
from plpipe.core.extensions import Implementation
from plpipe.core.fusion import KERNEL_VARIABLE, SINGULAR_RTOL, compiled_kernel, fuse_mle
from plpipe.errors import ConfigError, InputError, NumericalError

from tests.helpers.extensions import not_installed
from tests.helpers.kernels import fusion_kernel

_fusion_kernel = pytest.importorskip("plpipe.core._fusion_kernel", reason="the compiled fusion kernel is not built")

FIELDS = ("x", "y", "sxx", "sxy", "syy")
SCALE = 1e-10  # [m^2] typical resolution covariance
BLOCK_EDGES = (1, 255, 256, 257, 3 * 256 + 5)  # [1] samples around the kernel's blocks of 256
SPECIAL = [np.nan, np.inf, -np.inf, 0.0, -0.0, -SCALE, 1e300, 5e-324]  # entries that make a sample non-finite or singular, or not


def bits(values) -> np.ndarray:
    """The 64 bits of every float64 value: equal arrays of these are identical numbers."""
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def estimates(rng: np.random.Generator, systems: int, samples: int) -> dict[str, np.ndarray]:
    """Positions ~0.5 m and SPD covariances ~SCALE of every system, shape (N, n)."""
    factor = rng.normal(size=(systems, samples, 2, 2))
    sigma = SCALE * (factor @ np.swapaxes(factor, -1, -2) + 0.1 * np.eye(2))
    return {"x": 0.5 + 1e-5 * rng.normal(size=(systems, samples)), "y": 0.05 + 1e-5 * rng.normal(size=(systems, samples)),
            "sxx": sigma[..., 0, 0], "sxy": sigma[..., 0, 1], "syy": sigma[..., 1, 1]}


def by_kernel(values: dict[str, np.ndarray], weights: np.ndarray) -> tuple[bool, dict[str, np.ndarray]]:
    """The kernel's verdict and its five output columns."""
    samples = values["x"].shape[1]
    out = {name: np.empty(samples) for name in FIELDS}
    columns = [np.ascontiguousarray(row) for name in FIELDS for row in values[name]]
    return _fusion_kernel.fuse(SINGULAR_RTOL, weights, *out.values(), *columns), out


def by_numpy(values: dict[str, np.ndarray], weights: np.ndarray):
    """fusion.py's numpy code: the fused estimate, or the error it raises."""
    with fusion_kernel(Implementation.NUMPY), np.errstate(all="ignore"):
        try:
            return fuse_mle(*(values[name] for name in FIELDS), weights)
        except (InputError, NumericalError) as error:
            return error


@st.composite
def cases(draw):
    systems = draw(st.integers(1, 5))
    samples = draw(st.sampled_from(BLOCK_EDGES)) if draw(st.booleans()) else draw(st.integers(0, 40))
    values = estimates(np.random.default_rng(draw(st.integers(0, 2**16))), systems, samples)
    for _ in range(draw(st.integers(0, 3)) if samples else 0):  # a few entries replaced by special values
        name = draw(st.sampled_from(FIELDS))
        values[name][draw(st.integers(0, systems - 1)), draw(st.integers(0, samples - 1))] = draw(st.sampled_from(SPECIAL))
    weights = np.array(draw(st.lists(st.sampled_from([1.0, 0.5, 3.0, 1e-3]), min_size=systems, max_size=systems)))
    return values, weights


@settings(max_examples=300, deadline=None)
@given(cases())
def test_the_kernel_fuses_exactly_where_numpy_does_with_the_same_bits(case):
    values, weights = case
    fused, out = by_kernel(values, weights)
    expected = by_numpy(values, weights)
    assert fused is not isinstance(expected, Exception)  # False exactly where fusion.py's checks refuse a sample
    if fused:
        for name in FIELDS:
            np.testing.assert_array_equal(bits(out[name]), bits(getattr(expected, name)))


@pytest.mark.parametrize("samples", BLOCK_EDGES)
@pytest.mark.parametrize("where", ["first", "last"])
def test_a_bad_sample_in_any_block_sends_the_input_to_numpy_which_names_it(samples, where):
    values = estimates(np.random.default_rng(samples), 3, samples)
    sample = 0 if where == "first" else samples - 1
    values["sxx"][1, sample] = -SCALE  # not positive definite
    assert by_kernel(values, np.ones(3))[0] is False
    with fusion_kernel(Implementation.COMPILED), pytest.raises(NumericalError, match="'system 1'") as raised:
        fuse_mle(*(values[name] for name in FIELDS), np.ones(3))
    assert raised.value.where == f"sample {sample}"


def test_wrong_arguments_are_refused():
    column = np.zeros(4)
    out = [np.empty(4) for _ in FIELDS]
    with pytest.raises(TypeError, match="at least 7"):
        _fusion_kernel.fuse(SINGULAR_RTOL, np.ones(1))
    with pytest.raises(ValueError, match="5 N estimate columns"):
        _fusion_kernel.fuse(SINGULAR_RTOL, np.ones(2), *out, *[column] * 5)
    with pytest.raises(ValueError, match="argument 8: expected 4 float64 items"):
        _fusion_kernel.fuse(SINGULAR_RTOL, np.ones(1), *out, column, np.zeros(3), *[column] * 3)
    with pytest.raises(ValueError, match="not C-contiguous"):  # a strided view: fusion.py hands contiguous columns
        _fusion_kernel.fuse(SINGULAR_RTOL, np.ones(1), *out[:4], np.zeros(8)[::2], *[column] * 5)


@pytest.mark.parametrize(("variable", "compiled"), [(None, True), ("", True), ("compiled", True), ("numpy", False)])
def test_the_variable_chooses_the_kernel_and_both_agree(variable, compiled):
    values = estimates(np.random.default_rng(1), 3, 600)
    with fusion_kernel(variable):
        assert (compiled_kernel() is _fusion_kernel) is compiled
        chosen = fuse_mle(*(values[name] for name in FIELDS), np.array([4.0, 1.0, 1.0]))
    expected = by_numpy(values, np.array([4.0, 1.0, 1.0]))
    for name in FIELDS:
        np.testing.assert_array_equal(bits(getattr(chosen, name)), bits(getattr(expected, name)))


def test_without_the_extension_numpy_runs_unless_the_compiled_one_is_required(monkeypatch):
    not_installed(monkeypatch, "_fusion_kernel")
    with fusion_kernel(None):
        assert compiled_kernel() is None
    with fusion_kernel("compiled"), pytest.raises(ConfigError, match="not installed"):
        compiled_kernel()
    with fusion_kernel("fast"), pytest.raises(ConfigError, match=KERNEL_VARIABLE):
        fusion.compiled_kernel()
