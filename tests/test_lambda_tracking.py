"""A smaller forgetting factor follows a drifting joint bias with a shorter lag, and pays in noise (benchmarks.lambda_tracking)."""

import pytest

from benchmarks.lambda_tracking import format_table, tracking_study

DURATION_S, RATE_HZ = 30.0, 40.0  # [s], [Hz]: 1200 samples, a few seconds of pipeline


@pytest.fixture(scope="module")
def results():
    return {result.forgetting_factor: result for result in tracking_study((1.0, 0.99), DURATION_S, RATE_HZ)}


def test_smaller_lambda_lags_less(results):
    growing, forgetting = results[1.0], results[0.99]
    assert forgetting.lag_s < growing.lag_s / 4.0
    # the exponentially weighted fit's lag lambda / ((1 - lambda) f_s) = 2.5 s; lambda = 1 averages from the start
    assert forgetting.lag_s == pytest.approx(forgetting.expected_lag_s, rel=0.25)
    assert growing.lag_s > 0.8 * growing.expected_lag_s


def test_smaller_lambda_is_noisier(results):
    assert results[0.99].noise_rad > 10.0 * results[1.0].noise_rad


def test_table_lists_every_lambda(results):
    table = format_table(list(results.values()))
    assert table.count("\n") == 3 and "| 0.99 |" in table and "| 1 |" in table
