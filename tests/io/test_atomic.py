"""Atomic replacement: a large old file is let go after the rename, in a thread, and nothing is left behind."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest
from plpipe.io import atomic
from plpipe.io.atomic import DISCARD_BEHIND_BYTES, TEMP_PATTERN, atomic_write_bytes, discards_done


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
    for path in (large, small, tmp_path / "missing.parquet"):
        atomic.discard(path)
        assert not path.exists()
    discards_done()
    assert _names(tmp_path) == []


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


def test_a_run_waits_for_its_discards(tmp_path, monkeypatch):
    from plpipe.io.experiment import RunOptions
    from plpipe.runner.pipeline import run_experiment

    monkeypatch.setattr(atomic, "DISCARD_BEHIND_BYTES", 1)  # every replaced output goes through a thread
    handed, real_discard = [], atomic._discard_behind
    monkeypatch.setattr(atomic, "_discard_behind", lambda old: (handed.append(old), real_discard(old)))
    options = RunOptions(processed_root=tmp_path / "processed", reports_root=tmp_path / "reports", force=True)
    for _ in range(2):  # the second run replaces every output
        run_experiment(DEMO, options)
        assert not atomic._discards
        assert not [p for p in tmp_path.rglob(TEMP_PATTERN)]
    assert len(handed) >= 5  # the five tables at least
