"""A copied experiment with display labels, run end to end: the report is titled after its folder and
shows the labels, in the page, its figures and its LaTeX table."""

from __future__ import annotations

import shutil

from click.testing import CliRunner
from plpipe.cli import main

from tests.helpers.html_tree import parse
from tests.report.conftest import DEMO


def test_labels_and_the_folder_title_reach_the_report(tmp_path):
    raw = tmp_path / "raw" / "demo-copy"  # a copied folder keeps the [experiment] id of its original
    shutil.copytree(DEMO, raw)
    toml = raw / "experiment.toml"
    text = toml.read_text(encoding="utf-8")
    toml.write_text(text.replace('name = "pl1"                    # a passive link system',
                                 'name = "pl1"\nlabel = "PL 1 (left)"', 1), encoding="utf-8")
    result = CliRunner().invoke(main, ["run", str(raw), "--processed", str(tmp_path / "processed"),
                                       "--reports", str(tmp_path / "reports")])
    assert result.exit_code == 0, result.output
    report = tmp_path / "reports" / "demo-copy"
    tree = parse((report / "report.html").read_text(encoding="utf-8"))
    assert tree.by_id("experiment-title").text().startswith("demo-copy (experiment id ")
    assert tree.by_id("experiment-id").text() == "demo-weaving"
    systems = [row[0] for row in tree.by_id("table-iii").rows()[2:]]
    assert systems == ["manipulator", "PL 1 (left)", "pl2", "MLE", "True value range"]  # none capitalised
    assert "PL 1 (left) Δθ1" in tree.by_id("rls-unknowns").text()
    assert "PL 1 (left)" in (report / "figures" / "fig9_y_before.svg").read_text(encoding="utf-8")
    assert "\nPL 1 (left) & 48.40 & " in (report / "tables" / "table3_means.tex").read_text(encoding="utf-8")
