"""Errors against the simulated truth: interpolation, statistics, table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.errors import InputError
from plpipe.report.truth import TRUTH_COLUMNS, ErrorSums, TruthCursor, truth_error_table, truth_on_samples

UM_TOL = 1e-9  # [um]
BLOCK_ORDER_REL = 1e-12  # sums block by block against sums of the whole columns (another summation order) [1]


def error_statistics(ex: np.ndarray, ey: np.ndarray) -> tuple[float, float, float]:
    return ErrorSums().add(ex, ey).statistics()


def in_blocks(ex: np.ndarray, ey: np.ndarray, rows: int) -> ErrorSums:
    sums = ErrorSums()
    for start in range(0, ex.size, rows):
        sums = sums.add(ex[start:start + rows], ey[start:start + rows])
    return sums


def test_truth_is_interpolated_linearly_and_nan_outside():
    truth_t = np.array([0.0, 1.0, 3.0])
    samples = np.array([-0.5, 0.0, 0.5, 2.0, 3.0, 3.5])
    x, y = truth_on_samples(samples, truth_t, np.array([0.0, 2.0, 6.0]), np.array([1.0, 1.0, -1.0]))
    np.testing.assert_allclose(x, [np.nan, 0.0, 1.0, 4.0, 6.0, np.nan])
    np.testing.assert_allclose(y, [np.nan, 1.0, 1.0, 0.0, -1.0, np.nan])


def test_truth_on_the_sample_times_is_the_truth_itself():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.001, 0.002, 1000))
    truth_x, truth_y = rng.normal(0.4, 0.01, t.size), rng.normal(0.05, 0.001, t.size)
    x, y = truth_on_samples(t, t.copy(), truth_x, truth_y)
    np.testing.assert_array_equal(x, truth_x)
    np.testing.assert_array_equal(y, truth_y)
    np.testing.assert_array_equal(x, np.interp(t, t, truth_x))  # what interpolation at the knots gives


@pytest.mark.parametrize("truth_t", [np.array([0.0]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0])])
def test_truth_times_must_increase(truth_t):
    with pytest.raises(InputError, match="strictly increasing"):
        truth_on_samples(np.array([0.0]), truth_t, np.zeros(truth_t.size), np.zeros(truth_t.size))


def test_error_statistics_closed_form():
    ex = np.array([3.0, -1.0, np.nan, 1.0])
    ey = np.array([4.0, 1.0, 5.0, -1.0])
    mean_ex, mean_ey, rms = error_statistics(ex, ey)  # the NaN sample is left out of all three
    assert mean_ex == pytest.approx(1.0, abs=1e-15)
    assert mean_ey == pytest.approx(4.0 / 3.0, abs=1e-15)
    assert rms == pytest.approx(np.sqrt((25.0 + 2.0 + 2.0) / 3.0), abs=1e-15)
    assert all(np.isnan(error_statistics(np.array([np.nan]), np.array([1.0]))))


def test_error_statistics_of_finite_samples_closed_form():
    mean_ex, mean_ey, rms = error_statistics(np.array([3.0, -1.0, 1.0]), np.array([4.0, 1.0, -1.0]))
    assert mean_ex == pytest.approx(1.0, abs=1e-15)
    assert mean_ey == pytest.approx(4.0 / 3.0, abs=1e-15)
    assert rms == pytest.approx(np.sqrt((25.0 + 2.0 + 2.0) / 3.0), abs=1e-15)


def test_rms_by_dot_products_equals_the_mean_of_squares():
    rng = np.random.default_rng(0)
    ex, ey = rng.normal(1e-5, 3e-6, 100_000), rng.normal(-2e-5, 1e-6, 100_000)
    rms = error_statistics(ex, ey)[2]
    assert rms == pytest.approx(np.sqrt(np.mean(ex * ex + ey * ey)), rel=1e-12, abs=0.0)


def test_table_rows_in_micrometres():
    rng = np.random.default_rng(0)
    true_x, true_y = rng.normal(0.4, 0.01, 50), rng.normal(0.05, 0.001, 50)
    offset = {"manipulator": (0.0, 1.3e-3), "mle": (2e-6, -1e-6)}

    def sums(dx: float, dy: float) -> ErrorSums:
        return ErrorSums().add((true_x + dx) - true_x, (true_y + dy) - true_y)

    errors = truth_error_table("e1", {n: (sums(dx, dy), sums(0.0, 1e-6)) for n, (dx, dy) in offset.items()})
    assert errors.columns == TRUTH_COLUMNS
    table = pd.DataFrame(list(errors.rows), columns=list(errors.columns)).set_index("system")
    assert table.loc["manipulator", "mean_ey_before_um"] == pytest.approx(1300.0, abs=UM_TOL)
    assert table.loc["manipulator", "rms_before_um"] == pytest.approx(1300.0, abs=UM_TOL)
    assert table.loc["mle", "rms_before_um"] == pytest.approx(np.hypot(2.0, 1.0), abs=UM_TOL)
    assert table.loc["mle", "mean_ex_after_um"] == pytest.approx(0.0, abs=UM_TOL)
    assert table.loc["mle", "rms_after_um"] == pytest.approx(1.0, abs=UM_TOL)
    assert list(table["experiment"]) == ["e1", "e1"]


@pytest.mark.parametrize("rows", [1_000, 4_097, 131_072, 500_000])
def test_sums_block_by_block_equal_the_whole_columns_to_the_stated_tolerance(rows):
    rng = np.random.default_rng(1)
    n = 300_001
    ex, ey = rng.normal(3.5e-4, 2e-5, n), rng.normal(-1e-6, 8e-6, n)  # a biased x error, a nearly unbiased y error
    ex[::997] = np.nan
    finite = np.isfinite(ex)
    expected = (np.mean(ex[finite]), np.mean(ey[finite]), np.sqrt(np.mean(ex[finite] ** 2 + ey[finite] ** 2)))
    streamed = in_blocks(ex, ey, rows)
    assert streamed.samples == int(finite.sum())
    for value, reference in zip(streamed.statistics(), expected):
        assert value == pytest.approx(reference, rel=BLOCK_ORDER_REL, abs=0.0)


def test_sums_of_a_block_with_no_finite_sample_add_nothing():
    sums = ErrorSums().add(np.array([1.0, 2.0]), np.array([0.0, 0.0]))
    assert sums.add(np.array([np.nan]), np.array([1.0])) == sums
    assert sums.add(np.zeros(0), np.zeros(0)) == sums


def chunked(columns: dict, rows: int):
    n = columns["t"].size
    return iter([{k: v[a:a + rows] for k, v in columns.items()} for a in range(0, n, rows)])


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 400), st.integers(1, 500), st.integers(1, 97), st.integers(1, 97), st.floats(-0.5, 0.5),
       st.sampled_from([0.3, 1.0, 4.0]))
def test_the_cursor_gives_the_whole_interpolation_block_by_block(m, n, truth_rows, sample_rows, shift, density):
    """Truth chunks and sample blocks of any sizes, samples before, inside and after the truth's span."""
    rng = np.random.default_rng(m + n)
    truth = {"t": np.cumsum(rng.uniform(0.5, 1.5, m)) / density, "x": rng.normal(size=m), "y": rng.normal(size=m)}
    span = truth["t"][-1] - truth["t"][0]
    t = np.sort(rng.uniform(truth["t"][0] + shift * span, truth["t"][-1] + shift * span, n))
    t[: n // 5] = t[0]  # repeated sample times are allowed
    cursor = TruthCursor(chunked(truth, truth_rows))
    parts = [cursor.at(t[a:a + sample_rows]) for a in range(0, n, sample_rows)]
    expected = truth_on_samples(t, truth["t"], truth["x"], truth["y"])
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), expected[0])
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), expected[1])
    last = t[(n - 1) // sample_rows * sample_rows:]  # the last block
    spanned = np.count_nonzero((truth["t"] > last[0]) & (truth["t"] <= last[-1]))
    assert cursor.t.size <= 1 + spanned + truth_rows  # held: the knot before the block, its span, one chunk more


@pytest.mark.parametrize("times", [[0.0], [0.0, 1.0, 1.0], [0.0, 2.0, 1.5]])
def test_the_cursor_refuses_truth_times_that_do_not_increase(times):
    columns = {"t": np.asarray(times), "x": np.zeros(len(times)), "y": np.zeros(len(times))}
    with pytest.raises(InputError, match="strictly increasing"):
        TruthCursor(chunked(columns, 2)).at(np.array([0.5, 5.0]))
