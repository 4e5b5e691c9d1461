"""reports/index.html groups the experiments of a batch by the folder holding them below the raw root."""

from pathlib import Path

import pytest
from plpipe.io.experiment import RunOptions
from plpipe.report.index import write_index
from plpipe.runner.batch import batch_summary

from tests.helpers.html_tree import parse

ENTRY = {"mean_y_before_m": 0.05, "mean_y_after_m": 0.0487, "inside_before": False, "inside_after": True}


def result(label: str, reports: Path, error: str | None = None) -> dict:
    if error is not None:
        return {"experiment": label, "status": "failed", "error": error}
    check = {"verdict": "passed", "passed": True, "reasons": [], "warnings": [], "suspects": [],
             "true_range_m": [0.0483, 0.0489], "systems": {"mle": ENTRY}}
    return {"experiment": label, "status": "ok", "error": None, "check": check, "report": str(reports.absolute() / label / "report.html")}


def summary(results: list[dict]) -> dict:
    return batch_summary(results, Path("raw"), RunOptions(), 1.0)


def body_rows(page: str) -> list[list[str]]:
    return parse(page).find_all("tbody")[0].rows()


def test_experiments_are_grouped_by_folder_with_links_below_it(tmp_path):
    reports = tmp_path / "reports"
    results = [result("2026-02/run1", reports), result("2026-01/run1", reports), result("top", reports),
               result("2026-01/run2", reports, error="raw/2026-01/run2/laser.csv:line 3: not a number")]
    page = write_index(summary(results), reports).read_text()
    rows = body_rows(page)
    assert [r[0] for r in rows] == ["./", "top", "2026-01/", "run1", "run2", "2026-02/", "run1"]
    assert rows[4][1:] == ["error", "raw/2026-01/run2/laser.csv:line 3: not a number"]
    links = [a.attrs["href"] for a in parse(page).find_all("a")]
    assert links == ["top/report.html", "2026-01/run1/report.html", "2026-02/run1/report.html"]


@pytest.mark.parametrize("labels", [["a", "b"], ["only"]])
def test_a_flat_batch_has_no_group_rows(tmp_path, labels):
    reports = tmp_path / "reports"
    page = write_index(summary([result(label, reports) for label in labels]), reports).read_text()
    assert [r[0] for r in body_rows(page)] == labels
