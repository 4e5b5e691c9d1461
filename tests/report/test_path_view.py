"""Which span of a path is drawn and where its ellipses go."""

from __future__ import annotations

import numpy as np
import pytest
from plpipe.report.path_view import cycle_span, spread_poses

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
