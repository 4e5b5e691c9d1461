"""What the page shows: value texts, verdict, diagnostics and provenance views."""

from __future__ import annotations

import numpy as np
import pytest
from plpipe.report.views import diagnostics_view, provenance_view, resolution_note, value_text, verdict

from tests.helpers.report_fixtures import check_dict


@pytest.mark.parametrize(
    ("value", "text"),
    [(True, "yes"), (False, "no"), (None, "n/a"), (np.nan, "n/a"), (12, "12"), (np.int64(7), "7"),
     (1 - 1e-6, "0.999999"), (0.15, "0.15"), (1e-10, "1e-10"), (5000.0, "5000"),  # settings: exact
     (1 / 3, "0.3333"), (163135575.60170206, "1.631e+08"), (4.009288330099523e-05, "4.009e-05"),  # computed
     ({"a": 1.5, "b": [1, None]}, "a: 1.5, b: 1, n/a"), ("x<y", "x<y"), ([], "none"),
     ([[1, 2], [3.5]], "[1, 2], [3.5]")],
)
def test_value_text(value, text):
    assert value_text(value) == text


def test_long_lists_show_head_tail_and_length():
    assert value_text(list(range(11))) == "0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10"
    assert value_text(list(range(200))) == "0, 1, 2, 3, 4, 5, 6, 7, …, 198, 199 (200 values)"
    nested = value_text([[0.5] * 12] * 3)
    assert nested.startswith("[0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, …, 0.5, 0.5 (12 values)], [")


def test_verdict_lists_outside_estimates_before_and_after():
    failed = verdict(check_dict("e", 10, (0.0, 1.0), passed=False))
    assert (failed["verdict"], failed["label"], failed["passed"]) == ("failed", "FAILED", False)
    assert failed["outside_before"] == ["Manipulator", "MLE"] and failed["outside_after"] == ["PL1"] and failed["count"] == 4
    assert failed["reasons"] == check_dict("e", 10, (0.0, 1.0), passed=False)["reasons"]


def test_verdict_shows_the_pairwise_table_and_suspects():
    check = check_dict("e", 10, (0.0, 1.0))
    check["verdict"], check["passed"] = "inconsistent", False
    check["consistency"]["pairs"][1].update(rms_x_m=3e-3, rms_y_m=4e-3, normalised_rms=812.3456, consistent=False)
    check["consistency"]["suspects"] = ["pl2"]
    view = verdict(check)
    assert view["label"] == "INCONSISTENT" and view["suspects"] == ["PL2"] and view["tolerance"] == "1.000"
    assert view["pairs"][1] == {"a": "Manipulator", "b": "PL2", "rms_x": "3.000", "rms_y": "4.000", "rms": "5.000",
                                "normalised": "812.3", "consistent": False}
    assert [row["consistent"] for row in view["pairs"]] == [True, False, True]


def test_diagnostics_are_sorted_into_warnings_entries_and_records():
    view = diagnostics_view(
        {"warnings": ["w1", "w2"], "windup": True, "lambda": 0.5, "eig": [1.0, 2.0],
         "weak": [{"eigenvalue": 1e-3, "components": {"a": 1.0}}, {"eigenvalue": 2e-3, "note": "x"}],
         "nested": {"deep": {"value": 3}}}
    )
    assert view["warnings"] == ["w1", "w2"] and view["windup"] is True
    assert view["entries"] == [("windup", "yes"), ("lambda", "0.5"), ("eig", "1, 2"), ("nested.deep.value", "3")]
    assert view["per_label"] is None
    assert view["records"] == [{"key": "weak", "columns": ["eigenvalue", "components", "note"],
                                "rows": [["0.001", "a: 1", "n/a"], ["0.002", "n/a", "x"]]}]


def test_lists_with_one_value_per_unknown_become_a_table():
    view = diagnostics_view(
        {"labels": ["pl1_bias1", "pl1_bias2"], "prior_variance": [0.15, 1e-10], "settled_after": [10, 0],
         "information_eigenvalues": [1e-3, 5.0], "trace": [1, 2, 3],
         "weak_directions": [{"eigenvalue": 1e-3, "components": [0.71, -0.7]}]}
    )
    assert view["per_label"] == {"columns": ["unknown", "prior_variance", "settled_after"],
                                 "rows": [["pl1_bias1", "0.15", "10"], ["pl1_bias2", "1e-10", "0"]]}
    assert view["entries"] == [("information_eigenvalues", "0.001, 5"), ("trace", "1, 2, 3")]  # sorted, not per unknown
    assert view["records"][0]["rows"] == [["0.001", "pl1_bias1: 0.71, pl1_bias2: -0.7"]]


def test_provenance_lists_known_keys_first_then_the_rest():
    view = provenance_view({"extra": 1, "mode": "joint", "lambda": 1 - 1e-6, "inputs": [{"path": "a", "bytes": 3}]})
    assert view["entries"] == [("lambda", "0.999999"), ("mode", "joint"), ("extra", "1")]
    assert view["inputs"] == [{"path": "a", "sha256": "n/a", "bytes": "3"}]


def test_resolution_note_gives_the_pose_or_the_reason():
    check = check_dict("e", 10, (0.0, 1.0))
    assert resolution_note(check) == {"x_mm": "444.00", "y_mm": "48.70", "phi_rad": "-1.5708", "error": ""}
    check["resolution"] = {"error": "out of reach", "pose": {"x_m": 0.5}}
    assert resolution_note(check) == {"x_mm": "500.00", "y_mm": "n/a", "phi_rad": "n/a", "error": "out of reach"}
    check["resolution"] = None
    assert resolution_note(check) is None
