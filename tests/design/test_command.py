"""``plpipe design`` stage: DESIGN.toml loading, the JSON document, the experiment.toml fragment, errors."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from plpipe.core.kinematics import Chain, position_jacobian
from plpipe.core.resolution import chain_joint_angles, resolution_at_pose
from plpipe.design import config as design_config
from plpipe.design import optimise_design
from plpipe.design.command import FRAGMENT_FILE, REPORT_FILE, experiment_fragment, format_design_summary, run_design
from plpipe.design.config import load_design_config
from plpipe.errors import ConfigError, NumericalError, OutOfReachError
from plpipe.io.config import load_config
from plpipe.io.schemas import load_schema, validate

from tests.helpers.builders import to_toml, toml_value

TOP_KEYS = ["pl1", "pl2", "alpha", "objective", "objective_initial", "objective_table_i", "resolution_m", "ratio", "constraints", "weave"]
PL_KEYS = ["links_m", "base_m", "theta_rad", "phi_rad", "tool_angle_offset_rad"]
EQUALITY_TOL = 1e-6  # [m] the requirement on the equality constraints
MM = 1e3  # [mm/m]


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """The default problem, run once: (out_dir, document)."""
    out_dir = tmp_path_factory.mktemp("design")
    return out_dir, run_design(None, out_dir)


def inline(value):
    """TOML literal of a value, tables inline."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{key} = {inline(item)}" for key, item in value.items()) + "}"
    return toml_value(value)


def design_toml(document):
    """DESIGN.toml text: top-level scalars, [tables] and [[pl]] entries (their tables inline)."""
    lines = [f"{key} = {inline(value)}" for key, value in document.items() if not isinstance(value, (dict, list))]
    for key, value in document.items():
        if isinstance(value, dict):
            lines += [f"[{key}]"] + [f"{k} = {inline(v)}" for k, v in value.items()]
        elif isinstance(value, list):
            for entry in value:
                lines += [f"[[{key}]]"] + [f"{k} = {inline(v)}" for k, v in entry.items()]
    return "\n".join(lines) + "\n"


def write_config(tmp_path, document):
    path = tmp_path / "DESIGN.toml"
    path.write_text(design_toml(document), encoding="utf-8")
    return path


def test_document_has_exactly_the_contract_keys(paper_run):
    _, document = paper_run
    assert list(document) == TOP_KEYS
    for name in ("pl1", "pl2"):
        assert list(document[name]) == PL_KEYS
        assert len(document[name]["links_m"]) == 3 and len(document[name]["base_m"]) == 2 and len(document[name]["theta_rad"]) == 3
    assert list(document["resolution_m"]) == ["manipulator", "mle"]
    assert all(list(document["resolution_m"][k]) == ["x", "y"] for k in ("manipulator", "mle"))
    assert list(document["ratio"]) == ["x", "y"] and list(document["constraints"]) == ["ee_error_m", "length_sum_m"]
    weave = document["weave"]
    assert list(weave) == ["samples", "x_range_m", "resolution_m", "ratio", "min_singular_value_m"]
    assert all(list(weave["resolution_m"][k]) == ["x_max", "y_max"] for k in ("manipulator", "mle"))
    assert list(weave["ratio"]) == ["x_max", "y_max"] and list(weave["min_singular_value_m"]) == ["pl1", "pl2"]
    json.dumps(document, allow_nan=False)  # plain JSON: no numpy types, no NaN


def test_document_values_are_consistent(paper_run):
    _, document = paper_run
    for name in ("pl1", "pl2"):
        pl = document[name]
        assert sum(pl["links_m"]) == pytest.approx(1.15, abs=EQUALITY_TOL)  # L (Eq. 24)
        assert math.cos(pl["phi_rad"] - sum(pl["theta_rad"])) == pytest.approx(1.0, abs=1e-12)  # phi = sum theta
        x = pl["base_m"][0] + sum(l * math.cos(a) for l, a in zip(pl["links_m"], np.cumsum(pl["theta_rad"])))
        y = pl["base_m"][1] + sum(l * math.sin(a) for l, a in zip(pl["links_m"], np.cumsum(pl["theta_rad"])))
        assert math.hypot(x - 0.444, y - 0.050) <= EQUALITY_TOL  # on the weaving centre
        assert math.cos(pl["tool_angle_offset_rad"] - (pl["phi_rad"] + 1.571)) == pytest.approx(1.0, abs=1e-12)
        assert -0.5 - 1e-6 <= pl["tool_angle_offset_rad"] <= 0.5 + 1e-6  # the default bound
    assert document["constraints"]["ee_error_m"] <= EQUALITY_TOL and document["constraints"]["length_sum_m"] <= EQUALITY_TOL
    assert document["objective"] <= document["objective_table_i"] <= document["objective_initial"]
    manipulator, mle = document["resolution_m"]["manipulator"], document["resolution_m"]["mle"]
    assert manipulator["x"] * MM == pytest.approx(6.006e-3, abs=1e-6) and manipulator["y"] * MM == pytest.approx(9.797e-3, abs=1e-6)
    for axis in ("x", "y"):
        assert mle[axis] < manipulator[axis]  # fusion beats the manipulator alone
        assert document["ratio"][axis] == pytest.approx(mle[axis] / manipulator[axis], rel=1e-12)


def test_weave_entry_matches_the_analysis_pose_by_pose(paper_run):
    # Section III-C analysis (resolution_at_pose) at each of the 41 poses of the weave, and an SVD of each PL's J
    _, document = paper_run
    chains = [load_design_config(None).problem.manipulator]
    for name in ("pl1", "pl2"):
        pl = document[name]
        chains.append(Chain(name, tuple(pl["links_m"]), tuple(pl["base_m"]), 0.0, chains[0].resolution_rad, 1.0, pl["tool_angle_offset_rad"], -1))
    x = np.linspace(0.424, 0.464, 41)
    analyses = [resolution_at_pose(chains, value, 0.050, -1.571) for value in x]
    weave = document["weave"]
    assert weave["samples"] == 41 and weave["x_range_m"] == pytest.approx([0.424, 0.464], abs=1e-12)
    manipulator = [(a.systems[0].covariance.resolution_x_m, a.systems[0].covariance.resolution_y_m) for a in analyses]
    mle = [(a.mle.resolution_x_m, a.mle.resolution_y_m) for a in analyses]
    ratio = [(a.ratio_x, a.ratio_y) for a in analyses]
    for key, values in (("manipulator", manipulator), ("mle", mle)):
        assert [weave["resolution_m"][key]["x_max"], weave["resolution_m"][key]["y_max"]] == pytest.approx(np.max(values, axis=0), rel=1e-9)
    assert [weave["ratio"]["x_max"], weave["ratio"]["y_max"]] == pytest.approx(np.max(ratio, axis=0), rel=1e-9)
    assert weave["ratio"]["x_max"] < 1.0 and weave["ratio"]["y_max"] < 1.0  # fusion beats the manipulator over the whole weave
    assert weave["ratio"]["x_max"] >= document["ratio"]["x"] and weave["ratio"]["y_max"] >= document["ratio"]["y"]
    for index, name in enumerate(("pl1", "pl2"), start=1):
        pl = document[name]
        smallest = [np.linalg.svd(position_jacobian(np.array([a.systems[index].theta_rad]), pl["links_m"])[0], compute_uv=False)[-1] for a in analyses]
        assert weave["min_singular_value_m"][name] == pytest.approx(min(smallest), rel=1e-9)
        assert weave["min_singular_value_m"][name] >= design_config.SINGULAR_VALUE_FLOOR_M - 1e-6  # default: designed over the weave


def test_outputs_are_written(paper_run):
    out_dir, document = paper_run
    assert sorted(p.name for p in out_dir.iterdir()) == sorted([REPORT_FILE, FRAGMENT_FILE])  # no temporary file left
    page = (out_dir / REPORT_FILE).read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert f"{document['pl1']['links_m'][0] * MM:.1f}" in page  # the Table I analogue shows the design


def test_fragment_completes_into_a_valid_experiment_and_reproduces_the_postures(paper_run, tmp_path):
    out_dir, document = paper_run
    fragment = tomllib.loads((out_dir / FRAGMENT_FILE).read_text(encoding="utf-8"))
    systems = fragment["system"]
    assert [s["name"] for s in systems] == ["pl1", "pl2"]
    manipulator = {"name": "manipulator", "links_m": [0.335, 0.4395, 0.25], "pulses_per_rev": 1000, "quadrature": 4, "gear_ratio": 100, "weight": 0.5}
    for system in [manipulator, *systems]:
        system.update(file=f"{system['name']}.csv", columns=[f"{system['name']}_{j}" for j in (1, 2, 3)], home_rad=[0.0, 0.0, 0.0])
    experiment = {"schema_version": 1, "system": [manipulator, *systems], "laser": {"file": "laser.csv", "sensor": [{"column": "l1", "y_at_zero_m": 0.0}, {"column": "l2", "y_at_zero_m": 0.0}]}}
    validate(experiment, "experiment", tmp_path / "experiment.toml")
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "experiment.toml").write_text(to_toml(experiment), encoding="utf-8")
    config = load_config(folder)
    for system in config.systems[1:]:
        assert np.rad2deg(system.resolution_rad) == pytest.approx(9.0e-4, rel=1e-12)
        theta = chain_joint_angles(system.chain, 0.444, 0.050, -1.571)[0]  # IK with the fragment's tool offset and elbow
        np.testing.assert_allclose(np.cos(theta - document[system.name]["theta_rad"]), 1.0, atol=1e-12)
        np.testing.assert_allclose(system.links_m, document[system.name]["links_m"], rtol=0, atol=0)


def test_summary_shows_the_design(paper_run):
    _, document = paper_run
    text = format_design_summary(document)
    assert f"{document['pl1']['links_m'][0] * MM:.1f}" in text and f"{document['pl2']['base_m'][1] * MM:.1f}" in text
    assert f"alpha = {document['alpha']:.4f}" in text
    assert f"Table I {document['objective_table_i']:.4f}" in text
    assert "6.01e-03" in text and f"{document['resolution_m']['mle']['y'] * MM:.2e}" in text
    assert f"{document['ratio']['x']:.3f}" in text
    assert f"offset {document['pl1']['tool_angle_offset_rad']:+.3f}" in text
    weave = document["weave"]
    worst = next(line for line in text.splitlines() if "worst over the weave, y" in line)
    assert f"{weave['resolution_m']['mle']['y_max'] * MM:.2e}" in worst and f"{weave['ratio']['y_max']:.3f}" in worst
    assert "41 poses, x 424.0 to 464.0 mm" in text and f"pl2 {weave['min_singular_value_m']['pl2']:.4f}" in text


def test_schema_defaults_are_the_loader_defaults():
    properties = load_schema("design")["properties"]
    expected = {
        ("manipulator", "links_m"): list(design_config.MANIPULATOR_LINKS_M),
        ("manipulator", "weight"): design_config.MANIPULATOR_WEIGHT,
        ("manipulator", "pulses_per_rev"): design_config.PULSES_PER_REV,
        ("manipulator", "gear_ratio"): design_config.GEAR_RATIO,
        ("pose", "x_m"): design_config.WEAVING_CENTRE[0],
        ("pose", "phi_rad"): design_config.WEAVING_CENTRE[2],
        ("weave", "amplitude_m"): design_config.WEAVE_AMPLITUDE_M,
        ("weave", "optimise"): design_config.WEAVE_OPTIMISE,
        ("weave", "points_per_side"): design_config.POINTS_PER_SIDE,
        ("weave", "report_points"): design_config.REPORT_POINTS,
        ("weights", "joints"): list(design_config.JOINT_WEIGHTS),
        ("weights", "alpha"): design_config.ALPHA_WEIGHT,
        ("reference", "alpha_initial"): design_config.ALPHA_INITIAL,
        ("reference", "sigma_r"): [list(row) for row in design_config.SIGMA_R],
        ("bounds", "alpha"): list(design_config.ALPHA_RANGE),
        ("bounds", "singular_value_floor_m"): design_config.SINGULAR_VALUE_FLOOR_M,
        ("bounds", "joint_margin_rad"): design_config.JOINT_MARGIN_RAD,
    }
    for (section, key), value in expected.items():
        assert properties[section]["properties"][key]["default"] == value, f"{section}.{key}"
    pl = load_schema("design")["$defs"]["pl"]["properties"]
    assert pl["links_initial_m"]["default"] == list(design_config.LINKS_INITIAL_M)
    assert pl["length_sum_m"]["default"] == design_config.LENGTH_SUM_M
    assert pl["link_range_m"]["default"] == list(design_config.LINK_RANGE_M)
    assert pl["tool_angle_offset_range_rad"]["default"] == list(design_config.TOOL_ANGLE_OFFSET_RANGE_RAD)


def test_explicit_defaults_give_the_built_in_problem(tmp_path):
    document = {
        "schema_version": 1,
        "manipulator": {"links_m": [0.335, 0.4395, 0.25], "weight": 0.5, "pulses_per_rev": 1000, "quadrature": 4, "gear_ratio": 100},
        "pose": {"x_m": 0.444, "y_m": 0.05, "phi_rad": -1.571},
        "weights": {"joints": [9.0, 0.55, 4.0], "alpha": 40.0},
        "bounds": {"alpha": [1.0, 10.0], "singular_value_floor_m": 0.2, "joint_margin_rad": 0.3},
        "pl": [
            {"name": "pl1", "base_initial_m": [0.0, -0.02], "base_x_range_m": [-0.05, 0.05], "base_y_range_m": [-0.07, 0.03],
             "table_i": {"links_m": [0.246, 0.681, 0.223], "base_m": [0.008, -0.025], "phi_rad": -1.751}},
            {"name": "pl2", "base_initial_m": [0.0, 0.02], "base_x_range_m": [-0.05, 0.05], "base_y_range_m": [-0.03, 0.07],
             "table_i": {"links_m": [0.538, 0.364, 0.248], "base_m": [0.032, 0.0], "phi_rad": -1.563}},
        ],
    }
    loaded = load_design_config(write_config(tmp_path, document)).problem
    built_in = load_design_config(None).problem
    assert loaded.pls[0].base_y_range_m == pytest.approx(built_in.pls[0].base_y_range_m, abs=1e-15)
    assert loaded.manipulator == built_in.manipulator and loaded.weights == built_in.weights and loaded.comparison == built_in.comparison


def test_three_pls_without_comparison(tmp_path):
    document = {"pl": [{"base_initial_m": [0.0, -0.02]}, {"base_initial_m": [0.0, 0.02]}, {"name": "pl_c", "base_initial_m": [0.02, 0.0]}]}
    result = run_design(write_config(tmp_path, document), None)
    assert [k for k in result if k.startswith("pl")] == ["pl1", "pl2", "pl_c"]
    assert result["objective_table_i"] is None
    assert result["constraints"]["ee_error_m"] <= EQUALITY_TOL
    assert result["ratio"]["x"] < 1.0 and result["ratio"]["y"] < 1.0
    assert "Table I n/a" in format_design_summary(result)


def test_finer_pl_encoders_improve_the_fusion(tmp_path, paper_run):
    # PL encoders of Section IV-A, 3.0e-4 deg: the fused ellipse shrinks
    pl = {"pulses_per_rev": 300000, "quadrature": 4, "gear_ratio": 1}
    document = {"pl": [{**pl, "base_initial_m": [0.0, -0.02]}, {**pl, "base_initial_m": [0.0, 0.02]}]}
    result = run_design(write_config(tmp_path, document), None)
    _, paper = paper_run
    assert result["resolution_m"]["manipulator"] == paper["resolution_m"]["manipulator"]
    assert result["ratio"]["x"] < paper["ratio"]["x"] and result["ratio"]["y"] < paper["ratio"]["y"]


def test_per_joint_encoders_reach_the_problem_and_the_fragment(tmp_path):
    pl = {"pulses_per_rev": [300000, 1000, 300000], "quadrature": 4, "gear_ratio": [1, 100, 1]}
    document = {"manipulator": {"pulses_per_rev": [1000, 2000, 1000]}, "pl": [{**pl, "base_initial_m": [0.0, -0.02]}, {"base_initial_m": [0.0, 0.02]}]}
    config = load_design_config(write_config(tmp_path, document))
    np.testing.assert_allclose(np.rad2deg(config.problem.manipulator.resolution_rad), [9.0e-4, 4.5e-4, 9.0e-4], rtol=1e-12)
    np.testing.assert_allclose(np.rad2deg(config.problem.pls[0].resolution_rad), [3.0e-4, 9.0e-4, 3.0e-4], rtol=1e-12)
    np.testing.assert_allclose(np.rad2deg(config.problem.pls[1].resolution_rad), [9.0e-4] * 3, rtol=1e-12)
    result = optimise_design(config.problem)
    fragment = experiment_fragment(config, result.optimum)
    assert "pulses_per_rev = [300000, 1000, 300000]" in fragment and "gear_ratio = [1, 100, 1]" in fragment


@pytest.mark.parametrize(
    "document, error_class, where, message",
    [
        ({"bounds": {"floor": 0.1}}, ConfigError, "bounds.floor", "unknown key"),
        ({"pose": {"x_m": "far"}}, ConfigError, "pose.x_m", "not of type"),
        ({"pl": [{"links_initial_m": [0.5, 0.45, 0.3]}]}, ConfigError, "pl[0].base_initial_m", "required key is missing"),
        ({"pl": [{"name": "mle", "base_initial_m": [0.0, 0.0]}]}, ConfigError, "pl[0].name", "reserved"),
        ({"pl": [{"name": "a", "base_initial_m": [0.0, 0.0]}, {"name": "a", "base_initial_m": [0.0, 0.1]}]}, ConfigError, "pl[1].name", "used twice"),
        ({"pl": [{"base_initial_m": [0.0, 0.0], "table_i": {"links_m": [0.3, 0.5, 0.35], "base_m": [0.0, 0.0], "phi_rad": -1.571}}, {"base_initial_m": [0.0, 0.1]}]},
         ConfigError, "pl[1].table_i", "every PL or for none"),
        ({"pose": {"x_m": 1.5}}, OutOfReachError, "pose", "cannot reach"),
        ({"pl": [{"base_initial_m": [0.0, 0.0], "length_sum_m": 0.36, "links_initial_m": [0.12, 0.12, 0.12], "link_range_m": [0.1, 0.3]}]},
         NumericalError, "pl[0].length_sum_m", "too small"),
        ({"pl": [{"base_initial_m": [0.0, 0.0], "length_sum_m": 0.2}]}, ConfigError, "pl[0].length_sum_m", "cannot be split"),
        ({"pl": [{"base_initial_m": [0.0, 0.0], "tool_angle_offset_range_rad": [-4.0, 0.5]}]}, ConfigError, "pl[0].tool_angle_offset_range_rad[0]", "less than the minimum"),
        ({"pl": [{"base_initial_m": [0.0, 0.0], "tool_angle_offset_range_rad": [0.5, -0.5]}]}, ConfigError, "pl[0].tool_angle_offset_range_rad", "low < high"),
        ({"pl": [{"base_initial_m": [0.0, 0.0], "phi_initial_rad": 0.0}]}, ConfigError, "pl[0].phi_initial_rad", "outside tool_angle_offset_range_rad"),
        ({"weave": {"optimise": False}}, OutOfReachError, "weave.amplitude_m", "set weave.optimise = true"),
        ({"manipulator": {"gear_ratio": [100, 100]}}, ConfigError, "manipulator.gear_ratio", "has 2 values for 3 joints"),
        ({"pl": [{"base_initial_m": [0.0, 0.0], "pulses_per_rev": [1000, 1000, 1000, 1000]}]}, ConfigError, "pl[0].pulses_per_rev", "has 4 values for 3 joints"),
        ({"pl": [{"base_initial_m": [0.0, 0.0], "quadrature": [4, -4, 4]}]}, ConfigError, "pl[0].quadrature[1]", "minimum of 0"),
    ],
)
def test_bad_configs_name_file_and_key(tmp_path, document, error_class, where, message):
    path = write_config(tmp_path, document)
    with pytest.raises(error_class, match=message) as error:
        run_design(path, tmp_path / "out")
    assert error.value.file == str(path.resolve()) and error.value.where == where
    assert str(error.value).startswith(f"{path.resolve()}:{where}: ")
    assert not (tmp_path / "out").exists()  # nothing written on failure


def test_toml_syntax_error_names_the_file(tmp_path):
    path = tmp_path / "DESIGN.toml"
    path.write_text("[pose\nx_m = 1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="TOML syntax error") as error:
        load_design_config(path)
    assert error.value.file == str(path.resolve())


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        run_design(tmp_path / "absent.toml", None)


def test_documented_example_is_a_valid_config(tmp_path):
    text = (Path(__file__).parents[2] / "docs" / "design.md").read_text(encoding="utf-8")
    example = text.split("```toml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "DESIGN.toml"
    path.write_text(example, encoding="utf-8")
    problem = load_design_config(path).problem
    assert [spec.name for spec in problem.pls] == ["pl1", "pl2"] and problem.weave.scope.value == "weave"
    assert np.rad2deg(problem.pls[0].resolution_rad) == pytest.approx(3.0e-4, rel=1e-12)
    assert problem.comparison is not None and problem.pls[1].link_range_m == (0.2, 0.7)
    assert problem.pls[0].tool_angle_offset_range_rad == (-0.3, 0.3) and problem.pls[1].tool_angle_offset_range_rad == (-0.5, 0.5)
