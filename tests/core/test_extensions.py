"""Choosing a compiled extension or its numpy fallback from an environment variable."""

import pytest
from plpipe.core import _kinematics_kernel
from plpipe.core.extensions import Implementation, load_extension
from plpipe.errors import ConfigError

VARIABLE = "PLPIPE_TEST_KERNEL"


@pytest.mark.parametrize("value", [None, "", "  ", "compiled", " compiled "])
def test_an_installed_extension_is_used_unless_numpy_is_forced(monkeypatch, value):
    if value is None:
        monkeypatch.delenv(VARIABLE, raising=False)
    else:
        monkeypatch.setenv(VARIABLE, value)
    chosen = load_extension("_kinematics_kernel", VARIABLE)
    assert chosen.module is _kinematics_kernel and chosen.reason == "installed"


def test_numpy_forced(monkeypatch):
    monkeypatch.setenv(VARIABLE, "numpy")
    chosen = load_extension("_kinematics_kernel", VARIABLE)
    assert chosen.module is None and chosen.reason == f"{VARIABLE}=numpy"


def test_a_missing_extension_falls_back_unless_required(monkeypatch):
    monkeypatch.delenv(VARIABLE, raising=False)
    chosen = load_extension("_no_such_kernel", VARIABLE)
    assert chosen.module is None and "not installed" in chosen.reason
    monkeypatch.setenv(VARIABLE, Implementation.COMPILED)
    with pytest.raises(ConfigError, match="compiled kernel is not installed") as error:
        load_extension("_no_such_kernel", VARIABLE)
    assert error.value.where == VARIABLE


@pytest.mark.parametrize("value", ["fast", "Compiled", "numpy,compiled", "1"])
def test_other_values_are_refused_naming_the_variable(monkeypatch, value):
    monkeypatch.setenv(VARIABLE, value)
    with pytest.raises(ConfigError, match="must be one of compiled, numpy") as error:
        load_extension("_kinematics_kernel", VARIABLE)
    assert error.value.where == VARIABLE and repr(value) in str(error.value)
