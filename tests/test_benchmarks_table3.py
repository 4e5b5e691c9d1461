"""Table III from whole columns against the streamed one (benchmarks.table3): equal on a run, different when it must be."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from benchmarks import table3
from benchmarks.measure import python_command, run_measured
from tests.helpers.bench import processed_run, tiny_parquet_experiment


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """processed/ and reports/ folders of a whole plpipe run on a tiny experiment."""
    root = tmp_path_factory.mktemp("table3")
    return processed_run(tiny_parquet_experiment(root), root / "work")


@pytest.fixture
def copy(finished, tmp_path):
    """A scratch copy of the run's processed and report folders."""
    processed, report = (shutil.copytree(folder, tmp_path / folder.parent.name) for folder in finished)
    return processed, report


def test_streamed_table3_equals_the_whole_column_one(finished):
    processed, report = finished
    result = table3.check_table3(processed, report)
    document = json.loads((processed / "check.json").read_text())
    assert result["ok"] and result["flags_equal"]
    assert result["max_abs_difference_m"] <= table3.TOLERANCE_M
    assert result["samples"] == document["samples"] > 0
    assert set(result["copies"]) == {"check.json", "table3_means.csv"}
    assert list(result["whole"]["systems"]) == list(document["systems"]) == ["manipulator", "pl1", "pl2", "mle"]


def test_whole_column_means_are_numpy_means_over_the_window(finished):
    processed, _ = finished
    document = json.loads((processed / "check.json").read_text())
    whole = table3.whole_column_table3(processed, tuple(document["window_s"]), ["pl1"])
    ingest = pq.read_table(processed / "ingest.parquet").to_pandas()
    inside = ingest["t"].between(*document["window_s"]) & ingest["yr_lo"].notna() & ingest["yr_hi"].notna()
    y = pq.read_table(processed / "positions.parquet", columns=["pl1_y"]).column(0).to_numpy()
    assert whole["samples"] == int(inside.sum())
    assert whole["systems"]["pl1"]["mean_y_before_m"] == np.mean(y[inside.to_numpy()])
    assert whole["true_range_m"] == [np.mean(ingest["yr_lo"][inside]), np.mean(ingest["yr_hi"][inside])]


def test_the_check_runs_as_a_separate_process(finished):
    processed, report = finished
    measured = run_measured(python_command("-m", "benchmarks.table3", str(processed), str(report)))
    assert measured.returncode == 0 and measured.json_line()["ok"] is True


def _edit_check(processed, edit):
    path = processed / "check.json"
    document = json.loads(path.read_text())
    edit(document)
    path.write_text(json.dumps(document))


def _edit_csv(report, edit):
    path = report / "tables" / "table3_means.csv"
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    rows = edit(rows)
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _shift_mean(document):
    document["systems"]["pl1"]["mean_y_after_m"] += 2e-12  # [m] twice the tolerance


def _flip_flag(rows):
    rows[0]["inside_before"] = "true" if rows[0]["inside_before"] == "false" else "false"
    return rows


def _drop_mle(rows):
    return [row for row in rows if row["system"] != "mle"]


def _fewer_samples(document):
    document["samples"] -= 1


def _nudge_true_range(rows):
    for row in rows:
        row["true_hi_mm"] = repr(float(row["true_hi_mm"]) + 1e-8)  # [mm]: 1e-11 m
    return rows


def _corrupt_bias_table(processed):
    # one sample of pl2's corrected y inside the window moves by 1 mm: the whole-column mean moves, the streamed copies do not
    path = processed / "bias.parquet"
    table = pq.read_table(path)
    column = table.schema.get_field_index("pl2_y_corr")
    values = table.column(column).to_numpy().copy()
    values[len(values) // 2] += 1e-3
    pq.write_table(table.set_column(column, table.schema.field(column), pa.array(values)), path)


BREAKAGES = {
    "check.json mean after, +2e-12 m": (lambda p, r: _edit_check(p, _shift_mean), {"check.json"}),
    "report CSV inside flag flipped": (lambda p, r: _edit_csv(r, _flip_flag), {"table3_means.csv"}),
    "report CSV without the MLE row": (lambda p, r: _edit_csv(r, _drop_mle), {"table3_means.csv"}),
    "check.json one sample fewer": (lambda p, r: _edit_check(p, _fewer_samples), {"check.json"}),
    "report CSV true range +1e-11 m": (lambda p, r: _edit_csv(r, _nudge_true_range), {"table3_means.csv"}),
    "bias.parquet one corrected y off": (lambda p, r: _corrupt_bias_table(p), {"check.json", "table3_means.csv"}),
}


@pytest.mark.parametrize("breakage", sorted(BREAKAGES))
def test_a_difference_is_caught(copy, breakage):
    processed, report = copy
    damage, failing = BREAKAGES[breakage]
    damage(processed, report)
    result = table3.check_table3(processed, report)
    assert result["ok"] is False
    assert {name for name, c in result["copies"].items() if not c["ok"]} == failing


def test_within_tolerance_passes(copy):
    processed, report = copy
    _edit_check(processed, lambda d: d["systems"]["pl1"].__setitem__("mean_y_after_m", d["systems"]["pl1"]["mean_y_after_m"] + 5e-13))
    assert table3.check_table3(processed, report)["ok"] is True
