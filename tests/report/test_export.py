"""`plpipe export`: check.json discovery and one table across experiments in every format."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from plpipe.errors import InputError
from plpipe.report.export import TableKind, export_table, load_checks
from plpipe.report.formatting import TableFormat
from plpipe.report.latex_layout import Layout

from tests.helpers.report_fixtures import check_dict


def tiny_check(experiment: str) -> dict:
    """Two estimates, numbers chosen so the mm values are easy to read."""
    entry = {"mean_y_before_m": 0.05, "mean_y_after_m": 0.0487, "inside_before": False, "inside_after": True}
    return {
        "experiment": experiment,
        "samples": 10,
        "window_s": [0.0, 1.0],
        "true_range_m": [0.04835, 0.04895],
        "systems": {"manipulator": entry, "mle": {**entry, "mean_y_before_m": 0.0484, "inside_before": True}},
        "passed": True,
        "resolution": {
            "pose": {"x_m": 0.444, "y_m": 0.05, "phi_rad": -1.5708},
            "systems": {"manipulator": {"theta_rad": [0.1], "sigma_m2": [[1e-12, 0.0], [0.0, 1e-12]],
                                        "resolution_m": {"x": 6.01e-6, "y": 9.83e-6}}},
            "mle": {"sigma_m2": [[1e-12, 0.0], [0.0, 1e-12]], "resolution_m": {"x": 3.43e-6, "y": 5.66e-6}},
            "ratio": {"x": 0.5707, "y": 0.5758},
        },
    }


def write_check(folder: Path, check: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "check.json").write_text(json.dumps(check), encoding="utf-8")
    return folder


MEANS_CSV = (
    "experiment,system,mean_y_before_mm,mean_y_after_mm,true_lo_mm,true_hi_mm,inside_before,inside_after\n"
    "e1,manipulator,50.0,48.7,48.349999999999994,48.95,false,true\n"
    "e1,mle,48.4,48.7,48.349999999999994,48.95,true,true\n"
)
MEANS_LATEX_LONG = (
    "\\begin{tabular}{llrrrrcc}\n"
    "\\toprule\n"
    "experiment & system & mean\\_y\\_before\\_mm & mean\\_y\\_after\\_mm & true\\_lo\\_mm & true\\_hi\\_mm & "
    "inside\\_before & inside\\_after \\\\\n"
    "\\midrule\n"
    "e1 & manipulator & 50.00 & 48.70 & 48.35 & 48.95 & no & yes \\\\\n"
    "e1 & mle & 48.40 & 48.70 & 48.35 & 48.95 & yes & yes \\\\\n"
    "\\bottomrule\n"
    "\\end{tabular}\n"
)
MEANS_MARKDOWN_1 = (
    "| experiment | system | mean_y_before_mm | mean_y_after_mm | true_lo_mm | true_hi_mm "
    "| inside_before | inside_after |\n"
    "| :--- | :--- | ---: | ---: | ---: | ---: | :---: | :---: |\n"
    "| e1 | manipulator | 50.0 | 48.7 | 48.3 | 49.0 | no | yes |\n"
    "| e1 | mle | 48.4 | 48.7 | 48.3 | 49.0 | yes | yes |\n"
)
RESOLUTION_MARKDOWN = (
    "| experiment | system | res_x_mm | res_y_mm | ratio_x | ratio_y |\n"
    "| :--- | :--- | ---: | ---: | ---: | ---: |\n"
    "| e1 | manipulator | 6.01e-03 | 9.83e-03 | 1.00 | 1.00 |\n"
    "| e1 | mle | 3.43e-03 | 5.66e-03 | 0.57 | 0.58 |\n"
)
RESOLUTION_LATEX_ROW = "e1 & mle & $3.43 \\times 10^{-3}$ & $5.66 \\times 10^{-3}$ & 0.571 & 0.576 \\\\\n"


@pytest.mark.parametrize(
    ("kind", "fmt", "decimals", "expected"),
    [
        (TableKind.MEANS, TableFormat.CSV, 2, MEANS_CSV),
        (TableKind.MEANS, TableFormat.LATEX, 2, MEANS_LATEX_LONG),
        (TableKind.MEANS, TableFormat.MARKDOWN, 1, MEANS_MARKDOWN_1),
        (TableKind.RESOLUTION, TableFormat.MARKDOWN, 2, RESOLUTION_MARKDOWN),
    ],
)
def test_exact_table_text_in_the_long_layout(kind, fmt, decimals, expected):
    assert export_table([tiny_check("e1")], kind, fmt, decimals, Layout.LONG) == expected
    if fmt is not TableFormat.LATEX:
        assert export_table([tiny_check("e1")], kind, fmt, decimals) == expected  # long is their default


def test_resolution_latex_prints_table_ii_notation():
    text = export_table([tiny_check("e1")], TableKind.RESOLUTION, TableFormat.LATEX, decimals=3, layout=Layout.LONG)
    assert "e1 & manipulator & $6.010 \\times 10^{-3}$ & $9.830 \\times 10^{-3}$ & 1.000 & 1.000 \\\\\n" in text
    assert text.endswith(RESOLUTION_LATEX_ROW.replace("3.43", "3.430").replace("5.66", "5.660")
                         + "\\bottomrule\n\\end{tabular}\n")


def test_resolution_csv_keeps_full_precision():
    lines = export_table([tiny_check("e1")], TableKind.RESOLUTION, TableFormat.CSV).splitlines()
    assert lines[2] == "e1,mle,0.0034300000000000003,0.00566,0.5707154742096506,0.5757884028484231"


def test_a_processed_root_gives_every_experiment_in_name_order(tmp_path):
    write_check(tmp_path / "b-run", check_dict("b-run", 10, (0.0, 1.0)))
    write_check(tmp_path / "a-run", check_dict("a-run", 10, (0.0, 1.0)))
    (tmp_path / "not-an-experiment").mkdir()
    assert [c["experiment"] for c in load_checks([tmp_path])] == ["a-run", "b-run"]


def test_a_nested_processed_tree_is_searched_at_every_depth_but_not_in_hidden_folders(tmp_path):
    for label in ("2026-02/run1", "2026-01/run1", "2026-01/deep/run3"):
        write_check(tmp_path / label, check_dict(label, 10, (0.0, 1.0)))
    write_check(tmp_path / "2026-01" / "run1" / ".stages", {"stage": "check", "not": "a check"})  # a stage record
    assert [c["experiment"] for c in load_checks([tmp_path])] == ["2026-01/deep/run3", "2026-01/run1", "2026-02/run1"]


def test_experiment_folders_and_roots_mix_in_argument_order(tmp_path):
    one = write_check(tmp_path / "elsewhere" / "z-run", tiny_check("z-run"))
    write_check(tmp_path / "root" / "a-run", tiny_check("a-run"))
    checks = load_checks([one, tmp_path / "root"])
    assert [c["experiment"] for c in checks] == ["z-run", "a-run"]
    table = export_table(checks, TableKind.MEANS, TableFormat.CSV)
    assert [line.split(",")[0] for line in table.splitlines()[1:]] == ["z-run", "z-run", "a-run", "a-run"]


def test_missing_folder_and_folder_without_checks_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not a directory") as caught:
        load_checks([tmp_path / "nope"])
    assert caught.value.file == str(tmp_path / "nope")
    with pytest.raises(InputError, match="no check.json"):
        load_checks([tmp_path])


@pytest.mark.parametrize(("content", "message"), [("{not json", "cannot read"), ("[1, 2]", "JSON object")])
def test_a_broken_check_file_names_the_file(tmp_path, content, message):
    (tmp_path / "check.json").write_text(content, encoding="utf-8")
    with pytest.raises(InputError, match=message) as caught:
        load_checks([tmp_path])
    assert caught.value.file == str(tmp_path / "check.json")


def test_negative_decimals_are_refused():
    with pytest.raises(InputError, match="decimals"):
        export_table([tiny_check("e1")], TableKind.MEANS, TableFormat.LATEX, decimals=-1)
