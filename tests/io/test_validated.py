"""The memo of validated documents: a rerun skips jsonschema, a failure is never remembered, any change is a new name."""

import math
import subprocess
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st
from plpipe.errors import ConfigError
from plpipe.io import config, schemas, validated
from plpipe.io.config import RLS_RULES, check_forgetting_factor, load_config

from tests.helpers.builders import base_config, write_experiment


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(validated.CACHE_VARIABLE, str(folder))
    return folder


def _markers(folder):
    return sorted(p.name for p in (folder / validated.MARKERS).glob("*")) if (folder / validated.MARKERS).is_dir() else []


def _without_jsonschema(monkeypatch):
    monkeypatch.setitem(sys.modules, "jsonschema", None)  # any `import jsonschema` now raises ImportError


def test_a_document_that_passed_is_not_validated_again(tmp_path, cache, monkeypatch):
    experiment = write_experiment(tmp_path / "exp")
    first = load_config(experiment)
    assert len(_markers(cache)) == 1
    _without_jsonschema(monkeypatch)
    again = load_config(experiment)
    assert again.systems == first.systems and again.rls == first.rls


def test_a_failed_document_is_never_remembered(tmp_path, cache, monkeypatch):
    document = base_config()
    document["rls"] = {"lambda": 1.5}
    experiment = write_experiment(tmp_path / "exp", document)
    for _ in range(2):
        with pytest.raises(ConfigError, match="rls.lambda"):
            load_config(experiment)
    assert _markers(cache) == []


def test_an_edit_is_validated_again(tmp_path, cache, monkeypatch):
    experiment = write_experiment(tmp_path / "exp")
    load_config(experiment)
    document = base_config()
    document["rls"] = {"lambda": 2.0}  # out of range: only the schema says so
    write_experiment(tmp_path / "exp", document)
    with pytest.raises(ConfigError, match="rls.lambda"):
        load_config(experiment)


@pytest.mark.parametrize("edit", ["version", "schema", "name"])
def test_the_name_covers_plpipe_the_schema_and_the_document(monkeypatch, edit):
    document = {"a": [1, 2.5, "x"], "b": {"c": True}}
    name = validated.marker_name(document, "experiment", "{}")
    if edit == "version":
        monkeypatch.setattr(validated, "__version__", "0.0.0-other")
        assert validated.marker_name(document, "experiment", "{}") != name
    elif edit == "schema":
        assert validated.marker_name(document, "experiment", '{"type": "object"}') != name
    else:
        assert validated.marker_name(document, "design", "{}") != name


@pytest.mark.parametrize("value", [1, 1.0, "1", True, None, [1], {"1": 1}])
def test_values_that_print_alike_have_different_names(value):
    names = {validated.marker_name({"k": v}, "s", "") for v in [1, 1.0, "1", True, None, [1], {"1": 1}]}
    assert len(names) == 7 and validated.marker_name({"k": value}, "s", "") in names


def test_an_empty_variable_turns_the_memo_off(tmp_path, monkeypatch):
    monkeypatch.setenv(validated.CACHE_VARIABLE, "")
    monkeypatch.chdir(tmp_path)
    load_config(write_experiment(tmp_path / "exp"))
    assert validated.cache_folder() is None
    assert list(tmp_path.rglob(validated.MARKERS)) == []


def test_the_default_folder_follows_xdg(tmp_path, monkeypatch):
    monkeypatch.delenv(validated.CACHE_VARIABLE, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert validated.cache_folder() == tmp_path / "xdg" / "plpipe"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert validated.cache_folder() == tmp_path / "home" / ".cache" / "plpipe"


def test_an_unwritable_cache_only_means_validating_every_time(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(validated.CACHE_VARIABLE, str(blocker / "cache"))
    experiment = write_experiment(tmp_path / "exp")
    load_config(experiment)
    load_config(experiment)
    assert not validated.known_valid(validated.marker_name({}, "experiment", ""))


def test_a_fresh_process_with_a_known_document_does_not_import_jsonschema(tmp_path, cache):
    experiment = write_experiment(tmp_path / "exp")
    load_config(experiment)
    probe = (
        "import sys; from plpipe.io.config import load_config; "
        f"load_config({str(experiment)!r}); print('jsonschema' in sys.modules)"
    )
    shown = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert shown.stdout.strip() == "False"


# --- the forgetting factor's range without jsonschema -------------------------------------------


def _by_the_schema(value):
    """check_forgetting_factor's answer with jsonschema deciding every value."""
    original = config.plainly_in_range
    config.plainly_in_range = lambda *_: False
    try:
        return check_forgetting_factor(value, None, "lambda")
    except ConfigError as error:
        return str(error)
    finally:
        config.plainly_in_range = original


values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-0.1, max_value=1.1),
    st.sampled_from([0, 1, 0.0, 1.0, -0.0, 5e-324, 1 - 1e-16, math.nextafter(1.0, 2.0), True, False]),
    st.integers(-3, 3),
    st.none(),
    st.text(max_size=3),
)


@given(values)
def test_the_fast_range_check_answers_as_the_schema(value):
    try:
        answer = check_forgetting_factor(value, None, "lambda")
    except ConfigError as error:
        answer = str(error)
    assert answer == _by_the_schema(value)
    if config.plainly_in_range(value, RLS_RULES["lambda"]):
        assert isinstance(answer, float)  # only what the schema accepts is let through


def test_a_rule_with_other_keywords_is_left_to_the_schema():
    assert config.plainly_in_range(0.5, {"type": "number", "maximum": 1})
    assert not config.plainly_in_range(0.5, {"type": "number", "maximum": 1, "multipleOf": 0.3})
    assert not config.plainly_in_range(0.5, {"type": "integer"})
    assert not config.plainly_in_range(math.nan, {"type": "number"})


def test_schema_text_is_what_load_schema_parses():
    import json

    assert json.loads(schemas.schema_text("experiment")) == schemas.load_schema("experiment")
