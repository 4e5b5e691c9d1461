"""Stage caching: what reruns after which change, and interrupted stages."""

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from plpipe.io.experiment import RunOptions
from plpipe.io.parquet import read_table
from plpipe.runner import cache
from plpipe.runner.pipeline import run_experiment, stage_names
from plpipe.simulate.writer import simulate_experiment

ALL = stage_names()
UNTIL_CHECK = ALL[: ALL.index("check") + 1]  # most tests skip the report: drawing it is the slow part


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=3, duration_s=4.0, rate_hz=100.0)


@pytest.fixture
def experiment(simulated, tmp_path):
    folder = tmp_path / "raw" / "exp"
    shutil.copytree(simulated, folder)
    return folder


def options(tmp_path, **kwargs):
    return RunOptions(processed_root=tmp_path / "processed", reports_root=tmp_path / "reports", **kwargs)


def ran(folder, tmp_path, until="check", **kwargs):
    return run_experiment(folder, options(tmp_path, **kwargs), until=until).ran


def test_unchanged_rerun_runs_nothing(experiment, tmp_path):
    assert ran(experiment, tmp_path, until=None) == ALL
    assert ran(experiment, tmp_path, until=None) == []
    assert ran(experiment, tmp_path, force=True) == UNTIL_CHECK


def test_lambda_change_reruns_bias_and_after(experiment, tmp_path):
    ran(experiment, tmp_path)
    assert ran(experiment, tmp_path, forgetting_factor=0.9999) == ["bias", "check"]
    assert ran(experiment, tmp_path, forgetting_factor=0.9999) == []
    text = (experiment / "experiment.toml").read_text().replace("lambda = 0.999999", "lambda = 0.99999")
    (experiment / "experiment.toml").write_text(text)
    assert ran(experiment, tmp_path) == ["bias", "check"]


def test_description_change_reruns_only_report(experiment, tmp_path):
    ran(experiment, tmp_path, until=None)
    path = experiment / "experiment.toml"
    path.write_text(path.read_text().replace('id = "demo-weaving"', 'id = "renamed"', 1).replace("[experiment]", "[experiment]\ndate = \"2026-02-01\"", 1))
    assert ran(experiment, tmp_path, until=None) == ["report"]


def test_edited_log_reruns_everything(experiment, tmp_path):
    ran(experiment, tmp_path)
    frame = pd.read_csv(experiment / "encoders.csv")
    frame.loc[10, "m2"] += 5
    frame.to_csv(experiment / "encoders.csv", index=False)
    assert ran(experiment, tmp_path) == UNTIL_CHECK


def test_touched_but_identical_log_reruns_nothing(experiment, tmp_path):
    ran(experiment, tmp_path)
    path = experiment / "laser.csv"
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))
    assert ran(experiment, tmp_path) == []


def test_plpipe_version_change_reruns_everything(experiment, tmp_path, monkeypatch):
    ran(experiment, tmp_path)
    monkeypatch.setattr(cache, "__version__", "99.0")
    assert ran(experiment, tmp_path) == UNTIL_CHECK


def test_damaged_output_is_redone(experiment, tmp_path):
    ran(experiment, tmp_path, until=None)
    fused = tmp_path / "processed" / "exp" / "fused.parquet"
    fused.unlink()
    # fuse is redone; its new output is identical, so check and report stay up to date
    assert ran(experiment, tmp_path, until=None) == ["fuse"]
    report = tmp_path / "reports" / "exp" / "report.html"
    report.write_text("tampered")
    assert ran(experiment, tmp_path, until=None) == ["report"]
    assert "tampered" not in report.read_text()


def test_dry_run_says_what_and_why_and_writes_nothing(experiment, tmp_path):
    result = run_experiment(experiment, options(tmp_path, dry_run=True))
    assert [s.name for s in result.stages if s.ran] == ALL  # a dry run looks at every stage
    assert result.stages[0].reason == "never run (no record)"
    assert not (tmp_path / "processed").exists()
    ran(experiment, tmp_path, until=None)
    result = run_experiment(experiment, options(tmp_path, dry_run=True, forgetting_factor=0.999))
    reasons = {s.name: s.reason for s in result.stages if s.ran}
    assert list(reasons) == ["bias", "check", "report"]
    assert "settings" in reasons["bias"]


KILLER = """
import os, signal, sys
import pyarrow.parquet as pq
from plpipe.io.experiment import RunOptions
from plpipe.runner.pipeline import run_experiment
original = pq.ParquetWriter.write_batch
def write_then_die(self, batch, *args, **kwargs):
    original(self, batch, *args, **kwargs)
    os.kill(os.getpid(), signal.SIGKILL)  # kill -9 in the middle of writing {target}
if "{target}" == "bias":
    from plpipe.stages import bias as module
else:
    from plpipe.stages import positions as module
module.write_chunks.__globals__["pq"].ParquetWriter.write_batch = write_then_die
run_experiment(sys.argv[1], RunOptions(processed_root=sys.argv[2], reports_root=sys.argv[3], forgetting_factor={lam}), until="check")
"""


@pytest.mark.parametrize("target", ["positions", "bias"])
def test_kill_9_while_writing_then_rerun(experiment, tmp_path, target):
    ran(experiment, tmp_path)
    processed = tmp_path / "processed" / "exp"
    good = {name: read_table(processed / f"{name}.parquet") for name in ("positions", "bias")}
    if target == "positions":  # make positions rerun: edit the geometry slightly
        path = experiment / "experiment.toml"
        path.write_text(path.read_text().replace("links_m = [0.335, 0.4395, 0.25]", "links_m = [0.335, 0.4395, 0.2501]", 1))
    code = KILLER.format(target=target, lam=0.9999 if target == "bias" else None)
    proc = subprocess.run([sys.executable, "-c", code, str(experiment), str(tmp_path / "processed"), str(tmp_path / "reports")])
    assert proc.returncode == -signal.SIGKILL
    # the interrupted stage left its previous output untouched (a temp file may remain)
    pd.testing.assert_frame_equal(read_table(processed / f"{target}.parquet"), good[target])
    # the next run does not trust it: the stage and those after it are redone
    lam = 0.9999 if target == "bias" else None
    again = ran(experiment, tmp_path, forgetting_factor=lam)
    assert again[0] == target and again[-1] == "check"
    assert not list(processed.glob(".*.tmp")), "stale temporary files are cleaned up"
    assert ran(experiment, tmp_path, forgetting_factor=lam) == []


def test_each_file_is_hashed_once_per_version(experiment, tmp_path, monkeypatch):
    from plpipe.io import provenance

    hashed = []
    monkeypatch.setattr(provenance, "_HASHED", {})  # a fresh process
    monkeypatch.setattr(provenance, "open", lambda path, mode: hashed.append(str(path)) or open(path, mode), raising=False)
    ran(experiment, tmp_path, until=None)
    assert len(hashed) == len(set(hashed)), "a raw log is read by the cache and the provenance"
    assert any(h.endswith(".csv") for h in hashed)
    assert not any("/processed/" in h and h.endswith(".parquet") for h in hashed), "processed tables are hashed as they are written, never read back"
    assert not any(h.endswith("experiment.toml") for h in hashed), "the config is hashed from the bytes parsed, never re-read"


def test_tables_hashed_on_write_match_their_bytes(experiment, tmp_path):
    from plpipe.io.provenance import file_sha256

    ran(experiment, tmp_path, until=None)
    folder = tmp_path / "processed" / "exp"
    for stage in ("ingest", "positions", "fuse", "bias"):
        for entry in json.loads((folder / ".stages" / f"{stage}.json").read_text())["outputs"]:
            assert entry["sha256"] == file_sha256(entry["path"], fresh=True)


def test_records_are_json_with_hashes(experiment, tmp_path):
    ran(experiment, tmp_path)
    record = json.loads((tmp_path / "processed" / "exp" / ".stages" / "ingest.json").read_text())
    assert record["stage"] == "ingest" and len(record["inputs"]) == 3
    assert all(len(entry["sha256"]) == 64 for entry in record["inputs"])


def test_input_hasher_refuses_a_fifo_without_opening_it(tmp_path):
    import os

    from plpipe.errors import InputError
    from plpipe.runner.cache import stamp

    os.mkfifo(tmp_path / "log.csv")
    with pytest.raises(InputError, match="named pipe"):
        stamp(tmp_path / "log.csv", {"size": 0, "mtime_ns": 0, "sha256": "x"})
    assert stamp(tmp_path / "missing.csv") is None


def test_a_record_is_not_fsynced_and_an_unreadable_one_reruns_its_stage(experiment, tmp_path, monkeypatch):
    ran(experiment, tmp_path, until="ingest")
    record = cache.record_path(tmp_path / "processed" / "exp", "ingest")
    synced = []
    real_fsync = os.fsync

    def fsync(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    assert ran(experiment, tmp_path, until="ingest", force=True) == ["ingest"]
    assert synced and not any(".stages" in path or path.endswith(".json") for path in synced)  # the table is, the record not
    record.write_text('{"stage": "ingest", "inpu')  # a record cut short by a crash
    assert ran(experiment, tmp_path, until="ingest") == ["ingest"]


def test_a_known_input_hash_is_not_read_again_by_the_provenance(experiment, tmp_path, monkeypatch):
    from plpipe.io import provenance

    ran(experiment, tmp_path, until="ingest")
    read = []

    def counting_open(path, *args, **kwargs):
        read.append(Path(path).name)
        return open(path, *args, **kwargs)

    monkeypatch.setattr(provenance, "open", counting_open, raising=False)  # file_sha256's reads
    monkeypatch.setattr(provenance, "_HASHED", {})  # as in a fresh process
    assert ran(experiment, tmp_path, until="ingest", force=True) == ["ingest"]
    assert read == []  # every raw log's hash came from ingest's record (size and mtime unchanged)
    recorded = {entry["path"]: entry["sha256"] for entry in provenance_inputs(tmp_path / "processed" / "exp" / "ingest.parquet")}
    monkeypatch.setattr(provenance, "_HASHED", {})
    assert ran(experiment, tmp_path, until="ingest", force=True, rehash=True) == ["ingest"]
    logs = sorted(Path(name).name for name in recorded if name != "experiment.toml")  # the config is hashed as it is read
    assert sorted(read) == logs and len(logs) == 3  # --rehash reads each log
    assert {entry["path"]: entry["sha256"] for entry in provenance_inputs(tmp_path / "processed" / "exp" / "ingest.parquet")} == recorded


def provenance_inputs(table):
    from plpipe.io.parquet import read_metadata

    return read_metadata(table)["provenance"]["inputs"]
