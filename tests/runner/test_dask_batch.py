"""plpipe batch --scheduler on a real Dask cluster (a scheduler and workers as subprocesses on 127.0.0.1).

The cluster is shared by the module; the test that kills workers runs last.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from plpipe import __version__
from plpipe.cli import main
from plpipe.simulate.writer import simulate_experiment
from tests.helpers.cluster import free_port, start_cluster
from tests.helpers.outputs import differences, snapshot
from tests.runner.test_batch import bad_key

BATCH_TIMEOUT_S = 240  # [s] generous: the machine is shared
SUMMARY = "processed/batch-summary.json"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=7, duration_s=2.0, rate_hz=100.0)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    pytest.importorskip("distributed")
    running = start_cluster(tmp_path_factory.mktemp("cluster"), workers=2, allowed_failures=1)
    yield running
    running.stop()


def lab(root, simulated, names=("2026-01/run1", "2026-02/run1")):
    for name in names:
        shutil.copytree(simulated, root / "raw" / name)
    return root / "raw"


def plpipe(cwd, *args, env=None):
    """``plpipe ARGS`` as a separate process in ``cwd`` (relative paths: the workers' working directory is not it)."""
    return subprocess.run([sys.executable, "-m", "plpipe", *args], cwd=cwd, capture_output=True, text=True, timeout=BATCH_TIMEOUT_S, env=env)


def batch_args(out, *extra):
    return ["batch", "raw", "--processed", f"{out}/processed", "--reports", f"{out}/reports", *extra]


def batch(cwd, out, *extra):
    return plpipe(cwd, *batch_args(out, *extra))


def results(folder):
    summary = json.loads((folder / SUMMARY).read_text())
    return {r["experiment"]: r for r in summary["results"]}


def same_results(local, cluster):
    drop = ("seconds", "report")
    return [{k: v for k, v in r.items() if k not in drop} for r in local.values()] == [{k: v for k, v in r.items() if k not in drop} for r in cluster.values()]


@pytest.mark.slow
def test_cluster_batch_gives_the_outputs_of_a_local_batch(tmp_path, simulated, cluster):
    lab(tmp_path, simulated)
    bad_key_folder = tmp_path / "raw" / "2026-02" / "broken"
    shutil.copytree(simulated, bad_key_folder)
    bad_key(bad_key_folder)
    local = batch(tmp_path, "local", "--jobs", "2")
    on_cluster = batch(tmp_path, "dask", "--scheduler", cluster.address)
    assert local.returncode == on_cluster.returncode == 1, local.stderr + on_cluster.stderr  # the broken one failed, alone
    mine, theirs = results(tmp_path / "local"), results(tmp_path / "dask")
    assert same_results(mine, theirs)
    assert [name for name, r in theirs.items() if r["status"] == "ok"] == ["2026-01/run1", "2026-02/run1"]
    assert "unknown key 'lamda'" in theirs["2026-02/broken"]["error"]
    summary = json.loads((tmp_path / "dask" / SUMMARY).read_text())
    assert summary["scheduler"] == cluster.address and summary["options"]["processed_root"] == "dask/processed"
    left, right = snapshot(tmp_path / "local"), snapshot(tmp_path / "dask")
    for side in (left, right):
        del side[SUMMARY]
    assert "processed/2026-02/run1/bias.parquet" in left and "reports/2026-01/run1/report.html" in left
    assert differences(left, right) == []
    assert "2026-02/broken: FAILED" in on_cluster.stderr
    assert not list((tmp_path / "dask").rglob(".plpipe-visible-*")), "the visibility markers are removed"
    rerun = batch(tmp_path, "dask", "--scheduler", cluster.address)
    assert rerun.returncode == 1
    assert [r["ran"] for r in results(tmp_path / "dask").values()] == [[], [], []], "a rerun on the cluster trusts what it wrote"


@pytest.mark.slow
def test_env_scheduler_where_nothing_listens_is_one_line_and_exit_2(tmp_path, simulated):
    lab(tmp_path, simulated, names=("a",))
    address = f"tcp://127.0.0.1:{free_port()}"
    started = time.monotonic()
    env = {**os.environ, "PLPIPE_SCHEDULER": address}
    done = plpipe(tmp_path, "batch", "raw", "--connect-timeout", "2", env=env)
    elapsed = time.monotonic() - started
    assert done.returncode == 2
    assert done.stderr.splitlines() == [done.stderr.strip()] and done.stderr.startswith(f"error: {address}: cannot reach the Dask scheduler within 2 s")
    assert elapsed < 2 + 15, "the connect timeout bounds the wait (plus start-up)"
    assert not (tmp_path / "processed" / "a").exists(), "nothing was processed"


@pytest.mark.slow
def test_what_a_worker_cannot_see_is_named_with_the_worker(tmp_path, simulated, cluster):
    from plpipe.errors import ClusterError
    from plpipe.io.experiment import RunOptions
    from plpipe.runner.dask_batch import check_workers, connect, run_one, visibility_markers

    folder = lab(tmp_path, simulated, names=("a",)) / "a"
    options = RunOptions(processed_root=tmp_path / "processed", reports_root=tmp_path / "reports")
    client = connect(cluster.address, 10.0)
    try:
        with visibility_markers(options) as markers:
            check_workers(client, cluster.address, [folder], markers)  # everything is shared here: no error
            with pytest.raises(ClusterError, match=r"not visible at this path on worker tcp://127\.0\.0\.1:\d+") as caught:
                check_workers(client, cluster.address, [tmp_path / "elsewhere" / "exp"], markers)
            assert caught.value.file == str(tmp_path / "elsewhere" / "exp")
            stale = {path: "another batch's token" for path in markers}
            with pytest.raises(ClusterError, match="not visible at this path on worker") as caught:
                check_workers(client, cluster.address, [folder], stale)
            assert caught.value.file == str(tmp_path / "processed")
            # a worker that joins after the check is checked by the task itself, on the same terms
            unseen = client.submit(run_one, str(folder), options, stale, __version__, pure=False).result()
            other = client.submit(run_one, str(folder), options, markers, "0.0.0", pure=False).result()
    finally:
        client.close()
    assert unseen["status"] == "failed" and f"{tmp_path / 'processed'}: not visible at this path on worker tcp://127.0.0.1:" in unseen["error"]
    assert other["status"] == "failed" and f"runs plpipe {__version__}, the batch 0.0.0" in other["error"]
    assert not (tmp_path / "processed" / "a").exists(), "neither task processed the experiment"
    assert not list((tmp_path / "processed").glob(".plpipe-visible-*")), "the markers are removed"


@pytest.mark.slow
def test_profiler_paused_while_a_batch_runs_on_every_worker_and_resumed_after(cluster):
    from plpipe.runner.dask_batch import connect, paused_profiler
    from plpipe.runner.dask_plugin import PROFILER_CALLBACKS

    def sampling(dask_worker):  # defined here, so that it is pickled by value for the workers
        return sorted(name for name in PROFILER_CALLBACKS if name in dask_worker.periodic_callbacks and dask_worker.periodic_callbacks[name].is_running())

    client = connect(cluster.address, 10.0)
    late = None
    try:
        before = client.run(sampling)
        with paused_profiler(client):
            during = client.run(sampling)
            late = cluster.add_worker()  # joins while the batch runs: paused too
            client.wait_for_workers(len(before) + 1, timeout=60)
            joined = client.run(sampling)
        after = client.run(sampling)
    finally:
        client.close()
        if late is not None:
            cluster.workers.remove(late)
            late.terminate()
            late.wait()
    assert len(before) == 2 and all(names == sorted(PROFILER_CALLBACKS) for names in before.values())
    assert list(during.values()) == [[], []] and list(joined.values()) == [[], [], []]
    assert len(after) == 3 and all(names == sorted(PROFILER_CALLBACKS) for names in after.values())


class _Killed(Exception):
    allowed_failures = 1


@pytest.mark.parametrize(
    ("status", "result", "error"),
    [
        ("finished", {"status": "ok", "folder": "/abs/raw/a", "error": None}, None),
        ("error", (_Killed, _Killed("gone"), None), "raw/a: each of the 2 Dask workers that took it died (killed, or out of memory)"),
        ("error", (OSError, OSError("lost connection"), None), "raw/a: the Dask cluster could not run it (OSError: lost connection)"),
        ("cancelled", RuntimeError("cancelled by the scheduler"), "raw/a: the Dask cluster could not run it (RuntimeError: cancelled by the scheduler)"),
    ],
)
def test_outcome_of_each_way_a_task_ends(tmp_path, status, result, error):
    from types import SimpleNamespace

    from plpipe.io.experiment import RunOptions
    from plpipe.runner.dask_batch import _outcome

    outcome = _outcome(SimpleNamespace(status=status), result, Path("raw/a"), RunOptions(raw_root=Path("raw")), _Killed)
    assert outcome["folder"] == "raw/a", "the folder as the batch named it, not the worker's absolute path"
    if error is None:
        assert outcome == {"status": "ok", "folder": "raw/a", "error": None}
    else:
        assert outcome["status"] == "failed" and outcome["experiment"] == "a" and outcome["error"].startswith(error)


@pytest.mark.slow
def test_workers_killed_mid_experiment(tmp_path, simulated, cluster):
    """First death: the task reruns on another worker; second death of the same task: a failed entry."""
    lab(tmp_path, simulated, names=("a", "b", "c"))  # copies of one experiment: their tables must come out equal
    proc = subprocess.Popen([sys.executable, "-m", "plpipe", *batch_args("out", "--scheduler", cluster.address)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    under = (tmp_path / "out" / "processed").resolve()
    victim = cluster.holder_of_a_lock(under, timeout_s=120)
    if victim is None:
        proc.kill()
        pytest.fail(f"no worker took an experiment: {proc.communicate()[1]}")
    worker, lock = victim
    worker.send_signal(signal.SIGKILL)
    worker.wait()  # gone, and its descriptors with it, before anyone is looked for again
    cluster.add_worker(wait=False)  # capacity for the rest; meanwhile the task may already rerun on the other worker
    again = cluster.holder_of_a_lock(under, timeout_s=120, lock=lock)
    assert again is not None, "the killed worker's experiment was taken up again"
    assert again[0] is not worker
    again[0].send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=BATCH_TIMEOUT_S)
    assert proc.returncode == 1, err
    died = lock.parent.name
    by_name = results(tmp_path / "out")
    assert "each of the 2 Dask workers that took it died" in by_name[died]["error"]
    assert [n for n, r in by_name.items() if r["status"] == "ok"] == [n for n in "abc" if n != died]
    rerun = batch(tmp_path, "out", "--jobs", "1")
    assert rerun.returncode == 0, rerun.stderr
    after = results(tmp_path / "out")
    assert after[died]["ran"] != [] and all(after[n]["ran"] == [] for n in after if n != died), "only what the deaths left undone reruns"
    assert not list((tmp_path / "out").rglob(".*.tmp")), "the rerun removed what the killed workers left"
    survivor = next(n for n in "abc" if n != died)
    processed = snapshot(tmp_path / "out" / "processed")
    tables = {k: v for k, v in processed.items() if k.endswith(".parquet")}
    redone = {k: v for k, v in tables.items() if k.startswith(f"{died}/")}
    good = {k.replace(f"{survivor}/", f"{died}/", 1): v for k, v in tables.items() if k.startswith(f"{survivor}/")}
    assert len(redone) == 4 and differences(redone, good) == []


def test_without_dask_scheduler_says_how_to_install(tmp_path, simulated, monkeypatch):
    lab(tmp_path, simulated, names=("a",))
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed raises ImportError
    result = CliRunner().invoke(main, ["batch", str(tmp_path / "raw"), "--scheduler", "tcp://127.0.0.1:8786"])
    assert result.exit_code == 2
    assert result.output.strip() == "error: --scheduler: Dask is not installed: pip install 'plpipe[dask]'"
