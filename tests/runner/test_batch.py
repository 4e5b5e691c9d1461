"""plpipe batch: a broken folder among good ones, the summary and index, concurrent batches, locks."""

import fcntl
import json
import select
import shutil
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.simulate.writer import simulate_experiment


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=5, duration_s=3.0, rate_hz=100.0)


def lab(root, simulated, good=("a-good", "b-good"), broken=()):
    """A raw root with good experiments and broken ones (name -> how it is broken)."""
    for name in good:
        shutil.copytree(simulated, root / "raw" / name)
    for name, breakage in broken:
        folder = root / "raw" / "nested" / name
        shutil.copytree(simulated, folder)
        breakage(folder)
    return root / "raw"


def bad_key(folder):
    path = folder / "experiment.toml"
    path.write_text(path.read_text().replace("[rls]", "[rls]\nlamda = 0.5", 1))


def bad_log(folder):
    lines = (folder / "laser.csv").read_text().splitlines()
    lines[5] = lines[5].split(",")[0] + ",oops," + lines[5].split(",", 2)[2]
    (folder / "laser.csv").write_text("\n".join(lines) + "\n")


def batch_args(root, *extra):
    raw = root / "raw"
    return ["batch", str(raw), "--processed", str(root / "processed"), "--reports", str(root / "reports"), *extra]


def test_broken_folder_among_good_ones(tmp_path, simulated):
    lab(tmp_path, simulated, broken=[("c-bad-key", bad_key), ("d-bad-log", bad_log)])
    result = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "2"))
    assert result.exit_code == 1, result.output
    summary = json.loads((tmp_path / "processed" / "batch-summary.json").read_text())
    assert summary["experiments"] == 4 and summary["succeeded"] == 2 and summary["failed"] == 2
    by_name = {r["experiment"]: r for r in summary["results"]}
    assert "experiment.toml:rls.lamda: unknown key 'lamda'" in by_name["nested/c-bad-key"]["error"]
    assert "laser.csv:line 6, column L1: not a number" in by_name["nested/d-bad-log"]["error"]
    for name in ("a-good", "b-good"):
        assert by_name[name]["status"] == "ok" and by_name[name]["check"]["passed"] in (True, False)
        assert (tmp_path / "reports" / name / "report.html").is_file()
    index = (tmp_path / "reports" / "index.html").read_text()
    assert 'href="a-good/report.html"' in index and "unknown key" in index
    assert "FAILED" in result.output  # the failures are reported, one line each


def test_second_batch_recomputes_nothing(tmp_path, simulated):
    lab(tmp_path, simulated)
    first = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "1"))
    assert first.exit_code == 0, first.output
    second = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "1", "-v"))
    assert second.exit_code == 0
    summary = json.loads((tmp_path / "processed" / "batch-summary.json").read_text())
    assert all(r["ran"] == [] for r in summary["results"])
    dry = CliRunner().invoke(main, batch_args(tmp_path, "--dry-run", "--lambda", "0.999"))
    assert dry.exit_code == 0
    assert "a-good: would run bias (its settings" in dry.output


def _plpipe(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "plpipe", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def _stderr_until(proc, text, timeout_s):
    """What the process wrote to stderr up to the line containing ``text`` (or until it exits or time runs out)."""
    seen, deadline = "", time.monotonic() + timeout_s
    while text not in seen and time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], 0.1)
        line = proc.stderr.readline() if ready else ""
        if ready and not line:  # end of file: the process is gone
            break
        seen += line
    return seen


def test_two_concurrent_batches_do_not_corrupt(tmp_path, simulated):
    lab(tmp_path, simulated, good=("a", "b", "c"))
    procs = [_plpipe(*batch_args(tmp_path, "--jobs", "2")) for _ in range(2)]
    outputs = [p.communicate(timeout=240) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    after = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "1"))
    assert after.exit_code == 0
    summary = json.loads((tmp_path / "processed" / "batch-summary.json").read_text())
    assert all(r["ran"] == [] for r in summary["results"]), "both batches left consistent, trusted outputs"
    for name in "abc":
        json.loads((tmp_path / "processed" / name / "check.json").read_text())


def test_a_held_lock_makes_the_other_process_wait_and_say_so(tmp_path, simulated):
    folder = tmp_path / "raw" / "exp"
    shutil.copytree(simulated, folder)
    lock_dir = tmp_path / "processed" / "exp"
    lock_dir.mkdir(parents=True)
    with open(lock_dir / ".lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        proc = _plpipe("check", str(folder), "--processed", str(tmp_path / "processed"))
        said = _stderr_until(proc, "waiting for another plpipe process", timeout_s=120)  # however slow its start-up
        time.sleep(0.5)
        assert proc.poll() is None, "it waits while the lock is held"
        fcntl.flock(handle, fcntl.LOCK_UN)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, said + err
    assert "waiting for another plpipe process" in said


def test_lock_dies_with_its_holder(tmp_path, simulated):
    folder = tmp_path / "raw" / "exp"
    shutil.copytree(simulated, folder)
    lock_dir = tmp_path / "processed" / "exp"
    lock_dir.mkdir(parents=True)
    holder = subprocess.Popen([sys.executable, "-c", f"import fcntl,time; f=open({str(lock_dir / '.lock')!r},'w'); fcntl.flock(f, fcntl.LOCK_EX); print('held', flush=True); time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    holder.kill()  # kill -9: the kernel drops the flock
    holder.wait()
    result = CliRunner().invoke(main, ["check", str(folder), "--processed", str(tmp_path / "processed")])
    assert result.exit_code == 0, result.output


def test_equal_names_in_different_folders_are_processed_side_by_side(tmp_path, simulated):
    for group in ("2026-01", "2026-02"):
        shutil.copytree(simulated, tmp_path / "raw" / group / "run1")
    shutil.copytree(simulated, tmp_path / "raw" / "other")
    result = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "1"))
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "processed" / "batch-summary.json").read_text())
    assert [r["experiment"] for r in summary["results"]] == ["2026-01/run1", "2026-02/run1", "other"]
    for label in ("2026-01/run1", "2026-02/run1", "other"):
        assert json.loads((tmp_path / "processed" / label / "check.json").read_text())["experiment"] == label
        assert (tmp_path / "reports" / label / "report.html").is_file()
    assert not (tmp_path / "processed" / "run1").exists()
    index = (tmp_path / "reports" / "index.html").read_text()
    assert 'href="2026-02/run1/report.html"' in index and "2026-01/</th>" in index
    exported = CliRunner().invoke(main, ["export", str(tmp_path / "processed"), "--table", "means"])
    assert exported.exit_code == 0, exported.output
    assert [line.split(",")[0] for line in exported.output.splitlines()[1::4]] == ["2026-01/run1", "2026-02/run1", "other"]


def test_an_experiment_inside_another_is_refused(tmp_path, simulated):
    shutil.copytree(simulated, tmp_path / "raw" / "outer")
    shutil.copytree(simulated, tmp_path / "raw" / "outer" / "inner")
    result = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "1", "--dry-run"))
    assert result.exit_code == 1, result.output  # one of the two cannot be processed
    assert "outer/inner: " in result.output and "is inside the experiment folder" in result.output
    assert "outer: would run ingest" in result.output


def test_no_experiments_is_a_usage_error(tmp_path):
    (tmp_path / "raw").mkdir()
    result = CliRunner().invoke(main, batch_args(tmp_path))
    assert result.exit_code == 2 and "no experiment.toml" in result.output


def failed_check_with_a_gap(folder):
    """Both lasers 10 mm higher (every mean below the true range) and 8 samples missing from the PL log."""
    path = folder / "experiment.toml"
    path.write_text(path.read_text().replace("y_at_zero_m = 0.048 ", "y_at_zero_m = 0.058 ").replace("y_at_zero_m = 0.0495 ", "y_at_zero_m = 0.0595 "))
    lines = (folder / "pl.csv").read_text().splitlines()
    (folder / "pl.csv").write_text("\n".join(lines[:120] + lines[128:]) + "\n")


def test_quiet_batch_is_silent_until_a_verdict_is_not_passed(tmp_path, simulated):
    lab(tmp_path, simulated)
    quiet = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "2", "-q", "--strict"))
    assert quiet.exit_code == 0 and quiet.stdout == "" and quiet.stderr == ""
    lab(tmp_path, simulated, good=(), broken=[("c-failed", failed_check_with_a_gap)])
    plain = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "1"))
    assert plain.exit_code == 0, plain.output
    lines = plain.stderr.splitlines()
    assert lines[0].startswith("nested/c-failed: ran ingest, positions, fuse, bias, check, report; check failed, 1 warning: After bias removal the mean y of")
    assert lines[1].startswith("nested/c-failed: warning: coverage: pl.csv has 1 gap(s) longer than 5 sample periods")
    assert len(lines) == 2 and "3 experiments succeeded, 1 check(s) not passed" in plain.stdout
    for strict, code in ((), 0), (("--strict",), 1):
        quiet = CliRunner().invoke(main, batch_args(tmp_path, "--jobs", "1", "-q", *strict))
        assert quiet.exit_code == code and quiet.stdout == ""
        quiet_lines = quiet.stderr.splitlines()
        assert len(quiet_lines) == 1 and quiet_lines[0].startswith("nested/c-failed: ran nothing to do; check failed, 1 warning: After bias removal")
    summary = json.loads((tmp_path / "processed" / "batch-summary.json").read_text())
    assert summary["checks_failed"] == 1 and summary["verdicts"] == {"inconsistent": 0, "incomplete": 0, "failed": 1, "passed": 2}
    failed = next(r for r in summary["results"] if r["experiment"] == "nested/c-failed")
    assert failed["check"]["verdict"] == "failed" and failed["check"]["passed"] is False
    assert failed["check"]["reasons"] and failed["check"]["warnings"][0].startswith("coverage: pl.csv has 1 gap(s)")
    index = (tmp_path / "reports" / "index.html").read_text()
    assert 'data-verdict="failed"' in index and index.count('data-verdict="passed"') == 2
    assert "warning: coverage: pl.csv has 1 gap(s)" in index and "After bias removal the mean y of" in index


def test_parallel_local_batch_draws_reports_without_the_forked_worker(monkeypatch):
    from concurrent.futures import Future
    from pathlib import Path

    from plpipe.io.experiment import RunOptions
    from plpipe.runner import batch as batch_module

    seen = []

    class InlinePool:  # stands in for the process pool: runs each task at once, here
        def __init__(self, max_workers):
            self.max_workers = max_workers

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, call, *args):
            future = Future()
            future.set_result(call(*args))
            return future

    def fake_process(folder, options):
        seen.append(options.report_worker)
        return {"folder": str(folder)}

    monkeypatch.setattr(batch_module, "ProcessPoolExecutor", InlinePool)
    monkeypatch.setattr(batch_module, "process_experiment", fake_process)
    options = RunOptions()
    list(batch_module.local_results([Path("a"), Path("b")], options, jobs=2))
    assert seen == [False, False]  # the batch's processes fill the cores
    seen.clear()
    list(batch_module.local_results([Path("a"), Path("b")], options, jobs=1))
    assert seen == [True, True]  # one process: a core is left for the worker
