"""The experiment.toml template of ``plpipe init``: generated from the schema, listing the logs, refused until filled in."""

import copy
import re
import tomllib

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from plpipe.errors import ConfigError
from plpipe.io import init_template
from plpipe.io.config import load_config
from plpipe.io.placeholders import PLACEHOLDER, placeholder, require_filled_in, unfilled_keys
from plpipe.io.schemas import load_schema

from tests.helpers.builders import base_config, fill_in, to_toml, write_experiment

SCHEMA = load_schema("experiment")
REQUIRED_WITHOUT_DEFAULT = [
    "system[0].name", "system[0].file", "system[0].columns", "system[0].links_m", "system[0].home_rad", "system[0].pulses_per_rev",
    "system[1].name", "system[1].file", "system[1].columns", "system[1].links_m", "system[1].home_rad", "system[1].pulses_per_rev",
    "laser.file", "laser.sensor[0].column", "laser.sensor[0].y_at_zero_m", "laser.sensor[1].column", "laser.sensor[1].y_at_zero_m",
]


def schema_leaves(schema, root, table=""):
    """(table, key) of every key of a schema that is not a table itself; arrays of tables as ``system[]``."""
    for key, item in init_template._resolve(schema, root).get("properties", {}).items():
        child = init_template._resolve(item, root)
        path = f"{table}.{key}" if table else key
        if child.get("type") == "object":
            yield from schema_leaves(child, root, path)
        elif child.get("type") == "array" and init_template._resolve(child.get("items", {}), root).get("type") == "object":
            yield from schema_leaves(child["items"], root, f"{path}[]")
        else:
            yield table, key


KEY_LINE = re.compile(r"(?:# )?([a-z_0-9]+) = ")


def template_keys(text):
    """(table, key) of every key line of a template, commented out or not; ``[[x]]`` tables as ``x[]``."""
    table, keys = "", set()
    for line in text.splitlines():
        if line.startswith("[["):
            table = line[2 : line.index("]]")] + "[]"
        elif line.startswith("["):
            table = line[1 : line.index("]")]
        elif match := KEY_LINE.match(line):
            keys.add((table, match.group(1)))
    return keys


def logs_folder(tmp_path):
    """A folder of logs without experiment.toml (the shape of base_config's)."""
    folder = write_experiment(tmp_path / "exp")
    (folder / "experiment.toml").unlink()
    return folder


def test_unedited_template_names_every_value_to_fill_in(tmp_path):
    folder = logs_folder(tmp_path)
    target, template = init_template.write_template(folder)
    assert list(template.unfilled) == REQUIRED_WITHOUT_DEFAULT
    with pytest.raises(ConfigError) as caught:
        load_config(folder)
    error = caught.value
    assert error.file == str(target.resolve()) and error.where == "system[0].name"
    assert error.message == f"still to fill in (17 value(s) marked '{PLACEHOLDER}' by plpipe init): " + ", ".join(REQUIRED_WITHOUT_DEFAULT)


def test_every_schema_key_is_in_the_template_in_its_table(tmp_path):
    text = init_template.render_template(logs_folder(tmp_path)).text
    expected = set(schema_leaves(SCHEMA, SCHEMA))
    assert len(expected) > 30 and template_keys(text) == expected


def test_defaults_and_optional_keys(tmp_path):
    text = init_template.render_template(logs_folder(tmp_path)).text
    document = tomllib.loads(text)
    assert document["schema_version"] == 1
    assert document["rls"] == {"lambda": 0.999999, "p0": 0.15, "mode": "online", "engine": "fast"}
    assert document["laser"]["unit"] == "mm" and document["laser"]["time_column"] == "t"
    system = document["system"][0]
    assert (system["base_m"], system["quadrature"], system["gear_ratio"], system["elbow"], system["counter_bits"]) == ([0.0, 0.0], 4, 1, -1, 0)
    assert "rls_p0" not in system and "# rls_p0 = ..." in text  # optional, no default: commented out
    assert document["check"] == {} and "# t_start = ..." in text


def test_template_filled_in_loads_as_the_same_experiment(tmp_path):
    original = base_config()
    folder = logs_folder(tmp_path)
    document = fill_in(tomllib.loads(init_template.render_template(folder).text), original)
    assert unfilled_keys(document) == []
    (folder / "experiment.toml").write_text(to_toml(document))
    filled = load_config(folder)
    (tmp_path / "reference").mkdir()
    reference = load_config(write_experiment(tmp_path / "reference" / "exp", copy.deepcopy(original)))
    assert filled.systems == tuple(s.__class__(**{**vars(s), "file": folder / s.file.name}) for s in reference.systems)
    assert (filled.rls, filled.check, filled.metadata) == (reference.rls, reference.check, reference.metadata)
    assert filled.laser.sensors == reference.laser.sensors and filled.laser.unit == reference.laser.unit


def test_logs_are_listed_with_their_columns(tmp_path):
    folder = logs_folder(tmp_path)
    (folder / "sub").mkdir()
    pq.write_table(pa.table({"t": pa.array([0.0, 1.0]), "c1": pa.array([1, 2], pa.int32())}), folder / "sub" / "x.parquet")
    (folder / "broken.parquet").write_bytes(b"not parquet")
    (folder / ".hidden.csv").write_text("t,a\n")
    (folder / "empty.csv").write_text("")
    (folder / "notes.txt").write_text("t,a\n")
    template = init_template.render_template(folder)
    listed = {log.relative: log for log in template.logs}
    assert sorted(listed) == ["broken.parquet", "empty.csv", "enc.csv", "laser.csv", "sub/x.parquet"]
    assert listed["enc.csv"].columns == ("t", "m1", "m2", "p1", "p2")
    assert listed["sub/x.parquet"].columns == ("t (double)", "c1 (int32)")
    assert listed["broken.parquet"].problem.startswith("cannot read")
    assert "#   enc.csv: t, m1, m2, p1, p2" in template.text
    assert "#   sub/x.parquet: t (double), c1 (int32)" in template.text and "#   empty.csv: (no columns)" in template.text
    assert 'found here: broken.parquet, empty.csv, enc.csv, laser.csv, sub/x.parquet"' in template.text


def test_long_column_lists_wrap_between_columns(tmp_path):
    (tmp_path / "wide.csv").write_text(",".join(f"column_{i:03d}" for i in range(40)) + "\n")
    lines = [line for line in init_template.render_template(tmp_path).text.splitlines() if line.startswith(("#   wide.csv:", "#      "))]
    assert len(lines) > 3 and all(len(line) <= init_template.LINE_WIDTH for line in lines)
    assert " ".join(line.removeprefix("#   wide.csv:").removeprefix("#      ") for line in lines).split() == [f"column_{i:03d}," for i in range(39)] + ["column_039"]


def test_keys_added_to_the_schema_appear(tmp_path, monkeypatch):
    schema = copy.deepcopy(SCHEMA)
    system = schema["$defs"]["system"]
    system["properties"]["time_offset_s"] = {"type": "number", "default": 0.0, "description": "Added to the log's times [s]."}
    system["properties"]["serial"] = {"type": "string", "description": "Serial number of the encoder box."}
    system["required"].append("serial")
    schema["properties"]["check"]["properties"]["min_coverage"] = {"type": "number", "minimum": 0, "maximum": 1}
    monkeypatch.setattr(init_template, "load_schema", lambda name: schema)
    template = init_template.render_template(tmp_path)
    document = tomllib.loads(template.text)
    assert document["system"][1]["time_offset_s"] == 0.0 and "system[1].serial" in template.unfilled
    assert document["system"][0]["serial"] == placeholder("Serial number of the encoder box; a text")
    assert "# min_coverage = ...            # optional, no default: a number >= 0 and <= 1" in template.text


@pytest.mark.parametrize(
    ("schema", "words"),
    [
        ({"type": "number", "exclusiveMinimum": 0, "maximum": 1}, "a number > 0 and <= 1"),
        ({"type": "integer", "minimum": 0}, "an integer >= 0"),
        ({"enum": ["mm", "m"]}, 'one of "mm", "m"'),
        ({"const": 1}, "always 1"),
        ({"type": "array", "items": {"enum": [1, -1]}}, "a list of 1 or -1"),
        ({"type": "array", "minItems": 2, "maxItems": 2, "items": {"type": "number"}}, "a list of 2 numbers"),
        ({"type": "array", "minItems": 2, "items": {"type": "string"}}, "a list of texts, at least 2"),
        ({"oneOf": [{"type": "number", "exclusiveMinimum": 0}, {"type": "array", "items": {"type": "number"}}]}, "a number > 0 or a list of numbers"),
        ({"$ref": "#/$defs/relpath"}, "a text"),
    ],
)
def test_constraint_in_words(schema, words):
    assert init_template.constraint(schema, SCHEMA) == words


def test_never_overwrites_unless_forced(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    before = (folder / "experiment.toml").read_bytes()
    with pytest.raises(ConfigError, match="exists already") as caught:
        init_template.write_template(folder)
    assert caught.value.file == str(folder / "experiment.toml")
    assert (folder / "experiment.toml").read_bytes() == before
    init_template.write_template(folder, force=True)
    assert PLACEHOLDER in (folder / "experiment.toml").read_text()
    with pytest.raises(ConfigError, match="not a folder"):
        init_template.write_template(folder / "enc.csv")


@pytest.mark.parametrize(
    ("document", "left"),
    [
        ({"a": 1, "b": "FILL IN: x"}, ["b"]),
        ({"t": {"k": "FILL IN: x", "s": [{"v": 1}, {"v": "FILL IN: y"}]}}, ["t.k", "t.s[1].v"]),
        ({"a": "fill in later", "b": ["FILL IN: inside a list of values is not a key"]}, []),
    ],
)
def test_unfilled_keys(document, left):
    assert unfilled_keys(document) == left
    if left:
        with pytest.raises(ConfigError, match=f"still to fill in .*: {', '.join(left)}".replace("[", r"\[").replace("]", r"\]")):
            require_filled_in(document, "x.toml")
    else:
        require_filled_in(document, "x.toml")
