"""Which span of a path is drawn and where its ellipses go."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.report.decimate import BucketGrid, envelope_indices, time_buckets
from plpipe.report.digest import ArraySource
from plpipe.report.path_view import POSES_PER_PATH, ReferenceX, cycle_span, spread_poses, streamed_path_view

RATE_HZ = 100.0  # [Hz]


@pytest.mark.parametrize(("periods", "cycles"), [(20, 2), (7, 2), (5, 1), (9, 3)])
def test_a_repeated_motion_gives_whole_periods_from_the_middle(periods, cycles):
    t = np.arange(int(periods * RATE_HZ)) / RATE_HZ
    x = 0.444 + 0.020 * np.sin(2 * np.pi * t - 0.3)  # 1 Hz
    span = cycle_span(x, cycles)
    shown = t[span]
    assert shown[-1] - shown[0] == pytest.approx(cycles, abs=1.5 / RATE_HZ)  # [s] whole periods
    middle = 0.5 * (shown[0] + shown[-1])
    assert abs(middle - 0.5 * t[-1]) <= 1.0  # [s] around the middle of the log, within a period


@pytest.mark.parametrize("x", [np.linspace(0.0, 1.0, 50), np.full(30, 0.4), np.array([0.0, 1.0, 0.0]), np.full(5, np.nan)])
def test_a_motion_without_repeats_is_drawn_whole(x):
    assert cycle_span(x) == slice(0, x.size)


def test_poses_spread_evenly_over_x_where_equal_time_steps_would_not():
    t = np.arange(5000) / 250.0
    x = 0.444 + 0.020 * np.sin(2 * np.pi * t)
    by_time = np.linspace(0, t.size - 1, 5).astype(int)
    assert np.ptp(x[by_time]) < 1e-3  # the regression: every pose at x = 444 mm
    poses = spread_poses(x, 5)
    np.testing.assert_allclose(np.sort(x[poses]), np.linspace(0.428, 0.460, 5), atol=2e-4)  # [m] 10 % inset


def test_nan_samples_are_never_chosen_and_duplicates_collapse():
    x = np.array([np.nan, 0.0, 0.5, 1.0, np.nan])
    assert spread_poses(x, 3).tolist() == [1, 2, 3]  # targets 0.1, 0.5, 0.9
    assert spread_poses(np.full(4, 0.2), 5).tolist() == [0]  # one x: one pose
    assert spread_poses(np.full(4, np.nan), 5).size == 0


def whole_column_view(t, columns, names, buckets):
    """The path view as the report drew it from whole columns (cycle_span, spread_poses, envelopes of the span)."""
    span = cycle_span(columns[f"{names[0]}_x"])
    shown = {k: v[span] for k, v in columns.items()}
    axis = time_buckets(t[span], buckets)
    samples = spread_poses(shown[f"{names[0]}_x"], POSES_PER_PATH)
    expected = {}
    for name in names:
        x, y = shown[f"{name}_x"], shown[f"{name}_y"]
        kept = np.union1d(envelope_indices(axis, x), envelope_indices(axis, y))
        expected[name] = (x[kept], y[kept], x[samples], y[samples], shown[f"{name}_sxx"][samples])
    return span, expected


def reference_of(x):
    finite = x[np.isfinite(x)]
    return ReferenceX(float(np.mean(finite)), float(finite.min()), float(finite.max())) if finite.size else None


def log_columns(x, y):
    n = x.size
    return {"t": np.arange(n) / RATE_HZ, "ref_x": x, "ref_y": y, "ref_sxx": np.arange(n) * 1e-12,
            "ref_sxy": np.zeros(n), "ref_syy": np.ones(n), "mle_x": x + 1e-4, "mle_y": y[::-1].copy(),
            "mle_sxx": np.full(n, 2e-12), "mle_sxy": np.zeros(n), "mle_syy": np.ones(n)}


@st.composite
def paths(draw):
    """x of a weave (often repeating, sometimes not), NaN gaps; y a slower wave."""
    n = draw(st.integers(2, 1500))
    periods = draw(st.sampled_from([0.0, 0.7, 3.0, 12.0]))
    phase = np.arange(n) / n
    x = 0.444 + 0.02 * np.sin(2 * np.pi * periods * phase + draw(st.floats(0, 6)))
    x += np.random.default_rng(draw(st.integers(0, 9))).normal(0, draw(st.sampled_from([0.0, 1e-3])), n)
    gaps = draw(st.lists(st.integers(0, n - 1), max_size=5))
    x[gaps] = np.nan
    y = 0.05 + 0.002 * np.cos(2 * np.pi * 0.35 * phase * 10)
    return x, y, draw(st.integers(1, 2000)), draw(st.integers(2, 60)), draw(st.sampled_from([3, 97, 100_000]))


@settings(max_examples=80, deadline=None)
@given(paths())
def test_the_streamed_view_equals_the_whole_column_one(data):
    """Block sizes that do not divide the log, periodic or not, buckets that decimate or keep all,
    spans read in one slice or (longer than ``slice_rows``) in blocks."""
    x, y, rows, buckets, slice_rows = data
    columns = log_columns(x, y)
    t = columns["t"]
    span, expected = whole_column_view(t, columns, ["ref", "mle"], buckets)
    grid = BucketGrid(t[0], t[-1], t.size, buckets)
    view = streamed_path_view(ArraySource(columns, t.size, rows), ["ref", "mle"], reference_of(x), grid, POSES_PER_PATH,
                              slice_rows=slice_rows)
    assert view.whole == (span == slice(0, t.size))
    assert view.span_s == (t[span][0], t[span][-1])
    for name, (x_path, y_path, x_pose, y_pose, sxx_pose) in expected.items():
        np.testing.assert_array_equal(view.paths[name][0], x_path)
        np.testing.assert_array_equal(view.paths[name][1], y_path)
        np.testing.assert_array_equal(view.poses[name][0], x_pose)
        np.testing.assert_array_equal(view.poses[name][1], y_pose)
        np.testing.assert_array_equal(view.covariances[name][0], sxx_pose)


def test_a_long_weave_reads_back_only_two_periods():
    x = 0.444 + 0.02 * np.sin(2 * np.pi * np.arange(100_000) / 500.0)  # 200 periods of 500 samples
    columns = log_columns(x, np.zeros(x.size))
    read = []

    class Counting(ArraySource):
        def rows(self, names, start, stop):
            read.append(stop - start)
            return super().rows(names, start, stop)

    t = columns["t"]
    view = streamed_path_view(Counting(columns, t.size, 4096), ["ref", "mle"], reference_of(x),
                              BucketGrid(t[0], t[-1], t.size, 1000), POSES_PER_PATH)
    assert not view.whole and max(read) <= 4097  # a block holding a crossing (and the sample before it)
    assert view.span_s[1] - view.span_s[0] == pytest.approx(1000 / RATE_HZ, abs=1.5 / RATE_HZ)  # [s] two periods
