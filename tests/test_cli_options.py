"""CLI conventions: --version, each stage takes only the options it uses, one exit-status rule for run and batch."""

import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from plpipe import __version__
from plpipe.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, exit_status, main
from plpipe.simulate.writer import simulate_experiment

UNUSED = {
    "ingest": ["--lambda", "--mode", "--engine", "--reports"],
    "positions": ["--lambda", "--mode", "--engine", "--reports"],
    "fuse": ["--lambda", "--mode", "--engine", "--reports"],
    "bias": ["--reports"],
    "check": ["--reports"],
}
VALUES = {"--lambda": "0.99", "--mode": "offline", "--engine": "filterpy", "--reports": "r"}
USED = {
    "ingest": [],
    "positions": [],
    "fuse": [],
    "bias": ["--lambda", "--mode", "--engine"],
    "check": ["--lambda", "--mode", "--engine"],
    "report": ["--lambda", "--mode", "--engine", "--reports"],
    "run": ["--lambda", "--mode", "--engine", "--reports", "-q", "-v"],
    "batch": ["--lambda", "--mode", "--engine", "--reports", "-q", "-v"],
}


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], prog_name="plpipe")


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=3, duration_s=3.0, rate_hz=100.0)


def break_laser(folder):
    (folder / "laser.csv").unlink()


def lab(root, simulated, good=(), bad=()):
    """Experiment folders under root/raw: copies of the simulation, the bad ones without their laser log."""
    for name in (*good, *bad):
        shutil.copytree(simulated, root / "raw" / name)
    for name in bad:
        break_laser(root / "raw" / name)
    return [root / "raw" / name for name in (*good, *bad)]


def outputs(root):
    return ["--processed", root / "p", "--reports", root / "r"]


@pytest.mark.parametrize("flag", ["--version", "-V"])
def test_version(flag):
    result = invoke(flag)
    assert result.exit_code == 0
    assert result.output == f"plpipe, version {__version__}\n"


@pytest.mark.parametrize(("command", "option"), [(c, o) for c, options in UNUSED.items() for o in options])
def test_stage_commands_refuse_options_they_do_not_use(tmp_path, command, option):
    result = invoke(command, tmp_path, option, VALUES[option])
    assert result.exit_code == 2
    assert f"No such option '{option}'" in result.output and f"Usage: plpipe {command} " in result.output


@pytest.mark.parametrize(("command", "option"), [(c, o) for c, options in USED.items() for o in options])
def test_commands_list_the_options_they_use(command, option):
    result = invoke(command, "--help")
    assert result.exit_code == 0 and f" {option}" in result.output


@pytest.mark.parametrize(
    ("experiments", "unusable", "gate_failed", "expected"),
    [
        (1, 0, False, EXIT_OK),
        (1, 0, True, EXIT_FAILED),
        (3, 1, False, EXIT_FAILED),
        (3, 1, True, EXIT_FAILED),
        (1, 1, False, EXIT_BAD_INPUT),
        (3, 3, True, EXIT_BAD_INPUT),
    ],
)
def test_exit_status_rule(experiments, unusable, gate_failed, expected):
    assert exit_status(experiments, unusable, gate_failed) == expected


@pytest.mark.parametrize(
    ("good", "bad", "expected"),
    [(("a",), (), EXIT_OK), (("a",), ("b",), EXIT_FAILED), ((), ("b",), EXIT_BAD_INPUT), ((), ("b", "c"), EXIT_BAD_INPUT)],
)
def test_run_and_batch_give_the_same_exit_status(tmp_path, simulated, good, bad, expected):
    folders = lab(tmp_path, simulated, good, bad)
    ran = invoke("run", *folders, *outputs(tmp_path))
    batched = invoke("batch", tmp_path / "raw", "--jobs", "1", *outputs(tmp_path))  # the good ones are up to date now
    assert (ran.exit_code, batched.exit_code) == (expected, expected), ran.output + batched.output
    for result in (ran, batched):
        assert result.output.count("laser.csv: file not found") == len(bad)



@pytest.mark.parametrize(("good", "bad", "expected"), [(("a",), (), EXIT_OK), (("a",), ("b",), EXIT_FAILED), ((), ("b",), EXIT_BAD_INPUT)])
def test_dry_runs_follow_the_same_rule(tmp_path, simulated, good, bad, expected):
    folders = lab(tmp_path, simulated, good, ())
    for name in bad:  # a config error shows in a dry run too (a missing log only when the stage runs)
        shutil.copytree(simulated, tmp_path / "raw" / name)
        toml = tmp_path / "raw" / name / "experiment.toml"
        toml.write_text(toml.read_text().replace("[rls]", "[rls]\nlamda = 0.5", 1))
        folders.append(tmp_path / "raw" / name)
    ran = invoke("run", *folders, *outputs(tmp_path), "--dry-run")
    batched = invoke("batch", tmp_path / "raw", "--jobs", "1", *outputs(tmp_path), "--dry-run")
    assert (ran.exit_code, batched.exit_code) == (expected, expected), ran.output + batched.output
    assert all("would run" in result.output for result in (ran, batched) if good)
    assert not (tmp_path / "p").exists()


def test_run_quiet_prints_nothing_when_all_pass_and_verbose_lists_every_stage(tmp_path, simulated):
    (folder,) = lab(tmp_path, simulated, good=("a",))
    first = invoke("run", folder, *outputs(tmp_path), "-q")
    assert first.exit_code == 0 and first.output == ""
    verbose = invoke("run", folder, *outputs(tmp_path), "-v")
    assert verbose.exit_code == 0
    assert all(f"a: {stage}: up to date" in verbose.output for stage in ("ingest", "positions", "fuse", "bias", "check", "report"))
    assert "a: PASSED" in verbose.output


def test_run_quiet_shows_a_failed_check_and_strict_exits_1(tmp_path, simulated):
    (folder,) = lab(tmp_path, simulated, good=("shifted",))
    toml = folder / "experiment.toml"
    toml.write_text(toml.read_text().replace("y_at_zero_m = 0.048", "y_at_zero_m = 0.058"))  # lasers 10 mm off
    quiet = invoke("run", folder, *outputs(tmp_path), "-q")
    assert quiet.exit_code == 0 and quiet.output.startswith("shifted: FAILED")
    strict = invoke("run", folder, *outputs(tmp_path), "-qq", "--strict")
    assert strict.exit_code == 1 and strict.output == ""


def test_shell_completion_as_the_readme_documents_it():
    script = CliRunner().invoke(main, [], prog_name="plpipe", env={"_PLPIPE_COMPLETE": "bash_source"})
    assert script.exit_code == 0 and "_plpipe_completion()" in script.output and "complete -o nosort -F _plpipe_completion plpipe" in script.output
    env = {"_PLPIPE_COMPLETE": "bash_complete", "COMP_WORDS": "plpipe ingest --", "COMP_CWORD": "2"}
    options = CliRunner().invoke(main, [], prog_name="plpipe", env=env)
    assert options.exit_code == 0
    assert sorted(line.split(",")[1] for line in options.output.splitlines()) == ["--dry-run", "--force", "--help", "--processed", "--raw-root"]


def test_readme_lists_every_command_and_the_exit_status_table():
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    table = readme[readme.index("## Commands and exit status") : readme.index("## Batch and scheduling")]
    missing = [name for name in main.commands if not re.search(rf"`plpipe [^`]*\b{name}\b", table)]
    assert missing == []
    assert all(f"| **{status}** |" in table for status in (EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT))
    assert "_PLPIPE_COMPLETE=bash_source plpipe" in readme and "/opt/plpipe/.venv/bin/plpipe" in readme
