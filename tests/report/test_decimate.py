"""Min/max envelope decimation: extremes kept, size bounded, exact for short series, the same block by block."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.errors import InputError
from plpipe.report.decimate import (
    BandBuilder,
    BlockCursor,
    BucketGrid,
    EnvelopeBuilder,
    bucket_starts,
    envelope_indices,
    minmax_envelope,
    time_buckets,
)

SETTINGS = settings(max_examples=60, deadline=None)
finite = st.floats(-1e6, 1e6, allow_nan=False)
with_nan = st.one_of(finite, st.just(np.nan))


@st.composite
def series(draw, min_size: int = 0, values=finite):
    """(t, y, buckets): non-decreasing times (repeats allowed), values (finite unless told)."""
    n = draw(st.integers(min_size, 300))
    steps = draw(st.lists(st.sampled_from([0.0, 0.001, 0.01, 0.5, 3.0]), min_size=n, max_size=n))
    t = np.cumsum(np.asarray(steps, dtype=float)) + draw(st.floats(-100, 100))
    y = np.asarray(draw(st.lists(values, min_size=n, max_size=n)), dtype=float)
    return t, y, draw(st.integers(1, 40))


def grid_of(t: np.ndarray, buckets: int) -> BucketGrid:
    return BucketGrid(float(t.flat[0]), float(t.flat[-1]), t.size, buckets)


def streamed(t: np.ndarray, y: np.ndarray, buckets: int, rows: int, extra: np.ndarray | None = None):
    """The envelope of y built from blocks of ``rows`` samples (with ``extra`` carried along)."""
    grid = grid_of(t, buckets)
    cursor, builder = BlockCursor(grid), EnvelopeBuilder(grid, ["extra"] if extra is not None else [])
    for start in range(0, t.size, rows):
        part = slice(start, start + rows)
        builder.add(cursor.block(t[part]), y[part], None if extra is None else {"extra": extra[part]})
    cursor.close()
    return builder.result()


def band_of(t: np.ndarray, lower: np.ndarray, upper: np.ndarray, buckets: int, rows: int | None = None):
    """The band outline built from blocks of ``rows`` samples (default: one block)."""
    grid = grid_of(t, buckets)
    cursor, builder = BlockCursor(grid), BandBuilder(grid)
    if rows is None:
        builder.add(cursor.block(t), lower, upper)  # whole arrays, unsliced
    else:
        for start in range(0, t.size, rows):
            part = slice(start, start + rows)
            builder.add(cursor.block(t[part]), lower[part], upper[part])
    cursor.close()
    band = builder.result()
    return band.t, band.lower, band.upper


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
    t_out, lo_out, hi_out = band_of(t, lower, upper, buckets)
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
    t_out, lo_out, hi_out = band_of(t, lower, lower + 1.0, 3)  # buckets of 4 samples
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
        band_of(np.asarray(t), np.asarray(y), np.asarray(y), buckets)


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
    band = band_of(t, single, single, buckets)
    np.testing.assert_array_equal(band[1], band_of(t, single.astype(float), single.astype(float), buckets)[1])


def test_integer_values_are_drawn_as_floats():
    t_out, y_out = minmax_envelope(time_buckets(np.arange(4.0), 1), np.array([3, 1, 2, 5]))
    np.testing.assert_array_equal(t_out, [1.0, 3.0])
    assert y_out.dtype == np.float64 and list(y_out) == [1.0, 5.0]


@SETTINGS
@given(series(min_size=1, values=with_nan), st.integers(1, 320))
def test_blocks_of_any_size_give_the_envelope_of_the_whole_series(data, rows):
    """Block sizes that do not divide n, larger than n, of one sample: the same samples as the whole series."""
    t, y, buckets = data
    index = envelope_indices(time_buckets(t, buckets), y)
    envelope = streamed(t, y, buckets, rows, extra=-2.0 * y)
    np.testing.assert_array_equal(envelope.index, index)
    np.testing.assert_array_equal(envelope.t, t[index])
    np.testing.assert_array_equal(envelope.values, y[index])
    np.testing.assert_array_equal(envelope.extra["extra"], -2.0 * y[index])


@SETTINGS
@given(series(min_size=1, values=with_nan), st.integers(1, 320), st.floats(0.0, 10.0))
def test_blocks_of_any_size_give_the_band_of_the_whole_series(data, rows, width):
    t, lower, buckets = data
    whole = band_of(t, lower, lower + width, buckets)
    for part, expected in zip(band_of(t, lower, lower + width, buckets, rows), whole):
        np.testing.assert_array_equal(part, expected)


@pytest.mark.parametrize("rows", [1, 7, 1000, 4096, 10_000])
def test_a_long_series_in_blocks_keeps_its_spike_and_ties_keep_the_first_sample(rows):
    t = np.linspace(0.0, 100.0, 4096)
    y = np.zeros(t.size)
    y[1234] = 5.0
    envelope = streamed(t, y, 100, rows)
    np.testing.assert_array_equal(envelope.index, envelope_indices(time_buckets(t, 100), y))
    starts = bucket_starts(t, 100)
    assert 1234 in envelope.index and set(starts) <= set(envelope.index)  # flat buckets: their first sample


def test_a_series_shorter_than_a_block_comes_back_whole():
    t = np.arange(5.0)
    y = np.array([2.0, np.nan, 1.0, 4.0, 3.0])
    envelope = streamed(t, y, 1000, rows=131_072)
    np.testing.assert_array_equal(envelope.index, np.arange(5))
    np.testing.assert_array_equal(envelope.values, y)


@pytest.mark.parametrize(
    ("blocks", "message"),
    [
        ([[0.0, 1.0], [0.5, 2.0]], "non-decreasing"),
        ([[0.0, 1.0], [2.0, 3.5]], "outside the announced span"),
        ([[0.5, 1.0], [2.0, 3.0]], "outside the announced span"),
        ([[0.0, 1.0], [2.0, 3.0], [3.0]], "more than the announced 4 samples"),
        ([[0.0, 1.0], [3.0]], "not the announced 4"),
        ([[0.0, 1.0], []], "not empty"),
    ],
)
def test_blocks_that_do_not_match_the_announced_axis_are_refused(blocks, message):
    cursor = BlockCursor(BucketGrid(0.0, 3.0, 4, 1))
    with pytest.raises(InputError, match=message):
        for block in blocks:
            cursor.block(np.asarray(block))
        cursor.close()


@pytest.mark.parametrize(("first", "last", "buckets"), [(1.0, 0.0, 1), (0.0, np.inf, 1), (0.0, 1.0, 0)])
def test_a_grid_needs_a_finite_increasing_span_and_a_bucket(first, last, buckets):
    with pytest.raises(InputError):
        BucketGrid(first, last, 10, buckets)
