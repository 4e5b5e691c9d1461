"""Bad input through the command line: one line on stderr, exit 2, nothing lost."""

import os
import subprocess
import sys

import pytest
from click.testing import CliRunner
from plpipe.cli import main

from tests.helpers.builders import base_config, write_experiment


def snapshot(folder):
    return {p.relative_to(folder): (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.rglob("*")) if p.is_file()}


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_ingest_writes_and_reports(tmp_path):
    folder = write_experiment(tmp_path / "raw" / "exp")
    result = invoke("ingest", folder, "--processed", tmp_path / "processed")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "processed" / "exp" / "ingest.parquet").is_file()


def test_bad_input_one_line_exit_2_and_old_output_kept(tmp_path):
    folder = write_experiment(tmp_path / "raw" / "exp")
    processed = tmp_path / "processed"
    assert invoke("ingest", folder, "--processed", processed).exit_code == 0
    before = snapshot(processed)
    raw_before = snapshot(folder)
    (folder / "enc.csv").write_text("t,m1,m2,p1,p2\n0,1,2,3,4\n0.1,1,oops,3,4\n")
    raw_before = snapshot(folder)
    result = invoke("ingest", folder, "--processed", processed)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines() if hasattr(result, "stderr") else result.output.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: ") and "enc.csv:line 3, column m2: not a number: 'oops'" in lines[0]
    assert "Traceback" not in result.output
    assert snapshot(processed) == before  # the previous good output is untouched, no temp files left
    assert snapshot(folder) == raw_before  # raw folders are never written


def test_config_error_exit_2(tmp_path):
    config = base_config()
    config["rls"]["lamda"] = 0.9
    folder = write_experiment(tmp_path / "exp", config)
    result = invoke("ingest", folder, "--processed", tmp_path / "p")
    assert result.exit_code == 2
    assert "experiment.toml:rls.lamda: unknown key 'lamda'" in result.output


def test_usage_error_exit_2(tmp_path):
    result = invoke("ingest", tmp_path, "--lambda", "1.5")
    assert result.exit_code == 2


def test_real_subprocess_and_debug_traceback(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    (folder / "laser.csv").unlink()
    env = dict(os.environ)
    command = [sys.executable, "-m", "plpipe", "ingest", str(folder), "--processed", str(tmp_path / "p")]
    plain = subprocess.run(command, capture_output=True, text=True, env=env)
    assert plain.returncode == 2
    assert plain.stderr.strip().count("\n") == 0 and plain.stderr.startswith("error: ") and "laser.csv: file not found" in plain.stderr
    assert plain.stdout == ""
    debug = subprocess.run([sys.executable, "-m", "plpipe", "--debug", *command[3:]], capture_output=True, text=True, env=env)
    assert debug.returncode != 0 and "Traceback" in debug.stderr


@pytest.mark.parametrize("command", ["simulate", "ingest", "positions", "fuse"])
def test_help_has_an_example(command):
    result = invoke(command, "--help")
    assert result.exit_code == 0 and "Example:" in result.output


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "{tmp}/sim", "--duration", "nan"],
        ["simulate", "{tmp}/sim", "--rate", "nan"],
        ["run", "{exp}", "--lambda", "nan"],
        ["run", "{exp}", "--lambda", "inf"],
        ["resolution", "{exp}", "--at", "0.4,nan,0"],
        ["resolution", "{exp}", "--at", "0.4,inf,0"],
    ],
)
def test_non_finite_options_are_usage_errors(tmp_path, args):
    folder = write_experiment(tmp_path / "exp")
    result = invoke(*[a.format(tmp=tmp_path, exp=folder) for a in args])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert not (tmp_path / "sim").exists()


def test_error_line_with_a_form_feed_in_a_header_stays_one_line(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    text = (folder / "laser.csv").read_text()
    (folder / "laser.csv").write_text(text.replace("L1", "L\x0c1", 1))
    result = invoke("ingest", folder, "--processed", tmp_path / "p")
    assert result.exit_code == 2
    assert len(result.stderr.splitlines()) == 1 and "L\\x0c1" in result.stderr


@pytest.mark.parametrize(("code", "status", "stderr"), [(None, 0, ""), (0, 0, ""), (2, 2, ""), ("bad news", 1, "bad news\n")])
def test_the_command_leaves_with_the_status_the_interpreter_would_give(code, status, stderr):
    """plpipe.cli.entry skips the interpreter's teardown (os._exit): output flushed, status as SystemExit(code) gives."""
    script = (
        "import sys, plpipe.cli as cli\n"
        f"cli.main = lambda: (print('x' * 100000, end=''), sys.exit({code!r}))\n"  # more than a pipe's buffer, unflushed
        "cli.entry()\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout, done.stderr) == (status, "x" * 100000, stderr)


def test_the_command_waits_for_the_removal_of_what_it_replaced(tmp_path):
    """A large file replaced outside a run is removed by a thread: the command waits for it before it leaves."""
    target = tmp_path / "table.bin"
    target.write_bytes(b"o" * (8 << 20))
    script = (
        "import sys, time, plpipe.cli as cli\n"
        "from plpipe.io import atomic\n"
        "slow, atomic._unlink_quietly = atomic._unlink_quietly, lambda path: (time.sleep(0.5), slow(path))\n"
        f"cli.main = lambda: atomic.atomic_write_bytes({str(target)!r}, b'new')\n"
        "cli.entry()\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and sorted(p.name for p in tmp_path.iterdir()) == ["table.bin"]
    assert target.read_bytes() == b"new"
