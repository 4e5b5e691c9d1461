"""experiment.toml: defaults, derived values and one-line errors naming file and key."""

import copy
import math

import pytest
from plpipe.core.rls_settings import RlsEngine, RlsMode
from plpipe.errors import ConfigError
from plpipe.io.config import load_config

from tests.helpers.builders import base_config, to_toml, write_experiment


def test_defaults_and_resolution(tmp_path):
    config = load_config(write_experiment(tmp_path / "exp"))
    manipulator, pl1 = config.systems
    assert config.name == "exp"
    assert manipulator.resolution_rad == pytest.approx((2 * math.pi / (1000 * 4 * 10),) * 2, rel=1e-15)
    assert manipulator.direction == (1, 1) and manipulator.counter_bits == 0
    assert pl1.weight == 1.0 and manipulator.weight == 0.5
    assert pl1.base_m == (0.0, 0.0) and pl1.elbow == -1 and pl1.rls_p0 is None
    assert config.rls.forgetting_factor == 1.0 and config.rls.mode is RlsMode.ONLINE and config.rls.engine is RlsEngine.FAST
    assert config.laser.metres_per_unit == 1e-3
    assert manipulator.chain.resolution_rad == manipulator.resolution_rad


def test_check_tolerances_default_and_read(tmp_path):
    from plpipe.io.config import DEFAULT_MAX_DISAGREEMENT_M, DEFAULT_MIN_COVERAGE

    check = load_config(write_experiment(tmp_path / "default")).check
    assert (check.max_disagreement_m, check.min_coverage) == (DEFAULT_MAX_DISAGREEMENT_M, DEFAULT_MIN_COVERAGE) == (1e-3, 0.9)
    config = base_config()
    config["check"] = {"max_disagreement_m": 2.5e-4, "min_coverage": 1}
    check = load_config(write_experiment(tmp_path / "set", config)).check
    assert (check.max_disagreement_m, check.min_coverage) == (2.5e-4, 1.0)
    from plpipe.io.schemas import load_schema

    schema = load_schema("experiment")["properties"]["check"]["properties"]  # what plpipe init writes
    assert (schema["max_disagreement_m"]["default"], schema["min_coverage"]["default"]) == (DEFAULT_MAX_DISAGREEMENT_M, DEFAULT_MIN_COVERAGE)


def test_encoders_per_joint(tmp_path):
    config = base_config()
    config["system"][1].update(pulses_per_rev=[1000, 2500], quadrature=4, gear_ratio=[10, 1])
    pl1 = load_config(write_experiment(tmp_path / "exp", config)).systems[1]
    assert pl1.pulses_per_rev == (1000.0, 2500.0) and pl1.quadrature == (4.0, 4.0) and pl1.gear_ratio == (10.0, 1.0)
    assert pl1.resolution_rad == pytest.approx((2 * math.pi / 40_000, 2 * math.pi / 10_000), rel=1e-15)
    assert pl1.chain.joint_resolutions_rad.tolist() == list(pl1.resolution_rad)


def test_paper_encoders():
    from plpipe.core.kinematics import encoder_resolution

    # Section IV-A: 360 / (1000 x 4 x 100) = 9.0e-4 deg and 360 / (300000 x 4) = 3.0e-4 deg
    assert math.degrees(encoder_resolution(1000, 4, 100)) == pytest.approx(9.0e-4, rel=1e-12)
    assert math.degrees(encoder_resolution(300_000, 4, 1)) == pytest.approx(3.0e-4, rel=1e-12)


def test_config_hash_ignores_layout(tmp_path):
    a = load_config(write_experiment(tmp_path / "a"))
    folder = write_experiment(tmp_path / "b")
    text = (folder / "experiment.toml").read_text()
    (folder / "experiment.toml").write_text("# a comment\n\n" + text)
    assert load_config(folder).config_hash == a.config_hash


def mutate(path, value):
    """Set (or with value None delete) a dotted key such as 'system.1.links_m'."""
    config = copy.deepcopy(base_config())
    *parents, last = path.split(".")
    node = config
    for part in parents:
        node = node[int(part)] if part.isdigit() else node[part]
    if value is None:
        del node[int(last) if last.isdigit() else last]
    else:
        node[int(last) if last.isdigit() else last] = value
    return config


BAD = [
    ("rls.lamda", 0.9, "rls.lamda", "unknown key 'lamda'"),
    ("rls.lambda", 1.5, "rls.lambda", "1.5"),
    ("rls.lambda", 0.0, "rls.lambda", "0.0"),
    ("rls.lambda", math.nan, "rls.lambda", "must be a finite number, got nan"),
    ("rls.engine", "numba", "rls.engine", "numba"),
    ("rls.mode", "batch", "rls.mode", "batch"),
    ("system.0.name", "mle", "system[0].name", "reserved"),
    ("system.0.name", "Manipulator", "system[0].name", "does not match"),
    ("system.0.label", "", "system[0].label", "should be non-empty"),
    ("system.0.label", "   ", "system[0].label", "does not match"),
    ("system.0.label", 3, "system[0].label", "not of type 'string'"),
    ("system.1.name", "manipulator", "system.name", "used twice"),
    ("system.1.home_rad", [0.1], "system[1].home_rad", "has 1 values but links_m has 2"),
    ("system.1.direction", [1, 1, 1], "system[1].direction", "has 3 values"),
    ("system.1.direction", [1, 2], "system[1].direction[1]", "2"),
    ("system.0.links_m", [0.4, -0.3], "system[0].links_m[1]", "-0.3"),
    ("system.0.pulses_per_rev", None, "system[0].pulses_per_rev", "required key is missing"),
    ("system.1.gear_ratio", [1, 2, 3], "system[1].gear_ratio", "has 3 values for 2 joints"),
    ("system.1.pulses_per_rev", [1000], "system[1].pulses_per_rev", "has 1 values for 2 joints"),
    ("system.0.quadrature", [4, 0], "system[0].quadrature[1]", "minimum of 0"),
    ("system.0.quadrature", [], "system[0].quadrature", "one positive number or a list of one per joint"),
    ("system.0.pulses_per_rev", "1000", "system[0].pulses_per_rev", "one positive number or a list of one per joint"),
    ("system.0.file", "../outside.csv", "system[0].file", "leaves the experiment folder"),
    ("system.0.file", "/etc/passwd", "system[0].file", "relative"),
    ("system.0.counter_bits", 2.5, "system[0].counter_bits", "integer"),
    ("system.0.columns", ["t", "m2"], "system[0].columns", "time column"),
    ("system.1", None, "system", "too short"),
    ("laser.unit", "inch", "laser.unit", "inch"),
    ("laser.sensor.1", None, "laser.sensor", "too short"),
    ("schema_version", 2, "schema_version", "1 was expected"),
    ("check", {"t_start": 5.0, "t_end": 1.0}, "check.t_end", "must be after t_start"),
    ("check", {"max_disagreement_m": 0.0}, "check.max_disagreement_m", "0.0"),
    ("check", {"min_coverage": 1.5}, "check.min_coverage", "1.5"),
    ("check", {"min_coverage": -0.1}, "check.min_coverage", "-0.1"),
    ("check", {"max_disagreement": 1e-3}, "check.max_disagreement", "unknown key"),
    ("experiment.operator", "me", "experiment.operator", "unknown key"),
]


@pytest.mark.parametrize(("path", "value", "where", "words"), BAD, ids=[f"{b[0]}={b[1]}" for b in BAD])
def test_bad_config_names_file_and_key(tmp_path, path, value, where, words):
    folder = write_experiment(tmp_path / "exp", mutate(path, value))
    with pytest.raises(ConfigError) as info:
        load_config(folder)
    error = info.value
    assert error.file == str((folder / "experiment.toml").resolve())
    assert error.where == where
    assert words in error.message
    assert "\n" not in str(error)


def test_toml_syntax_error(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    (folder / "experiment.toml").write_text("schema_version = 1\n[rls\nlambda = 1\n")
    with pytest.raises(ConfigError, match="TOML syntax error"):
        load_config(folder)


def test_missing_config(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_config(tmp_path)


def test_unquoted_toml_date_is_accepted(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    text = (folder / "experiment.toml").read_text().replace('description = "test"', 'description = "test"\ndate = 2026-01-15')
    (folder / "experiment.toml").write_text(text)
    assert load_config(folder).metadata["date"] == "2026-01-15"


def test_round_trip_of_builder():
    import tomllib

    assert tomllib.loads(to_toml(base_config())) == base_config()


def test_a_display_label_is_optional_and_kept_as_written(tmp_path):
    config = base_config()
    config["system"][1]["label"] = "PL 1 (left) <b>"
    manipulator, pl1 = load_config(write_experiment(tmp_path / "exp", config)).systems
    assert manipulator.label is None and pl1.label == "PL 1 (left) <b>"
