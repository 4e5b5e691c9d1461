"""The compiled first extremes of the envelope buckets: the same indices as decimate's numpy specification."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.errors import ConfigError
from plpipe.report import decimate
from plpipe.report.decimate import KERNEL_VARIABLE, _first_extreme_index, compiled_kernel, first_extremes

from tests.helpers.extensions import not_installed

_extremes_kernel = pytest.importorskip("plpipe.core._extremes_kernel", reason="the compiled extremes kernel is not built")

SPECIAL = [np.nan, 0.0, -0.0, np.inf, -np.inf, 1.0, -1.0, 5e-324, 1.0]  # repeats: ties keep the earlier sample


@pytest.fixture()
def choose(monkeypatch):
    def chosen(value):
        if value is None:
            monkeypatch.delenv(KERNEL_VARIABLE, raising=False)
        else:
            monkeypatch.setenv(KERNEL_VARIABLE, value)
        compiled_kernel.cache_clear()

    yield chosen
    compiled_kernel.cache_clear()


def _specification(y, starts):
    return _first_extreme_index(y, starts, np.fmin), _first_extreme_index(y, starts, np.fmax)


def _compiled(y, starts):
    lowest, highest = np.empty(starts.size, dtype=np.int64), np.empty(starts.size, dtype=np.int64)
    _extremes_kernel.first_extremes(y, starts.astype(np.int64), lowest, highest, y.size, starts.size)
    return lowest, highest


@st.composite
def bucketed(draw):
    n = draw(st.integers(1, 300))
    pool = draw(st.sampled_from(["special", "few", "wide"]))
    if pool == "special":
        y = np.array(draw(st.lists(st.sampled_from(SPECIAL), min_size=n, max_size=n)))
    elif pool == "few":  # many ties
        y = np.array(draw(st.lists(st.integers(-2, 2), min_size=n, max_size=n)), dtype=float)
    else:
        y = np.array(draw(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=n, max_size=n)))
    inner = draw(st.sets(st.integers(1, n - 1), max_size=20)) if n > 1 else set()
    return y, np.array(sorted({0, *inner}), dtype=np.intp)  # the first bucket starts at the first sample, as in decimate


@settings(max_examples=300)
@given(bucketed())
def test_the_same_indices_as_the_specification(case):
    y, starts = case
    for got, wanted in zip(_compiled(y, starts), _specification(y, starts)):
        np.testing.assert_array_equal(got, wanted)


def test_a_long_random_series_with_nan_gives_the_same_indices():
    rng = np.random.default_rng(0)
    y = rng.normal(size=200_000).round(2)  # rounded: many ties
    y[rng.random(y.size) < 0.05] = np.nan
    y[5000:6000] = np.nan  # a whole bucket of NaN
    starts = np.unique(np.concatenate([[0], rng.choice(np.arange(1, y.size), 999, replace=False)]))
    for got, wanted in zip(_compiled(y, starts), _specification(y, starts)):
        np.testing.assert_array_equal(got, wanted)


@pytest.mark.parametrize(("variable", "compiled"), [(None, True), ("", True), ("compiled", True), ("numpy", False)])
def test_the_variable_chooses_the_kernel_and_both_agree(choose, variable, compiled):
    choose(variable)
    assert (compiled_kernel() is _extremes_kernel) is compiled
    y = np.array([3.0, np.nan, -1.0, -1.0, 7.0, np.nan, np.nan, 2.0, 2.0])
    starts = np.array([0, 2, 5])
    lowest, highest = first_extremes(y, starts)
    np.testing.assert_array_equal(lowest, [0, 2, 7])
    np.testing.assert_array_equal(highest, [0, 4, 7])


def test_an_unknown_kernel_is_a_config_error(choose):
    choose("fortran")
    with pytest.raises(ConfigError, match="compiled, numpy") as error:
        compiled_kernel()
    assert error.value.where == KERNEL_VARIABLE


def test_without_the_extension_numpy_runs_unless_compiled_is_required(choose, monkeypatch):
    not_installed(monkeypatch, "_extremes_kernel")
    choose(None)
    assert compiled_kernel() is None
    lowest, highest = first_extremes(np.array([2.0, 1.0, 3.0]), np.array([0]))
    assert (lowest.tolist(), highest.tolist()) == ([1], [2])
    choose("compiled")
    with pytest.raises(ConfigError, match="not installed"):
        decimate.compiled_kernel()


@pytest.mark.parametrize(
    ("starts", "message"),
    [([1, 1], "strictly increasing"), ([2, 1], "strictly increasing"), ([-1], r"in \[0, 4\)"), ([4], r"in \[0, 4\)")],
)
def test_the_kernel_refuses_starts_outside_the_samples(starts, message):
    with pytest.raises(ValueError, match=message):
        _compiled(np.zeros(4), np.array(starts))


def test_the_kernel_refuses_buffers_that_do_not_fit():
    out = np.empty(2, dtype=np.int64)
    with pytest.raises(ValueError, match="y: expected 5 items"):
        _extremes_kernel.first_extremes(np.zeros(4), np.array([0, 1], dtype=np.int64), out, out.copy(), 5, 2)
    with pytest.raises(ValueError, match="low: expected 3 items"):
        _extremes_kernel.first_extremes(np.zeros(4), np.array([0, 1, 2], dtype=np.int64), out, out.copy(), 4, 3)
