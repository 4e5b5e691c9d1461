"""Signal conditioning (plpipe.core.signals): counter unwrapping, counts to angles, the common time span."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.signals import counts_to_angles, resample, span_of, unwrap_counts

ANGLE_RESOLUTION = 2 * np.pi / 1.2e6  # [rad/count]


def unwrap_by_modulo(logged: np.ndarray, bits: int) -> np.ndarray:
    """The textbook unwrap: every step taken modulo 2^B into [-2^(B-1), 2^(B-1)), by the % operator."""
    counts = logged.astype(np.int64)
    modulus, half = 2**bits, 2 ** (bits - 1)
    first = (counts[:1] + half) % modulus - half
    return np.concatenate([first, first + np.cumsum((np.diff(counts) + half) % modulus - half)])


@settings(max_examples=60, deadline=None)
@given(bits=st.integers(1, 40), samples=st.integers(1, 300), seed=st.integers(0, 2**31))
def test_unwrap_by_bit_mask_equals_modulo(bits, samples, seed):
    # any logged values, not just small steps: the mask must be the modulo, negative steps included
    rng = np.random.default_rng(seed)
    logged = rng.integers(0, 2**bits, size=samples).astype(float)
    result = unwrap_counts(logged, bits)
    assert result.dtype == np.int64
    np.testing.assert_array_equal(result, unwrap_by_modulo(logged, bits))


def test_unwrap_of_absolute_counts_is_the_counts():
    logged = np.array([-5.0, 70_000.0, 3.0])
    np.testing.assert_array_equal(unwrap_counts(logged, 0), [-5, 70_000, 3])


@pytest.mark.parametrize("counts", [np.array([0, 7, -12, 300_000]), np.array([0.0, 7.25, -12.5, 3e5])], ids=["integers", "interpolated"])
@pytest.mark.parametrize("direction", [1, -1])
def test_counts_to_angles_is_home_plus_direction_count_r(counts, direction):
    angles = counts_to_angles(counts, 1.55, direction, ANGLE_RESOLUTION)
    assert angles.dtype == np.float64
    np.testing.assert_array_equal(angles, 1.55 + direction * counts.astype(float) * ANGLE_RESOLUTION)
    assert not np.shares_memory(angles, counts)  # a new array: the caller's counts stay as they were


increasing = st.lists(st.floats(-100.0, 100.0), min_size=1, max_size=40, unique=True).map(sorted)


@settings(max_examples=80, deadline=None)
@given(timeline=increasing, other=increasing, reuse=st.booleans())
def test_span_is_the_samples_within_the_other_clock(timeline, other, reuse):
    timeline = np.array(timeline)
    other = np.array(other)
    if reuse:  # clocks that share samples: the closed interval must keep both ends
        other = timeline[len(timeline) // 3 : len(timeline) // 3 + 2]
    inside = np.flatnonzero((timeline >= other[0]) & (timeline <= other[-1]))
    span = span_of(timeline, other)
    np.testing.assert_array_equal(np.arange(timeline.size)[span], inside)


@pytest.mark.parametrize(
    "other, expected",
    [((2.0, 3.0), slice(2, 4)), ((-1.0, 0.0), slice(0, 1)), ((5.0, 9.0), slice(5, 5)), ((0.5, 0.7), slice(1, 1))],
    ids=["inner samples", "first sample", "after the end", "between samples"],
)
def test_span_edges(other, expected):
    assert span_of(np.arange(5.0), np.array(other)) == expected


@settings(max_examples=60, deadline=None)
@given(
    start=st.floats(-2.0, 12.0),
    length=st.floats(0.0, 6.0),
    points=st.integers(0, 50),
    seed=st.integers(0, 2**16),
)
def test_resample_of_any_window_equals_interp_over_the_whole_log(start, length, points, seed):

    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.01, 0.5, size=40))  # a source log over about (0, 10] s
    values = rng.integers(-1000, 1000, size=40)
    timeline = np.sort(start + length * rng.uniform(size=points))  # any block: inside, across an end, outside
    expected = np.interp(timeline, t, values.astype(float), left=np.nan, right=np.nan)
    np.testing.assert_array_equal(resample(timeline, t, values), expected)  # the same bracketing pairs: identical


@settings(max_examples=40, deadline=None)
@given(bits=st.sampled_from([0, 1, 8, 16, 40, 63]), samples=st.integers(1, 120), block=st.integers(1, 50), seed=st.integers(0, 2**31))
def test_unwrap_in_blocks_with_the_carry_equals_the_whole_log(bits, samples, block, seed):
    # each block after the first gets the last logged value and absolute count before it
    rng = np.random.default_rng(seed)
    top = 2 ** min(bits, 52) if bits else 2**40
    logged = rng.integers(0, top, size=samples).astype(float)
    whole = unwrap_counts(logged, bits)
    parts, previous = [], None
    for start in range(0, samples, block):
        part = unwrap_counts(logged[start : start + block], bits, previous)
        parts.append(part)
        previous = (logged[start : start + block][-1], int(part[-1]))
    np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_unwrap_carry_crosses_a_wrap_at_the_block_boundary():
    # 8 bits: 250 -> 3 is a step of +9 whether or not a block boundary falls between them
    assert unwrap_counts(np.array([3.0, 10.0]), 8, (250.0, -6)).tolist() == [3, 10]
    assert unwrap_counts(np.array([250.0]), 8, (3.0, 3)).tolist() == [-6]
