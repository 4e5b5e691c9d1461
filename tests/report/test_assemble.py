"""Which figures a report gets, and what their captions say."""

from __future__ import annotations

import numpy as np
import pytest
from plpipe.report.assemble import figure_builders, numeric_vector, report_tables
from plpipe.report.digest import digest_of_inputs
from plpipe.report.layout import FIGURE_NAMES

from tests.helpers.report_fixtures import rls_diagnostics


@pytest.mark.parametrize(
    ("value", "expected"),
    [([1, 2.5], [1.0, 2.5]), ([], None), ([[1.0], [2.0]], None), (["a"], None), ([1.0, float("nan")], None),
     (3.0, None), (None, None), ([True, 2], None)],
)
def test_numeric_vector(value, expected):
    result = numeric_vector(value)
    assert (result is None) if expected is None else np.array_equal(result, expected)


def report_figures(inputs) -> list:
    """Every figure the builders draw, in page order."""
    return [spec for build in figure_builders(digest_of_inputs(inputs)) if (spec := build()) is not None]


def names(inputs) -> list[str]:
    return [spec.name for spec in report_figures(inputs)]


def test_the_full_fixture_gets_every_figure(make_inputs):
    assert names(make_inputs(samples=100)) == list(FIGURE_NAMES)


def test_no_truth_no_diagnostics_no_bias_columns_mean_fewer_figures(make_inputs):
    inputs = make_inputs(samples=100, truth=False, diagnostics={})
    assert names(inputs) == ["fig9_y_before", "fig10_y_after", "bias_convergence", "xy_path_ellipses"]
    assert [t.name for t in report_tables(digest_of_inputs(inputs))] == ["table3_means", "table2_resolution"]


def test_rls_figure_draws_scalar_traces_and_eigenvalues(make_inputs):
    inputs = make_inputs(samples=100)
    spec = next(s for s in report_figures(inputs) if s.name == "rls_diagnostics")
    trace_axes, eigen_axes = spec.figure.axes
    diagnostics = rls_diagnostics(100)
    line = trace_axes.get_lines()[0]
    np.testing.assert_array_equal(line.get_xdata(), inputs.positions["t"][diagnostics["trace_samples"]])
    np.testing.assert_array_equal(line.get_ydata(), diagnostics["trace_variance_growth"])
    np.testing.assert_array_equal(eigen_axes.get_lines()[0].get_ydata(), diagnostics["information_eigenvalues"])
    assert "the variance growth at 24 traced samples" in spec.caption  # trace_theta is 2-D: bias figure shows it
    assert "Wind-up flagged: no; warnings: 1." in spec.caption


def test_traces_at_samples_outside_the_log_are_left_out(make_inputs):
    diagnostics = {"trace_samples": [0, 500], "trace_growth": [1.0, 2.0], "information_eigenvalues": [0.0, 2.0]}
    spec = next(s for s in report_figures(make_inputs(samples=100, diagnostics=diagnostics))
                if s.name == "rls_diagnostics")
    assert len(spec.figure.axes) == 1  # eigenvalues only
    np.testing.assert_array_equal(spec.figure.axes[0].get_lines()[0].get_ydata(), [2.0])  # zero cannot be drawn


def test_path_caption_states_the_magnification(make_inputs):
    spec = next(s for s in report_figures(make_inputs(samples=100)) if s.name == "xy_path_ellipses")
    # tighter extent: y over all paths, about 1.6 mm; largest semi-axis of the manipulator about 10.6 um;
    # 0.1 * 1.6 mm / 10.6 um = 15 -> the nice value below is 10
    assert "magnified 10 times" in spec.caption and spec.figure.axes[0].get_title() == "path, ellipses magnified x10"


def test_fig9_caption_names_colours_window_and_decimation(make_inputs):
    inputs = make_inputs(samples=3000)
    spec = figure_builders(digest_of_inputs(inputs))[0]()
    assert "manipulator black, pl1 red, pl2 blue, MLE purple" in spec.caption
    assert "t = 1.50 to 29.99 s" in spec.caption
    assert "The 3000 samples are drawn as a min/max envelope of 1000 time buckets" in spec.caption
