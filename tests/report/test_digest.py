"""The report's digest: built block by block, it holds what the whole columns give, whatever the block size."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from plpipe.errors import InputError
from plpipe.report.decimate import DISPLAY_BUCKETS, envelope_indices, minmax_envelope, time_buckets
from plpipe.report.digest import TRUE_X, TRUE_Y, ArraySource, build_digest, digest_of_inputs
from plpipe.report.truth import truth_on_samples

from tests.helpers.report_fixtures import SUMS_REL, assert_same

@pytest.mark.parametrize("samples", [600, 3001])  # every sample kept; decimated to DISPLAY_BUCKETS
@pytest.mark.parametrize("rows", [1, 7, 997])
def test_the_digest_does_not_depend_on_the_block_size(make_inputs, samples, rows):
    inputs = make_inputs(samples=samples)
    if rows == 1 and samples > 600:
        rows = 13  # one-sample blocks of a long log: slow, and nothing more to learn
    assert_same(digest_of_inputs(inputs, block_rows=rows), digest_of_inputs(inputs, block_rows=samples + 5))


def test_the_digest_holds_what_the_whole_columns_give(make_inputs):
    inputs = make_inputs(samples=3001)
    digest = digest_of_inputs(inputs, block_rows=512)
    t = inputs.positions["t"]
    axis = time_buckets(t, DISPLAY_BUCKETS)
    for name, column in (("pl1", inputs.positions["pl1_y"]), ("mle", inputs.fused["mle_y"])):
        t_shown, y_shown = minmax_envelope(axis, column)
        np.testing.assert_array_equal(digest.before[name].t, t_shown)
        np.testing.assert_array_equal(digest.before[name].values, y_shown)
    np.testing.assert_array_equal(digest.after["pl2"].values, minmax_envelope(axis, inputs.bias["pl2_y_corr"])[1])
    bias = inputs.bias["pl1_bias2"]
    np.testing.assert_array_equal(digest.biases["pl1"]["pl1_bias2"].index, envelope_indices(axis, bias))
    assert digest.final_biases["pl1_bias2"] == bias[-1]
    settled = 420  # the fixture's settled_after of pl1_bias2
    assert digest.bias_at["pl1_bias2"][settled] == bias[settled] and digest.timeline.at(settled) == t[settled]
    assert (digest.timeline.samples, digest.timeline.first, digest.timeline.last) == (t.size, t[0], t[-1])
    assert digest.laser.t.size <= 2 * DISPLAY_BUCKETS and np.nanmin(digest.laser.lower) == np.nanmin(inputs.ingest["yr_lo"])


def test_truth_errors_are_summed_and_enveloped_from_the_truth_at_the_sample_times(make_inputs):
    inputs = make_inputs(samples=3001)
    digest = digest_of_inputs(inputs, block_rows=700)
    t = inputs.positions["t"]
    true_x, true_y = truth_on_samples(t, *(inputs.truth[c] for c in "txy"))
    ex, ey = inputs.bias["pl1_x_corr"] - true_x, inputs.bias["pl1_y_corr"] - true_y
    after = digest.truth.sums["pl1"][1]
    assert after.samples == t.size
    assert after.sum_ex / after.samples == pytest.approx(np.mean(ex), rel=SUMS_REL, abs=0.0)
    assert after.sum_squared == pytest.approx(np.sum(ex * ex + ey * ey), rel=SUMS_REL, abs=0.0)
    errors = inputs.positions["manipulator_y"] - true_y
    np.testing.assert_array_equal(digest.truth.before["manipulator"].values,
                                  minmax_envelope(time_buckets(t, DISPLAY_BUCKETS), errors)[1])
    assert digest_of_inputs(make_inputs(samples=100, truth=False)).truth is None


def test_a_log_without_samples_is_refused(make_inputs):
    inputs = make_inputs(samples=40)
    empty = {name: values[:0] for name, values in inputs.positions.items()}
    nothing = dataclasses.replace(inputs, positions=empty, fused={k: v[:0] for k, v in inputs.fused.items()},
                                  bias={k: v[:0] for k, v in inputs.bias.items()},
                                  ingest={k: v[:0] for k, v in inputs.ingest.items()}, truth=None)
    with pytest.raises(InputError, match="no sample to report"):
        digest_of_inputs(nothing)


def test_a_decreasing_time_axis_is_refused_in_whichever_block_it_is(make_inputs):
    inputs = make_inputs(samples=600)
    t = inputs.positions["t"].copy()
    t[400] = t[398]  # a step back inside the third block of 150 samples
    broken = dataclasses.replace(inputs, positions={**inputs.positions, "t": t})
    with pytest.raises(InputError, match="non-decreasing"):
        digest_of_inputs(broken, block_rows=150)


def test_the_digest_memory_does_not_grow_with_the_log(make_inputs):
    """Peak allocations while digesting 4x the samples stay within 1.3x (blocks and buckets, nothing per sample)."""
    import tracemalloc

    peaks = []
    for samples in (100_000, 400_000):
        inputs = make_inputs(samples=samples)
        columns = {**inputs.columns(), TRUE_X: inputs.truth["x"], TRUE_Y: inputs.truth["y"]}  # truth on the sample times
        source = ArraySource(columns, samples, block_rows=10_000)
        tracemalloc.start()
        build_digest(source, inputs, inputs.bias_columns(), truth=True)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[1] <= 1.3 * peaks[0], peaks
    assert peaks[1] < 400_000 * 8  # below one whole column of the longer log [B]
