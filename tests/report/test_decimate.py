"""Min/max envelope decimation: extremes kept, size bounded, exact for short series."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.errors import InputError
from plpipe.report.decimate import band_envelope, bucket_starts, envelope_indices, minmax_envelope, time_buckets

SETTINGS = settings(max_examples=60, deadline=None)
finite = st.floats(-1e6, 1e6, allow_nan=False)


@st.composite
def series(draw, min_size: int = 0):
    """(t, y, buckets): non-decreasing times (repeats allowed), finite values."""
    n = draw(st.integers(min_size, 300))
    steps = draw(st.lists(st.sampled_from([0.0, 0.001, 0.01, 0.5, 3.0]), min_size=n, max_size=n))
    t = np.cumsum(np.asarray(steps, dtype=float)) + draw(st.floats(-100, 100))
    y = np.asarray(draw(st.lists(finite, min_size=n, max_size=n)), dtype=float)
    return t, y, draw(st.integers(1, 40))


def bucket_ranges(t: np.ndarray, buckets: int) -> list[range]:
    starts = list(bucket_starts(t, buckets)) + [t.size]
    return [range(a, b) for a, b in zip(starts[:-1], starts[1:])]


@SETTINGS
@given(series())
def test_output_is_a_time_ordered_subset_of_at_most_two_per_bucket(data):
    t, y, buckets = data
    axis = time_buckets(t, buckets)
    index = envelope_indices(axis, y)
    assert index.size <= max(2 * buckets, 0)
    assert np.all(np.diff(index) > 0)
    t_out, y_out = minmax_envelope(axis, y)
    np.testing.assert_array_equal(t_out, t[index])
    np.testing.assert_array_equal(y_out, y[index])


@SETTINGS
@given(series(min_size=1))
def test_every_bucket_keeps_its_minimum_and_maximum(data):
    t, y, buckets = data
    axis = time_buckets(t, buckets)
    kept = set(envelope_indices(axis, y).tolist())
    for bucket in bucket_ranges(t, buckets):
        values = y[list(bucket)]
        kept_values = [y[i] for i in bucket if i in kept]
        assert values.min() in kept_values and values.max() in kept_values
    t_out, y_out = minmax_envelope(axis, y)
    assert y_out.min() == y.min() and y_out.max() == y.max()
    assert t_out[0] >= t[0] and t_out[-1] <= t[-1]


@SETTINGS
@given(series())
def test_short_series_come_back_unchanged(data):
    t, y, buckets = data
    buckets = max(buckets, (t.size + 1) // 2)  # n <= 2 * buckets
    t_out, y_out = minmax_envelope(time_buckets(t, buckets), y)
    np.testing.assert_array_equal(t_out, t)
    np.testing.assert_array_equal(y_out, y)


def test_known_envelope_of_a_small_series():
    t = np.arange(8.0)
    y = np.array([5.0, 1.0, 2.0, 2.0, -3.0, 9.0, 0.0, 0.5])
    t_out, y_out = minmax_envelope(time_buckets(t, 3), y)  # 8 > 2 * 3 samples; buckets of 7/3 s: [0..2], [3, 4], [5..7]
    np.testing.assert_array_equal(t_out, [0.0, 1.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_array_equal(y_out, [5.0, 1.0, 2.0, -3.0, 9.0, 0.0])


def test_bucket_starts_match_equal_time_intervals():
    t = np.arange(100.0)  # 1 s apart, 10 buckets of 9.9 s
    expected = np.unique(np.minimum((t / 99.0 * 10).astype(int), 9), return_index=True)[1]
    np.testing.assert_array_equal(bucket_starts(t, 10), expected)


def test_nan_samples_are_dropped_and_all_nan_buckets_vanish():
    t = np.arange(9.0)
    y = np.array([1.0, np.nan, 3.0, np.nan, np.nan, np.nan, 4.0, 2.0, np.nan])
    t_out, y_out = minmax_envelope(time_buckets(t, 3), y)  # buckets [0..2], [3..5] all NaN, [6..8]
    np.testing.assert_array_equal(t_out, [0.0, 2.0, 6.0, 7.0])
    np.testing.assert_array_equal(y_out, [1.0, 3.0, 4.0, 2.0])


def test_long_series_is_bounded_and_keeps_a_single_spike():
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 100.0, 1_000_000)
    y = rng.normal(0.0, 1.0, t.size)
    y[123_457] = 50.0  # one spike in a million samples
    t_out, y_out = minmax_envelope(time_buckets(t, 500), y)
    assert t_out.size <= 1000
    assert 50.0 in y_out and t[123_457] in t_out


@SETTINGS
@given(series(min_size=1), st.floats(0.0, 10.0))
def test_band_covers_every_sample_interval(data, width):
    t, lower, buckets = data
    upper = lower + width
    t_out, lo_out, hi_out = band_envelope(time_buckets(t, buckets), lower, upper)
    if t.size <= 2 * buckets:
        assert t_out.size == t.size
        np.testing.assert_array_equal(lo_out, lower)
        return
    assert t_out.size <= 2 * buckets
    for k, bucket in enumerate(bucket_ranges(t, buckets)):
        members = list(bucket)
        assert t_out[2 * k] == t[members[0]] and t_out[2 * k + 1] == t[members[-1]]
        assert lo_out[2 * k] == lo_out[2 * k + 1] == lower[members].min()
        assert hi_out[2 * k] == hi_out[2 * k + 1] == upper[members].max()


def test_band_keeps_gaps_where_the_laser_has_no_data():
    t = np.arange(12.0)
    lower = np.r_[np.full(4, np.nan), np.arange(8.0)]
    t_out, lo_out, hi_out = band_envelope(time_buckets(t, 3), lower, lower + 1.0)  # buckets of 4 samples
    np.testing.assert_array_equal(t_out, [0, 3, 4, 7, 8, 11])
    np.testing.assert_array_equal(lo_out, [np.nan, np.nan, 0, 0, 4, 4])
    np.testing.assert_array_equal(hi_out, [np.nan, np.nan, 4, 4, 8, 8])


@pytest.mark.parametrize(
    ("t", "y", "buckets", "message"),
    [
        ([0.0, 2.0, 1.0], [1.0, 2.0, 3.0], 1, "non-decreasing"),
        ([0.0, np.nan, 1.0], [1.0, 2.0, 3.0], 1, "non-finite"),
        ([0.0, 1.0], [1.0, 2.0, 3.0], 1, "equal length"),
        ([[0.0, 1.0]], [[1.0, 2.0]], 1, "1-D"),
        ([0.0, 1.0], [1.0, 2.0], 0, "at least 1"),
    ],
)
def test_bad_input_is_an_input_error(t, y, buckets, message):
    with pytest.raises(InputError, match=message):
        minmax_envelope(time_buckets(np.asarray(t), buckets), np.asarray(y))
    with pytest.raises(InputError, match=message):
        band_envelope(time_buckets(np.asarray(t), buckets), np.asarray(y), np.asarray(y))


@SETTINGS
@given(series(min_size=1))
def test_single_precision_values_give_the_same_samples_in_double(data):
    t, y, buckets = data
    axis = time_buckets(t, buckets)
    single = y.astype(np.float32)
    t_out, y_out = minmax_envelope(axis, single)
    index = envelope_indices(axis, single.astype(float))  # the same series converted first
    assert y_out.dtype == np.float64
    np.testing.assert_array_equal(t_out, t[index])
    np.testing.assert_array_equal(y_out, single[index].astype(float))
    band = band_envelope(axis, single, single)
    np.testing.assert_array_equal(band[1], band_envelope(axis, single.astype(float), single.astype(float))[1])


def test_integer_values_are_drawn_as_floats():
    t_out, y_out = minmax_envelope(time_buckets(np.arange(4.0), 1), np.array([3, 1, 2, 5]))
    np.testing.assert_array_equal(t_out, [1.0, 3.0])
    assert y_out.dtype == np.float64 and list(y_out) == [1.0, 5.0]
