"""Atomic replacement: a large old file is let go after the rename, in a thread; a discarded one is written over when nobody else holds it; nothing is left behind."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from plpipe.io import atomic
from plpipe.io.atomic import DISCARD_BEHIND_BYTES, TEMP_PATTERN, atomic_path, atomic_write_bytes, discards_done


DEMO = Path(__file__).resolve().parents[2] / "raw" / "demo-weaving"


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("old_size", [0, DISCARD_BEHIND_BYTES - 1, DISCARD_BEHIND_BYTES, 3 * DISCARD_BEHIND_BYTES])
def test_replacing_leaves_the_new_content_and_no_temporary(tmp_path, old_size):
    target = tmp_path / "table.parquet"
    target.write_bytes(b"o" * old_size)
    atomic_write_bytes(target, b"new")
    discards_done()
    assert target.read_bytes() == b"new"
    assert _names(tmp_path) == ["table.parquet"]


def test_a_large_old_file_is_removed_by_a_thread_after_the_rename(tmp_path, monkeypatch):
    target = tmp_path / "table.parquet"
    target.write_bytes(b"o" * DISCARD_BEHIND_BYTES)
    old_inode = os.stat(target).st_ino
    release = threading.Event()
    real_unlink = type(target).unlink

    def held_unlink(path, *args, **kwargs):
        if threading.current_thread().name == "background-_unlink_quietly":
            release.wait(5)  # the replaced file's second name: removed only once the test lets it
        return real_unlink(path, *args, **kwargs)

    monkeypatch.setattr(type(target), "unlink", held_unlink)
    atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"new"  # in place before the old file is gone
    seconds = [p for p in tmp_path.glob(TEMP_PATTERN)]
    assert len(seconds) == 1 and os.stat(seconds[0]).st_ino == old_inode  # the old file under a temporary's name
    release.set()
    discards_done()
    assert _names(tmp_path) == ["table.parquet"]


def test_discard_renames_a_large_file_away_at_once_and_removes_a_small_one(tmp_path):
    large, small = tmp_path / "positions.parquet", tmp_path / "check.json"
    large.write_bytes(b"o" * DISCARD_BEHIND_BYTES)
    small.write_bytes(b"{}")
    atomic.discard([large, small, tmp_path / "missing.parquet"])
    assert not large.exists() and not small.exists()
    assert len(list(tmp_path.glob(TEMP_PATTERN))) == 1  # the large one, set aside
    discards_done()  # not written again: let go
    assert _names(tmp_path) == []


def _rewrite(target: Path, content: bytes) -> None:
    """Write ``target`` as the Parquet writer does: over a set-aside version, from its start, truncated where it stopped."""
    with atomic_path(target, overwrite=True) as tmp, open(tmp, "r+b", buffering=0) as sink:
        sink.write(content)
        sink.truncate()


@pytest.mark.parametrize("new_size", [1, DISCARD_BEHIND_BYTES, 2 * DISCARD_BEHIND_BYTES])
def test_a_discarded_file_is_written_over_and_holds_exactly_the_new_content(tmp_path, new_size):
    target = tmp_path / "positions.parquet"
    target.write_bytes(b"o" * (DISCARD_BEHIND_BYTES + 1))
    os.chmod(target, 0o600)
    old_inode = os.stat(target).st_ino
    atomic.discard([target])
    new = bytes(range(256)) * (new_size // 256) + b"n" * (new_size % 256)
    _rewrite(target, new)
    assert os.stat(target).st_ino == old_inode  # the old blocks, written over
    assert target.read_bytes() == new  # nothing of the old content beyond the new end
    assert os.stat(target).st_mode & 0o777 == 0o666 & ~atomic._umask()  # as readable as a new file
    discards_done()
    assert _names(tmp_path) == ["positions.parquet"]


def _holding(path: Path, how: str) -> subprocess.Popen:
    """Another process that opens ``path`` (``open`` or ``mmap``) and waits until its stdin closes."""
    code = {
        "open": f"f = open({str(path)!r}, 'rb')",
        "mmap": f"import mmap, os; fd = os.open({str(path)!r}, os.O_RDONLY); m = mmap.mmap(fd, 0, prot=mmap.PROT_READ); os.close(fd)",
    }[how]
    holder = subprocess.Popen([sys.executable, "-c", f"{code}; print('held', flush=True); import sys; sys.stdin.read()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline() == "held\n"
    return holder


@pytest.mark.parametrize("how", ["open", "mmap", "here", "link"])
def test_a_discarded_file_someone_else_holds_is_never_written_over(tmp_path, how):
    target = tmp_path / "positions.parquet"
    old = b"o" * DISCARD_BEHIND_BYTES
    target.write_bytes(old)
    old_inode = os.stat(target).st_ino
    holder = _holding(target, how) if how in ("open", "mmap") else None
    handle = open(target, "rb") if how == "here" else None  # this process has it open
    if how == "link":
        os.link(target, tmp_path / "kept.parquet")  # a user's second name
    try:
        atomic.discard([target])
        _rewrite(target, b"new")
        assert target.read_bytes() == b"new" and os.stat(target).st_ino != old_inode
        if handle is not None:
            assert handle.read() == old  # what the holder sees is the old file, untouched
        if how == "link":
            assert (tmp_path / "kept.parquet").read_bytes() == old
    finally:
        if handle is not None:
            handle.close()
        if holder is not None:
            holder.communicate()
    discards_done()
    assert [p for p in tmp_path.glob(TEMP_PATTERN)] == []


def test_no_second_name_for_a_link_a_small_file_or_a_refused_link(tmp_path, monkeypatch):
    real = tmp_path / "real"
    real.write_bytes(b"o" * DISCARD_BEHIND_BYTES)
    link = tmp_path / "link"
    link.symlink_to(real)
    assert atomic._second_name(link) is None  # the rename replaces the link, not the file it names
    small = tmp_path / "small"
    small.write_bytes(b"o")
    assert atomic._second_name(small) is None
    assert atomic._second_name(tmp_path / "missing") is None

    def refuse(*args, **kwargs):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "link", refuse)
    assert atomic._second_name(real) is None
    atomic_write_bytes(real, b"new")  # the rename frees the old file itself
    assert real.read_bytes() == b"new"
    assert _names(tmp_path) == ["link", "real", "small"]


def _provenance_clock(monkeypatch, hour: int) -> None:
    """The provenance's creation time set to ``hour`` o'clock: ingest.parquet differs from a run at another hour."""
    from datetime import datetime, timezone

    from plpipe.io import provenance

    class Clock:
        @staticmethod
        def now(tz=None):
            return datetime(2026, 1, 1, hour, tzinfo=timezone.utc)

    monkeypatch.setattr(provenance, "datetime", Clock)


def test_a_run_writes_over_what_it_discarded_and_waits_for_the_rest(tmp_path, monkeypatch):
    from plpipe.io.experiment import RunOptions
    from plpipe.runner.pipeline import run_experiment

    monkeypatch.setattr(atomic, "DISCARD_BEHIND_BYTES", 1)  # every replaced or discarded output is large
    handed, real_discard = [], atomic._discard_behind
    monkeypatch.setattr(atomic, "_discard_behind", lambda old: (handed.append(old), real_discard(old)))
    over, real_over = [], atomic._written_over
    monkeypatch.setattr(atomic, "_written_over", lambda target: over.append(real_over(target)) or over[-1])
    options = RunOptions(processed_root=tmp_path / "processed", reports_root=tmp_path / "reports", force=True)
    for run in range(2):  # the second run replaces ingest.parquet, then discards and rewrites every later table
        _provenance_clock(monkeypatch, hour=run)  # a run within the same second as the last would rewrite the same bytes
        run_experiment(DEMO, options)
        assert not atomic._discards and not atomic._set_aside
        assert not [p for p in tmp_path.rglob(TEMP_PATTERN)]
    assert len(handed) >= 1  # ingest.parquet at least, replaced in place
    assert len([p for p in over if p is not None]) == 3  # positions, fused and bias written over their old versions


@pytest.mark.parametrize("durable", [True, False])
def test_only_a_durable_write_waits_for_the_disk(tmp_path, monkeypatch, durable):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd) or real_fsync(fd))
    target = tmp_path / "record.json"
    target.write_text("old")
    atomic.atomic_write_text(target, "new", durable=durable)
    assert target.read_text() == "new" and _names(tmp_path) == ["record.json"]  # renamed into place either way
    assert bool(synced) is durable
