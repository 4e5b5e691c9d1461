"""What the page shows: value texts, verdict, diagnostics and provenance views."""

from __future__ import annotations

import numpy as np
import pytest
from report_fixtures import check_dict

from plpipe.report.context import diagnostics_view, provenance_view, resolution_note, value_text, verdict


@pytest.mark.parametrize(
    ("value", "text"),
    [(True, "yes"), (False, "no"), (None, "n/a"), (np.nan, "n/a"), (12, "12"), (np.int64(7), "7"),
     (0.000123456, "0.0001235"), (1 - 1e-6, "1"), ({"a": 1.5, "b": [1, None]}, "a: 1.5, b: 1, n/a"), ("x<y", "x<y")],
)
def test_value_text(value, text):
    assert value_text(value) == text


def test_precise_value_text_keeps_a_forgetting_factor():
    assert value_text(1 - 1e-6, 12) == "0.999999"


def test_verdict_lists_outside_estimates_before_and_after():
    failed = verdict(check_dict("e", 10, (0.0, 1.0), passed=False))
    assert failed == {"passed": False, "outside_before": ["Manipulator", "MLE"], "outside_after": ["PL1"], "count": 4}


def test_diagnostics_are_sorted_into_warnings_scalars_lists_and_records():
    view = diagnostics_view(
        {"warnings": ["w1", "w2"], "windup": True, "lambda": 0.5, "eig": [1.0, 2.0],
         "weak": [{"eigenvalue": 1e-3, "components": {"a": 1.0}}, {"eigenvalue": 2e-3, "note": "x"}],
         "nested": {"deep": {"value": 3}}}
    )
    assert view["warnings"] == ["w1", "w2"] and view["windup"] is True
    assert view["scalars"] == [("windup", "yes"), ("lambda", "0.5"), ("nested.deep.value", "3")]
    assert view["lists"] == [("eig", ["1", "2"])]
    assert view["records"] == [{"key": "weak", "columns": ["eigenvalue", "components", "note"],
                                "rows": [["0.001", "a: 1", "n/a"], ["0.002", "n/a", "x"]]}]


def test_provenance_lists_known_keys_first_then_the_rest():
    view = provenance_view({"extra": 1, "mode": "joint", "lambda": 0.999999, "inputs": [{"path": "a", "bytes": 3}]})
    assert view["entries"] == [("lambda", "0.999999"), ("mode", "joint"), ("extra", "1")]
    assert view["inputs"] == [{"path": "a", "sha256": "n/a", "bytes": "3"}]


def test_resolution_note_gives_the_pose_or_the_reason():
    check = check_dict("e", 10, (0.0, 1.0))
    assert resolution_note(check) == {"x_mm": "444.00", "y_mm": "48.70", "phi_rad": "-1.5708", "error": ""}
    check["resolution"] = {"error": "out of reach", "pose": {"x_m": 0.5}}
    assert resolution_note(check) == {"x_mm": "500.00", "y_mm": "n/a", "phi_rad": "n/a", "error": "out of reach"}
    check["resolution"] = None
    assert resolution_note(check) is None
