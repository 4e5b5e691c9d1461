"""Heavy libraries imported on first use: pyarrow is not imported before a stage needs it."""

import json
import subprocess
import sys
import textwrap

import pytest
from plpipe.io.lazy import LazyModule, lazy_module


def test_the_stand_in_hands_back_the_module_attributes():
    json_module = lazy_module("json")
    assert isinstance(json_module, LazyModule)
    assert json_module.dumps is json.dumps
    assert "json" in repr(json_module)


def test_a_missing_module_or_attribute_fails_at_first_use():
    missing = lazy_module("plpipe_no_such_module")
    with pytest.raises(ModuleNotFoundError):
        missing.anything
    with pytest.raises(AttributeError):
        lazy_module("json").no_such_function


def test_command_start_configuration_and_cache_decisions_do_not_import_pyarrow(tmp_path):
    """What runs before the first stage (the CLI, the runner, experiment.toml) leaves pyarrow unimported."""
    from plpipe.simulate.writer import simulate_experiment

    folder = simulate_experiment(tmp_path / "exp", seed=1, duration_s=1.0, rate_hz=100.0)
    script = textwrap.dedent(f"""
        import sys
        import plpipe.cli
        from plpipe.io.config import load_config
        from plpipe.runner import pipeline
        load_config({str(folder)!r})
        print([name for name in ("pyarrow", "matplotlib", "pandas", "scipy") if name in sys.modules])
    """)
    completed = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert completed.stdout.strip() == "[]"


def test_an_up_to_date_run_imports_no_pyarrow(tmp_path):
    """A no-op `plpipe run` decides from sizes, times and hashes alone."""
    from plpipe.simulate.writer import simulate_experiment

    folder = simulate_experiment(tmp_path / "exp", seed=2, duration_s=1.0, rate_hz=100.0)
    options = ["--processed", str(tmp_path / "processed"), "--reports", str(tmp_path / "reports"), "-q"]
    subprocess.run([sys.executable, "-m", "plpipe", "run", str(folder), *options], check=True, capture_output=True)
    script = textwrap.dedent(f"""
        import atexit, sys
        atexit.register(lambda: print("pyarrow" in sys.modules, file=sys.stderr))
        sys.argv = ["plpipe", "run", {str(folder)!r}, *{options!r}]
        from plpipe.cli import main
        main()
    """)
    completed = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    assert completed.stderr.strip().splitlines()[-1] == "False"
