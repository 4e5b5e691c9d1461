"""Issue 17, the output side: what the filesystem refuses, unwritable places, and files outside plpipe's outputs.

Every refusal is exit 2 with one line ``error: <path>: <what was refused>``,
and the outputs of the last good run stay byte-identical.
"""

from __future__ import annotations

import errno
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.io import atomic
from plpipe.runner import lock
from plpipe.simulate.writer import simulate_experiment

from tests.helpers.builders import base_config, write_experiment
from tests.helpers.files import changed, keep_pristine, restore_pristine, snapshot


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A simulated experiment processed once, and a pristine copy of its lab folder."""
    lab = tmp_path_factory.mktemp("lab") / "lab"
    simulate_experiment(lab / "raw" / "exp", seed=6, duration_s=2.0, rate_hz=50.0)
    result = CliRunner().invoke(main, ["run", str(lab / "raw" / "exp"), *roots(lab)])
    assert result.exit_code == 0, result.output
    return keep_pristine(lab)


@pytest.fixture
def lab(done):
    """The processed lab as the module fixture left it."""
    return restore_pristine(done)


def roots(lab: Path) -> list[str]:
    return ["--processed", str(lab / "processed"), "--reports", str(lab / "reports")]


def outputs(lab: Path) -> dict[str, tuple[int, bytes]]:
    """Every output file of the lab (processed and reports)."""
    return {f"{top}/{k}": v for top in ("processed", "reports") for k, v in snapshot(lab / top).items()}


def one_error_line(text: str) -> str:
    lines = text.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in text, text
    return lines[0]


def refuse(monkeypatch, module, name, code: int) -> None:
    """Make ``module.name`` (an os function) fail as the filesystem would, with ``code``."""
    def refused(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(module, name, refused)


@pytest.mark.parametrize(
    ("function", "code"),
    [("fsync", errno.ENOSPC), ("fsync", errno.EFBIG), ("replace", errno.EROFS), ("fsync", errno.EDQUOT)],
)
def test_what_the_disk_refuses_is_one_line_and_outputs_stay(lab, monkeypatch, function, code):
    before = outputs(lab)
    refuse(monkeypatch, atomic.os, function, code)
    result = CliRunner().invoke(main, ["run", str(lab / "raw" / "exp"), "--force", *roots(lab)])
    assert result.exit_code == 2
    line = one_error_line(result.output)
    assert line == f"error: {lab / 'processed' / 'exp' / 'ingest.parquet'}: cannot write: {os.strerror(code)}"
    assert changed(before, outputs(lab)) == set()


def test_a_read_only_processed_folder_is_one_line(lab, monkeypatch):
    before = outputs(lab)
    refuse(monkeypatch, lock.os, "open", errno.EROFS)  # what opening the lock gives on a read-only mount
    result = CliRunner().invoke(main, ["run", str(lab / "raw" / "exp"), "--force", *roots(lab)])
    assert result.exit_code == 2
    assert one_error_line(result.output) == f"error: {lab / 'processed' / 'exp' / '.lock'}: cannot write: Read-only file system"
    assert changed(before, outputs(lab)) == set()


def _limited(limit: int):
    def preexec() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return preexec


def test_a_file_size_limit_in_a_real_process(lab):
    before = outputs(lab)
    target = lab / "processed" / "exp" / "ingest.parquet"
    limit = target.stat().st_size // 2  # [B] the records and check.json are smaller, the table is not
    command = [sys.executable, "-m", "plpipe", "run", str(lab / "raw" / "exp"), "--force", *roots(lab)]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=300, preexec_fn=_limited(limit))
    assert proc.returncode == 2, proc.stderr
    line = one_error_line(proc.stderr)
    assert line.startswith(f"error: {target}: cannot write: ") and "File too large" in line
    assert changed(before, outputs(lab)) == set()


@pytest.mark.skipif(shutil.which("unshare") is None, reason="needs util-linux unshare")
def test_a_really_read_only_processed_folder(lab):
    before = outputs(lab)
    processed = lab / "processed"
    run = " ".join([sys.executable, "-m", "plpipe", "run", str(lab / "raw" / "exp"), "--force", *roots(lab)])
    script = f"mount --bind {processed} {processed} && mount -o remount,bind,ro {processed} && {run}"
    proc = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=300)
    if "mount" in proc.stderr and proc.returncode != 2:
        pytest.skip(f"no private read-only mount here: {proc.stderr.strip()}")
    assert proc.returncode == 2, proc.stderr
    assert one_error_line(proc.stderr) == f"error: {processed / 'exp' / '.lock'}: cannot write: Read-only file system"
    assert changed(before, outputs(lab)) == set()


def test_simulate_into_an_impossible_place(tmp_path):
    result = CliRunner().invoke(main, ["simulate", "/proc/plpipe-x", "--duration", "1", "--rate", "50"])
    assert result.exit_code == 2
    assert one_error_line(result.output) == "error: /proc/plpipe-x: cannot create folder: No such file or directory"


def test_simulate_refuses_an_existing_experiment_unless_overwrite(tmp_path):
    args = ["simulate", str(tmp_path / "exp"), "--duration", "1", "--rate", "50"]
    assert CliRunner().invoke(main, args).exit_code == 0
    before = snapshot(tmp_path)
    again = CliRunner().invoke(main, [*args, "--seed", "1"])
    assert again.exit_code == 2
    assert one_error_line(again.output) == f"error: {tmp_path / 'exp'}: folder already holds a simulated experiment: --overwrite replaces its logs"
    assert changed(before, snapshot(tmp_path)) == set()
    assert CliRunner().invoke(main, [*args, "--seed", "1", "--overwrite"]).exit_code == 0
    assert changed(before, snapshot(tmp_path)) >= {"exp/encoders.csv", "exp/experiment.toml"}
    real = write_experiment(tmp_path / "real")
    refused = CliRunner().invoke(main, ["simulate", str(real), "--overwrite"])
    assert refused.exit_code == 2 and "refusing to overwrite a real experiment" in refused.output


def test_an_os_error_outside_plpipe_mapping_is_still_one_line(lab, monkeypatch):
    def unreadable(folder):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(folder))

    monkeypatch.setattr("plpipe.runner.pipeline.load_config", unreadable)
    result = CliRunner().invoke(main, ["run", str(lab / "raw" / "exp"), *roots(lab)])
    assert result.exit_code == 2
    assert one_error_line(result.output) == f"error: {lab / 'raw' / 'exp'}: Permission denied"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"system": 1, "links_m": [0.4], "columns": ["p1"], "home_rad": [0.5]}, "system[1].links_m: a chain needs at least 2 links"),
        ({"check": {"t_start": 5.0}}, "laser.csv:t: no time in common with the reference log enc.csv inside the check window [5, inf] s"),
        ({"laser_offset_s": 10.0}, "laser.csv:t: no time in common with the reference log enc.csv inside the check window [-inf, inf] s"),
        ({"y_at_zero_m": float("nan")}, "experiment.toml:laser.sensor[0].y_at_zero_m: "),
    ],
)
def test_what_would_fail_late_is_refused_before_any_output(tmp_path, change, message):
    config = base_config()
    if "system" in change:
        config["system"][change.pop("system")].update(change)
    if "check" in change:
        config["check"] = change["check"]
    if "y_at_zero_m" in change:
        config["laser"]["sensor"][0]["y_at_zero_m"] = change["y_at_zero_m"]
    folder = write_experiment(tmp_path / "exp", config)
    if "laser_offset_s" in change:  # the laser logged 10 s after the encoders stopped
        laser = folder / "laser.csv"
        lines = laser.read_text().splitlines()
        shifted = [lines[0]] + [f"{float(t) + change['laser_offset_s']:.2f},{rest}" for t, rest in (line.split(",", 1) for line in lines[1:])]
        laser.write_text("\n".join(shifted) + "\n")
    result = CliRunner().invoke(main, ["run", str(folder), *roots(tmp_path)])
    assert result.exit_code == 2
    assert message in one_error_line(result.output)
    assert not list(tmp_path.glob("processed/**/*.parquet"))


LAYOUTS = [  # (command, processed root, reports root, refused), relative to the lab; each good layout run once
    ("run", "processed", "reports", False),
    ("batch", "out", "out", False),
    ("run", "out", "out/reports", False),
    ("run", "raw/out", "reports", False),  # beside the experiment folder: allowed for run...
    ("batch", "raw/out", "reports", True),  # ...but inside the batch's raw root
    *[(command, processed, reports, True) for command in ("run", "batch")
      for processed, reports in (("raw/exp", "reports"), ("processed", "raw/exp/reports"), (".", "reports"))],
]


@pytest.mark.parametrize(("command", "processed", "reports", "refused"), LAYOUTS)
def test_no_file_outside_plpipe_output_folders_changes(tmp_path, done, command, processed, reports, refused):
    lab = tmp_path / "lab"
    shutil.copytree(restore_pristine(done) / "raw", lab / "raw")
    for folder in (lab, lab / "raw", lab / "raw" / "exp", lab / processed, lab / reports):
        folder.mkdir(parents=True, exist_ok=True)
        for name in (".notes.tmp", f"{atomic.TEMP_PREFIX}user{atomic.TEMP_SUFFIX}", "keep.txt"):
            (folder / name).write_text(f"a user's file in {folder.name}")
    before = snapshot(lab)
    target = lab / "raw" / "exp" if command == "run" else lab / "raw"
    result = CliRunner().invoke(main, [command, str(target), "--processed", str(lab / processed), "--reports", str(lab / reports)])
    assert result.exit_code == (2 if refused else 0), result.output
    owned = {(lab / processed / "exp").resolve(), (lab / reports / "exp").resolve()}
    batch_files = {(lab / processed / "batch-summary.json").resolve(), (lab / reports / "index.html").resolve()}
    outside = {p for p in changed(before, snapshot(lab)) if not _inside_any(lab / p, owned) and (lab / p).resolve() not in batch_files}
    assert outside == set()
    assert refused == (changed(before, snapshot(lab)) == set())


def _inside_any(path: Path, folders: set[Path]) -> bool:
    return any(path.resolve().is_relative_to(folder) for folder in folders)


@pytest.mark.parametrize("command", ["run", "batch"])
def test_rehash_on_the_command_line_finds_a_log_replaced_with_its_old_stamp(lab, command):
    log = lab / "raw" / "exp" / "laser.csv"
    stat = log.stat()
    log.write_bytes(log.read_bytes().replace(b"0.", b"1.", 1))
    os.utime(log, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # as cp -p or touch -r leave it
    target = lab / "raw" / ("exp" if command == "run" else "")
    args = [command, str(target), *roots(lab), "--dry-run"]
    assert "would run" not in CliRunner().invoke(main, args).output
    result = CliRunner().invoke(main, [*args, "--rehash"])
    assert result.exit_code == 0, result.output
    expected = "exp: ingest: would run (input changed: laser.csv)" if command == "run" else "exp: would run ingest (input changed: laser.csv)"
    assert expected in result.output
