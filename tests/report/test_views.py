"""What the page shows: value texts, verdict, diagnostics and provenance views."""

from __future__ import annotations

import numpy as np
import pytest
from plpipe.report.views import metadata_view, provenance_view, resolution_note, value_text, verdict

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
    failed = verdict(check_dict("e", 10, (0.0, 1.0), passed=False), {"pl1": "PL 1"})
    assert failed == {"passed": False, "outside_before": ["manipulator", "MLE"], "outside_after": ["PL 1"], "count": 4}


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


@pytest.mark.parametrize(
    ("metadata", "folder", "title", "declared"),
    [({"id": "sim-07"}, "sim-07b", "sim-07b", "sim-07"), ({"id": "sim-07"}, "sim-07", "sim-07", ""),
     ({}, "run-3", "run-3", ""), ({"id": ""}, "run-3", "run-3", "")],
)
def test_the_title_is_the_output_folder_and_a_different_id_is_shown_beside_it(metadata, folder, title, declared):
    view = metadata_view(metadata, folder)
    assert (view["title"], view["id"]) == (title, declared)
