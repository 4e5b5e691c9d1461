"""The cache never trusts what it cannot vouch for, and a failed run leaves one consistent set of outputs."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from plpipe.errors import InputError, NumericalError
from plpipe.io.atomic import TEMP_PREFIX
from plpipe.io.experiment import RunOptions
from plpipe.runner import cache
from plpipe.runner.pipeline import run_experiment, stage_names
from plpipe.simulate.writer import simulate_experiment
from plpipe.stages import fuse

from tests.helpers.files import changed, keep_pristine, restore_pristine, snapshot

ALL = stage_names()


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A simulated experiment processed once (every stage), and a pristine copy of its lab folder."""
    lab = tmp_path_factory.mktemp("lab") / "lab"
    simulate_experiment(lab / "raw" / "exp", seed=2, duration_s=2.0, rate_hz=50.0)
    run_experiment(lab / "raw" / "exp", options(lab))
    return keep_pristine(lab)


@pytest.fixture
def lab(done):
    """The processed lab as the module fixture left it."""
    return restore_pristine(done)


def options(lab, **kwargs):
    return RunOptions(processed_root=lab / "processed", reports_root=lab / "reports", **kwargs)


def ran(lab, **kwargs):
    return run_experiment(lab / "raw" / "exp", options(lab, **kwargs)).ran


def replace_keeping_stamp(path, data: bytes) -> None:
    """Rewrite a file with the same size and modification time (``cp -p``, ``touch -r``)."""
    stat = path.stat()
    assert len(data) == stat.st_size
    path.write_bytes(data)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))


def test_copied_lab_is_up_to_date(lab):
    assert ran(lab) == []


@pytest.mark.parametrize(
    "record",
    ["[]", '"ingest"', "3", "null", '{"inputs": 5}', '{"params": "x", "inputs": [1], "outputs": []}',
     '{"params": "x", "inputs": [{"path": "a", "size": "1", "mtime_ns": 1, "sha256": "0"}], "outputs": []}', "{not json", "\xff"],
)
def test_a_malformed_record_counts_as_none(lab, record):
    path = lab / "processed" / "exp" / ".stages" / "check.json"
    path.write_bytes(record.encode("latin-1"))
    result = run_experiment(lab / "raw" / "exp", options(lab), until="check")
    assert result.ran == ["check"]
    assert result.stages[ALL.index("check")].reason == "never run (no record)"
    assert cache.well_formed(json.loads(path.read_text()))


def test_check_json_corrupted_with_unchanged_size_and_mtime_is_redone(lab):
    path = lab / "processed" / "exp" / "check.json"
    good = path.read_bytes()
    replace_keeping_stamp(path, good.replace(b'"samples": 100,', b'"samples": 999,', 1))
    assert path.read_bytes() != good
    assert ran(lab) == ["check"]  # the same verdict again: the report stays up to date
    assert path.read_bytes() == good


def test_rehash_verifies_inputs_and_outputs_by_content(lab, monkeypatch):
    monkeypatch.setattr(cache, "VERIFY_BYTES", 1024)  # [B] the small test tables then count as large
    log = lab / "raw" / "exp" / "laser.csv"
    text = log.read_bytes()
    replace_keeping_stamp(log, text.replace(b"0.3", b"0.4", 1))
    assert ran(lab) == []  # everyday runs trust size and mtime
    assert ran(lab, rehash=True) == ALL
    bias = lab / "processed" / "exp" / "bias.parquet"
    assert bias.stat().st_size > cache.VERIFY_BYTES  # a large output: only --rehash reads it
    data = bytearray(bias.read_bytes())
    data[len(data) // 2] ^= 0xFF
    replace_keeping_stamp(bias, bytes(data))
    assert ran(lab) == []
    assert ran(lab, rehash=True)[0] == "bias"
    assert ran(lab, rehash=True) == []


@pytest.mark.parametrize("folder", ["figures", "tables"])
def test_deleting_the_report_figures_or_tables_reruns_the_report(lab, folder):
    shutil.rmtree(lab / "reports" / "exp" / folder)
    assert ran(lab) == ["report"]
    assert any((lab / "reports" / "exp" / folder).iterdir())
    record = json.loads((lab / "processed" / "exp" / ".stages" / "report.json").read_text())
    assert any(f"/{folder}/" in entry["path"] for entry in record["outputs"])


def test_a_late_failure_removes_every_stale_later_output(lab, monkeypatch):
    def failing(ctx):
        raise NumericalError("singular", ctx.config.path, "system pl1")

    monkeypatch.setattr(fuse, "run", failing)
    path = lab / "raw" / "exp" / "experiment.toml"
    path.write_text(path.read_text().replace("links_m = [0.335, 0.4395, 0.25]", "links_m = [0.335, 0.4395, 0.2501]", 1))
    with pytest.raises(NumericalError):
        ran(lab)
    processed, reports = lab / "processed" / "exp", lab / "reports" / "exp"
    assert sorted(p.name for p in processed.iterdir() if not p.name.startswith(".")) == ["ingest.parquet", "positions.parquet"]
    assert sorted(p.name for p in (processed / ".stages").iterdir()) == ["ingest.json", "positions.json"]
    assert not (reports / "report.html").exists() and not [p for p in reports.rglob("*") if p.is_file()]  # no old verdict
    monkeypatch.undo()
    assert ran(lab) == ALL[ALL.index("fuse") :]


def test_a_failure_of_the_first_stage_to_run_changes_nothing(lab):
    log = lab / "raw" / "exp" / "laser.csv"
    lines = log.read_text().splitlines()
    lines[3] = lines[3].split(",")[0] + ",oops,1.0"
    log.write_text("\n".join(lines) + "\n")
    before = snapshot(lab / "processed") | {f"r/{k}": v for k, v in snapshot(lab / "reports").items()}
    with pytest.raises(InputError, match="laser.csv"):
        ran(lab)
    after = snapshot(lab / "processed") | {f"r/{k}": v for k, v in snapshot(lab / "reports").items()}
    assert changed(before, after) == set()


def test_clean_up_deletes_only_plpipe_temporaries_in_its_own_folders(lab):
    processed = lab / "processed" / "exp"
    ours = [processed / f"{TEMP_PREFIX}check.json.x1.tmp", processed / ".stages" / f"{TEMP_PREFIX}a.tmp",
            lab / "reports" / "exp" / "figures" / f"{TEMP_PREFIX}fig.svg.x.tmp"]
    theirs = [processed / ".notes.tmp", processed / "sub" / f"{TEMP_PREFIX}x.tmp", lab / "raw" / "exp" / f"{TEMP_PREFIX}y.tmp",
              lab / "raw" / "exp" / ".z.tmp", lab / "processed" / f"{TEMP_PREFIX}root.tmp", processed / f"{TEMP_PREFIX}x.tmp.keep"]
    for path in ours + theirs:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("x")
    assert ran(lab) == []
    assert [p.exists() for p in ours] == [False] * len(ours)
    assert [p.exists() for p in theirs] == [True] * len(theirs)


def test_a_record_naming_a_file_outside_the_output_folders_is_not_read(lab):
    path = lab / "processed" / "exp" / ".stages" / "check.json"
    record = json.loads(path.read_text())
    outside = {"path": str(lab / "raw" / "exp" / "laser.csv"), "size": 1, "mtime_ns": 1, "sha256": "0" * 64}
    inside = {**outside, "path": str(lab / "processed" / "exp" / "gone.json")}
    path.write_text(json.dumps({**record, "outputs": [*record["outputs"], outside]}))
    assert ran(lab) == []  # the raw log is neither stat'ed against the record nor hashed as an output
    path.write_text(json.dumps({**record, "outputs": [*record["outputs"], inside]}))
    assert ran(lab)[0] == "check"  # one of its own outputs that went missing: redone
