"""Table III (means) and Table II (resolution) from check dicts (read back through pandas, an independent view)."""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest
from plpipe.errors import InputError
from plpipe.report.tables import MEANS_COLUMNS, RESOLUTION_COLUMNS, Table, means_table, resolution_table

from tests.helpers.report_fixtures import check_dict


def frame(table: Table) -> pd.DataFrame:
    return pd.DataFrame(list(table.rows), columns=list(table.columns))

MM_TOL = 1e-9  # [mm] unit conversion only
RATIO_TOL = 1e-12  # [1]


@pytest.fixture
def checks() -> list[dict]:
    first = check_dict("exp-a", 570, (0.3, 5.99), passed=True)
    second = check_dict("exp-b", 100, (1.0, 2.0), passed=False)
    # config order puts the MLE anywhere in the JSON: the table still lists it last
    second["systems"] = {"mle": second["systems"]["mle"], **{k: v for k, v in second["systems"].items() if k != "mle"}}
    return [first, second]


def test_means_table_has_the_contract_columns_and_one_row_per_experiment_and_system(checks):
    table = frame(means_table(checks))
    assert tuple(table.columns) == MEANS_COLUMNS
    assert list(table["experiment"]) == ["exp-a"] * 4 + ["exp-b"] * 4
    assert list(table["system"]) == ["manipulator", "pl1", "pl2", "mle"] * 2


def test_means_are_the_papers_table_iii_in_mm(checks):
    table = frame(means_table(checks)).set_index(["experiment", "system"])
    expected_before = {"manipulator": 50.00, "pl1": 48.40, "pl2": 48.61, "mle": 49.03}
    for system, before in expected_before.items():
        row = table.loc[("exp-a", system)]
        assert row["mean_y_before_mm"] == pytest.approx(before, abs=MM_TOL)
        assert row["mean_y_after_mm"] == pytest.approx(48.70, abs=MM_TOL)
        assert row["true_lo_mm"] == pytest.approx(48.35, abs=MM_TOL)
        assert row["true_hi_mm"] == pytest.approx(48.95, abs=MM_TOL)
        assert bool(row["inside_after"])
    assert list(table.loc["exp-a"]["inside_before"]) == [False, True, True, False]
    assert table.loc[("exp-b", "pl1"), "mean_y_after_mm"] == pytest.approx(48.30, abs=MM_TOL)
    assert not table.loc[("exp-b", "pl1"), "inside_after"]


def test_resolution_table_gives_table_ii_and_ratios_to_the_reference(checks):
    table = frame(resolution_table(checks))
    assert tuple(table.columns) == RESOLUTION_COLUMNS
    rows = table[table["experiment"] == "exp-a"].set_index("system")
    assert list(rows.index) == ["manipulator", "pl1", "pl2", "mle"]
    assert rows.loc["manipulator", "res_x_mm"] == pytest.approx(6.01e-3, rel=1e-12)
    assert rows.loc["mle", "res_y_mm"] == pytest.approx(5.66e-3, rel=1e-12)
    assert rows.loc["manipulator", "ratio_x"] == 1.0 and rows.loc["manipulator", "ratio_y"] == 1.0
    # the check stage's own ratio (Eq. 27-28) is the MLE row's
    ratio = checks[0]["resolution"]["ratio"]
    assert rows.loc["mle", "ratio_x"] == pytest.approx(ratio["x"], abs=RATIO_TOL)
    assert rows.loc["mle", "ratio_y"] == pytest.approx(ratio["y"], abs=RATIO_TOL)
    assert rows.loc["mle", "ratio_x"] == pytest.approx(0.571, abs=5e-4)  # Eq. 27
    assert rows.loc["mle", "ratio_y"] == pytest.approx(0.576, abs=5e-4)  # Eq. 28


@pytest.mark.parametrize("resolution", [None, {"error": "pose out of reach of pl1", "pose": {"x_m": 0.4}}])
def test_an_experiment_without_resolution_gets_empty_rows(checks, resolution):
    checks[1]["resolution"] = resolution
    table = frame(resolution_table(checks))
    missing = table[table["experiment"] == "exp-b"]
    assert list(missing["system"]) == ["manipulator", "pl1", "pl2", "mle"]
    assert np.isnan(missing[list(RESOLUTION_COLUMNS[2:])].to_numpy(dtype=float)).all()
    assert np.isfinite(table[table["experiment"] == "exp-a"]["res_x_mm"]).all()


@pytest.mark.parametrize(
    ("path", "where"),
    [
        (("systems", "pl2", "mean_y_after_m"), "exp-a.systems.pl2.mean_y_after_m"),
        (("true_range_m",), "exp-a.true_range_m"),
        (("experiment",), "experiment"),
    ],
)
def test_a_missing_key_names_its_place(checks, path, where):
    broken = copy.deepcopy(checks[0])
    parent = broken
    for key in path[:-1]:
        parent = parent[key]
    del parent[path[-1]]
    with pytest.raises(InputError) as caught:
        means_table([broken])
    assert caught.value.where == where


def test_a_resolution_entry_without_values_names_its_place(checks):
    del checks[0]["resolution"]["systems"]["pl1"]["resolution_m"]["y"]
    with pytest.raises(InputError) as caught:
        resolution_table(checks)
    assert caught.value.where == "exp-a.resolution.systems.pl1.resolution_m.y"
