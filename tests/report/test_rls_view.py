"""The RLS diagnostics as the report shows them: a table per unknown, facts and warnings as sentences."""

from __future__ import annotations

import numpy as np
import pytest
from plpipe.report.rls_view import UnknownRow, named_samples, rls_view, unknown_name
from plpipe.report.timeline import Timeline

TIMES = np.arange(1000) / 250.0  # [s] 4 s at 250 Hz
T = Timeline(TIMES.size, TIMES[0], TIMES[-1], {i: float(TIMES[i]) for i in range(TIMES.size)})
DIAGNOSTICS = {
    "forgetting_factor": 0.999999,
    "engine": "fast",
    "samples": 1000,
    "labels": ["pl1_bias1", "pl1_bias2", "pl2_bias1"],
    "prior_variance": [0.15, 0.15, 1e-10],
    "final_variance": [2.345e-9, 0.1499, 9.9e-11],
    "settled_after": [500, 1000, 0],
    "condition_number": 1.631e8,
    "condition_number_with_prior": 1.446e9,
    "peak_variance_growth": 1.005,
    "peak_variance_growth_label": "pl2_bias1",
    "peak_variance_growth_sample": 999,
    "windup": False,
    "weak_directions": [{"relative": 6.13e-9, "unobservable": True, "held_by_prior": True,
                         "components": [0.577, -0.01, 0.577]}],
    "warnings": ["not settled within the tolerance before the end of the log: pl1_bias2"],
    "trace_theta": [[0.0, 0.0, 0.0]] * 200,
}
FINAL_BIAS = {"pl1_bias1": 4.331e-4, "pl1_bias2": -1.0e-4, "pl2_bias1": 8.25e-13}


def test_one_row_per_unknown_with_bias_settling_time_and_variances():
    view = rls_view(DIAGNOSTICS, T, FINAL_BIAS, {"pl1": "PL 1"})
    assert view.unknowns == (
        UnknownRow("PL 1 Δθ1", "0.4331", "2.00", "0.15", "2.35e-09"),
        UnknownRow("PL 1 Δθ2", "-0.1000", "not settled", "0.15", "0.15"),
        UnknownRow("pl2 Δθ1", "0.0000", "0.00", "1e-10", "9.9e-11"),
    )


def test_facts_are_sentences_and_the_trace_is_not_listed():
    view = rls_view(DIAGNOSTICS, T, FINAL_BIAS)
    assert view.facts[0] == "Forgetting factor λ = 0.999999 (fast engine) over 1000 samples."
    assert view.facts[1].startswith("Condition number of the information matrix: 1.63e+08 (1.45e+09 with the prior P0)")
    assert view.facts[2] == ("No covariance wind-up: the largest variance reached 1.005 times its prior "
                             "(pl2 Δθ1, at t = 4.00 s).")
    assert view.facts[3].startswith("Direction 1 of the bias unknowns is unobservable: it carries 6.1e-09 of the")
    assert "0.577 × pl1 Δθ1 + 0.577 × pl2 Δθ1 - 0.01 × pl1 Δθ2" in view.facts[3]
    assert "The prior P0 pins it" in view.facts[3]
    shown = " ".join(view.facts)
    assert "trace" not in shown and "_" not in shown.replace("pl1_bias", "")  # no snake_case keys
    assert view.warnings == ("Not settled within the tolerance before the end of the log: pl1_bias2.",)
    assert not view.windup and not view.empty


@pytest.mark.parametrize(
    "diagnostics",
    [{}, {"labels": "not a list", "prior_variance": None}, {"labels": [1, 2]}, {"weak_directions": [3, {"x": 1}]}],
)
def test_malformed_or_missing_diagnostics_show_nothing_rather_than_fail(diagnostics):
    view = rls_view(diagnostics, T, {})
    assert view.unknowns == () and view.facts == () and view.empty


def test_missing_entries_of_an_older_bias_stage_read_n_a():
    old = {key: value for key, value in DIAGNOSTICS.items() if key != "final_variance"}
    old["settled_after"] = [10, "x", None]
    rows = rls_view(old, T, {}).unknowns
    assert [row.final_variance for row in rows] == ["n/a"] * 3
    assert [row.settled_after_s for row in rows] == ["0.04", "n/a", "n/a"]
    assert [row.final_bias_mrad for row in rows] == ["n/a"] * 3


def test_windup_is_said_and_a_lone_warning_string_is_one_sentence():
    view = rls_view({**DIAGNOSTICS, "windup": True, "warnings": "covariance wind-up!"}, T, FINAL_BIAS)
    assert view.windup and view.facts[2].startswith("Covariance wind-up: the largest variance reached")
    assert view.warnings == ("Covariance wind-up!",)


@pytest.mark.parametrize(
    ("label", "labels", "shown"),
    [("pl1_bias2", None, "pl1 Δθ2"), ("pl_left_bias10", {"pl_left": "Left"}, "Left Δθ10"), ("unknown3", None, "unknown3")],
)
def test_unknown_names(label, labels, shown):
    assert unknown_name(label, labels) == shown


def test_settled_samples_leave_out_unsettled_and_malformed_entries():
    from plpipe.report.rls_view import settled_samples

    assert settled_samples(DIAGNOSTICS, 1000) == {"pl1_bias1": 500, "pl2_bias1": 0}  # 1000 = not settled
    assert settled_samples({"labels": ["a"], "settled_after": ["x"]}, 10) == {}


def test_named_samples_are_the_settling_peak_and_traced_samples_clipped_to_the_log():
    diagnostics = {**DIAGNOSTICS, "trace_samples": [0, 250, 5000, "x"]}
    assert named_samples(diagnostics, 1000) == {500, 999, 0, 250}  # settled 1000 and traced 5000 clip to 999
    assert named_samples(diagnostics, 0) == set()
    assert named_samples({}, 1000) == set()


def test_times_come_from_the_named_samples_only():
    named = named_samples(DIAGNOSTICS, TIMES.size)
    timeline = Timeline(TIMES.size, TIMES[0], TIMES[-1], {i: float(TIMES[i]) for i in named})
    assert rls_view(DIAGNOSTICS, timeline, FINAL_BIAS) == rls_view(DIAGNOSTICS, T, FINAL_BIAS)
