"""experiment.toml refused before anything runs: non-finite or huge numbers, deep nesting, links, FIFOs, odd names."""

import hashlib
import os

import pytest
from plpipe.errors import ConfigError
from plpipe.io.config import MAX_MAGNITUDE, MAX_NESTING, load_config, plain_document

from tests.helpers.builders import TomlText, base_config, write_experiment


def load_error(tmp_path, edit) -> ConfigError:
    config = base_config()
    edit(config)
    folder = write_experiment(tmp_path / "exp", config)
    with pytest.raises(ConfigError) as caught:
        load_config(folder)
    return caught.value


@pytest.mark.parametrize("literal", ["nan", "+nan", "-nan", "inf", "+inf", "-inf"])
@pytest.mark.parametrize(
    ("key", "where"),
    [
        (("system", 1, "tool_angle_offset_rad"), "system[1].tool_angle_offset_rad"),
        (("system", 0, "base_angle_rad"), "system[0].base_angle_rad"),
        (("system", 1, "weight"), "system[1].weight"),
        (("laser", "sensor", 0, "y_at_zero_m"), "laser.sensor[0].y_at_zero_m"),
        (("rls", "lambda"), "rls.lambda"),
        (("rls", "p0"), "rls.p0"),
    ],
)
def test_non_finite_numbers_are_refused_with_their_key(tmp_path, key, where, literal):
    def edit(config):
        parent = config
        for part in key[:-1]:
            parent = parent[part]
        parent[key[-1]] = TomlText(literal)

    error = load_error(tmp_path, edit)
    assert error.where == where and error.file.endswith("experiment.toml")
    assert error.message == f"must be a finite number, got {'nan' if 'nan' in literal else literal.lstrip('+')}"


@pytest.mark.parametrize(
    ("document", "where", "message"),
    [
        ({"a": [1.0, float("nan")]}, "a[1]", "must be a finite number, got nan"),
        ({"a": {"b": -1.5e12}}, "a.b", "must be at most 1e+12 in magnitude, got -1500000000000.0"),
        ({"a": 10**13}, "a", "must be at most 1e+12 in magnitude, got 10000000000000"),
        ({"a": 2**80}, "a", "must be at most 1e+12 in magnitude, got an integer of 81 bits"),
    ],
)
def test_plain_document_checks_every_number(tmp_path, document, where, message):
    with pytest.raises(ConfigError) as caught:
        plain_document(document, tmp_path / "x.toml")
    assert (caught.value.where, caught.value.message) == (where, message)


def test_plain_document_keeps_good_values(tmp_path):
    import datetime

    document = {"a": [MAX_MAGNITUDE, -MAX_MAGNITUDE, 0, 5e-324, True], "d": datetime.date(2026, 1, 15), "s": "nan"}
    assert plain_document(document, tmp_path / "x.toml") == {"a": [1e12, -1e12, 0, 5e-324, True], "d": "2026-01-15", "s": "nan"}


@pytest.mark.parametrize("depth", [MAX_NESTING + 1, 200, 5000])
def test_deep_nesting_is_one_config_error(tmp_path, depth):
    folder = write_experiment(tmp_path / "exp")
    path = folder / "experiment.toml"
    path.write_text(path.read_text().replace("[experiment]", f"[experiment]\nid = {'[' * depth}{']' * depth}", 1))
    with pytest.raises(ConfigError, match="nested too deeply") as caught:
        load_config(folder)
    assert caught.value.file == str(path)


def test_integer_beyond_pythons_digit_limit_is_a_syntax_error(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    path = folder / "experiment.toml"
    path.write_text(path.read_text() + "x = " + "9" * 5000 + "\n")
    with pytest.raises(ConfigError, match="TOML syntax error: an integer of more than"):
        load_config(folder)


@pytest.mark.parametrize(("key", "value"), [("rls_p0", 5e-324), ("rls_p0", 9.9e-31)])
def test_prior_variance_too_small_to_invert(tmp_path, key, value):
    error = load_error(tmp_path, lambda c: c["system"][1].update({key: value}))
    assert error.where == "system[1].rls_p0" and error.message == f"must be at least 1e-30 rad^2, got {value!r}"


def test_rls_p0_at_the_limit_loads(tmp_path):
    config = base_config()
    config["system"][1]["rls_p0"] = 1e-30
    config["rls"]["p0"] = 1e-30
    loaded = load_config(write_experiment(tmp_path / "exp", config))
    assert loaded.systems[1].rls_p0 == 1e-30 and loaded.rls.p0 == 1e-30


def test_global_p0_too_small(tmp_path):
    error = load_error(tmp_path, lambda c: c["rls"].update(p0=1e-40))
    assert error.where == "rls.p0"


@pytest.mark.parametrize(("pulses", "quadrature", "gear", "refused"), [(1, 1, 1, False), (0.5, 1, 1, True), (1000, 4, 1e-300, True)])
def test_encoder_coarser_than_a_turn_per_count_is_refused(tmp_path, pulses, quadrature, gear, refused):
    config = base_config()
    config["system"][1].update(pulses_per_rev=pulses, quadrature=quadrature, gear_ratio=gear)
    folder = write_experiment(tmp_path / "exp", config)
    if not refused:
        assert load_config(folder).systems[1].resolution_rad == pytest.approx((2 * 3.141592653589793,) * 2, rel=1e-15)  # one r_j per joint
        return
    with pytest.raises(ConfigError, match="more than a turn") as caught:
        load_config(folder)
    assert caught.value.where == "system[1].pulses_per_rev"


def test_laser_time_column_cannot_be_a_sensor(tmp_path):
    def edit(config):
        config["laser"]["time_column"] = "L2"

    error = load_error(tmp_path, edit)
    assert error.where == "laser.sensor[1].column" and "time column 'L2'" in error.message


@pytest.mark.parametrize(("name", "message"), [("la\0ser.csv", "the file name contains a NUL character"), ("l" * 5000 + ".csv", None)])
def test_odd_log_names_are_config_or_input_errors(tmp_path, name, message):
    from plpipe.errors import PlpipeError
    from plpipe.io.logs import read_columns

    config = base_config()
    config["laser"]["file"] = name
    folder = write_experiment(tmp_path / "exp", config)
    if message is not None:
        with pytest.raises(ConfigError) as caught:
            load_config(folder)
        assert caught.value.where == "laser.file" and caught.value.message == message
        return
    laser = load_config(folder).laser  # the name is legal, only the filesystem refuses it
    with pytest.raises(PlpipeError, match="file name too long for the filesystem"):
        read_columns(laser.file, ["t"])


def test_symlinked_experiment_toml_is_refused(tmp_path):
    other = write_experiment(tmp_path / "other")
    folder = write_experiment(tmp_path / "exp")
    (folder / "experiment.toml").unlink()
    (folder / "experiment.toml").symlink_to(other / "experiment.toml")
    with pytest.raises(ConfigError, match="is a symbolic link") as caught:
        load_config(folder)
    assert caught.value.file == str(folder.resolve() / "experiment.toml")
    with pytest.raises(ConfigError, match="is a symbolic link"):
        load_config(folder / "experiment.toml")


def test_symlinked_experiment_folder_still_loads(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    (tmp_path / "alias").symlink_to(folder)
    assert load_config(tmp_path / "alias").folder == folder.resolve()


@pytest.mark.parametrize("kind", ["fifo", "directory"])
def test_config_that_is_not_a_regular_file(tmp_path, kind):
    folder = write_experiment(tmp_path / "exp")
    path = folder / "experiment.toml"
    path.unlink()
    os.mkfifo(path) if kind == "fifo" else path.mkdir()
    with pytest.raises(ConfigError, match="not a regular file"):
        load_config(folder)


def test_source_hash_is_of_the_bytes_parsed(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    data = (folder / "experiment.toml").read_bytes()
    config = load_config(folder)
    (folder / "experiment.toml").write_text("garbage")
    assert config.input_record() == {"path": "experiment.toml", "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}


def test_config_with_nan_writes_nothing(tmp_path):
    from click.testing import CliRunner
    from plpipe.cli import main

    config = base_config()
    config["system"][0]["links_m"] = [TomlText("nan"), 0.3]
    folder = write_experiment(tmp_path / "exp", config)
    result = CliRunner().invoke(main, ["run", str(folder), "--processed", str(tmp_path / "p"), "--reports", str(tmp_path / "r")])
    assert result.exit_code == 2 and "system[0].links_m[0]: must be a finite number, got nan" in result.stderr
    assert not (tmp_path / "p").exists() and not (tmp_path / "r").exists()


def test_document_of_a_valid_config_is_unchanged(tmp_path):
    config = base_config()
    assert load_config(write_experiment(tmp_path / "exp", config)).document["rls"] == config["rls"]
