"""ReportInputs checks its tables of columns once, naming what is missing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from plpipe.errors import InputError


@pytest.mark.parametrize(
    ("frame", "column", "where"),
    [
        ("ingest", "yr_hi", "ingest"),
        ("positions", "pl2_syy", "positions"),
        ("fused", "mle_y", "fused"),
        ("bias", "mle_y_corr", "bias"),
        ("truth", "y", "truth"),
    ],
)
def test_a_missing_column_is_named(make_inputs, frame, column, where):
    inputs = make_inputs(samples=40)
    broken = {name: values for name, values in getattr(inputs, frame).items() if name != column}
    with pytest.raises(InputError, match=column) as caught:
        dataclasses.replace(inputs, **{frame: broken})
    assert caught.value.where == where


def test_frames_of_different_length_are_refused(make_inputs):
    inputs = make_inputs(samples=40)
    with pytest.raises(InputError, match="differ in length"):
        dataclasses.replace(inputs, bias={name: values[:-1] for name, values in inputs.bias.items()})


@pytest.mark.parametrize("key", ["experiment", "samples", "window_s", "true_range_m", "systems", "passed"])
def test_a_check_without_a_required_key_is_refused(make_inputs, key):
    inputs = make_inputs(samples=40)
    with pytest.raises(InputError) as caught:
        dataclasses.replace(inputs, check={k: v for k, v in inputs.check.items() if k != key})
    assert caught.value.where == f"check.{key}"


def test_a_check_without_the_mle_or_a_mean_is_refused(make_inputs):
    inputs = make_inputs(samples=40)
    systems = {k: v for k, v in inputs.check["systems"].items() if k != "mle"}
    with pytest.raises(InputError) as caught:
        dataclasses.replace(inputs, check={**inputs.check, "systems": systems})
    assert caught.value.where == "check.systems.mle"
    pl1 = {k: v for k, v in inputs.check["systems"]["pl1"].items() if k != "inside_after"}
    with pytest.raises(InputError) as caught:
        dataclasses.replace(inputs, check={**inputs.check, "systems": {**inputs.check["systems"], "pl1": pl1}})
    assert caught.value.where == "check.systems.pl1.inside_after"


def test_a_check_with_only_the_mle_is_refused(make_inputs):
    inputs = make_inputs(samples=40)
    with pytest.raises(InputError, match="no system besides the MLE"):
        dataclasses.replace(inputs, check={**inputs.check, "systems": {"mle": inputs.check["systems"]["mle"]}})


def test_a_table_must_map_names_to_columns_of_one_length(make_inputs):
    inputs = make_inputs(samples=40)
    with pytest.raises(InputError, match="expected a mapping of column names to arrays, got list"):
        dataclasses.replace(inputs, fused=list(inputs.fused.values()))
    ragged = {**inputs.fused, "mle_sxy": inputs.fused["mle_sxy"][:-1]}
    with pytest.raises(InputError, match=r"1-D of one length, got shapes \[\(39,\), \(40,\)\]") as caught:
        dataclasses.replace(inputs, fused=ragged)
    assert caught.value.where == "fused"
    with pytest.raises(InputError, match="1-D of one length"):
        dataclasses.replace(inputs, fused={**inputs.fused, "mle_x": np.zeros((40, 2))})


def test_series_come_in_config_order_with_the_mle_last(make_inputs):
    inputs = make_inputs(samples=40)
    assert inputs.systems == ("manipulator", "pl1", "pl2")
    assert inputs.estimates == ("manipulator", "pl1", "pl2", "mle")
    columns = inputs.columns()
    np.testing.assert_array_equal(columns["mle_y"], inputs.fused["mle_y"])
    np.testing.assert_array_equal(columns["pl1_x_corr"], inputs.bias["pl1_x_corr"])
    assert columns["t"] is inputs.positions["t"] and columns["yr_lo"] is inputs.ingest["yr_lo"]


def test_bias_columns_are_found_by_joint_number(make_inputs):
    inputs = make_inputs(samples=40)
    shuffled = {c: inputs.bias[c] for c in ["t", "pl1_bias3", "pl1_bias1", "pl1_bias2", *[c for c in inputs.bias if "corr" in c]]}
    columns = dataclasses.replace(inputs, bias={**shuffled, "pl10_bias1": np.zeros(40)}).bias_columns()
    assert columns == ["pl1_bias1", "pl1_bias2", "pl1_bias3"]
