"""Snapshots of folder trees, to show which files a run changed."""

from __future__ import annotations

import shutil
from pathlib import Path


def snapshot(root: Path) -> dict[str, tuple[int, bytes]]:
    """Every file under ``root`` (hidden ones included): relative path -> (mtime_ns, bytes)."""
    return {
        p.relative_to(root).as_posix(): (p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(root.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


def changed(before: dict[str, tuple[int, bytes]], after: dict[str, tuple[int, bytes]]) -> set[str]:
    """Paths added, removed or modified between two snapshots."""
    return {path for path in before.keys() | after.keys() if before.get(path) != after.get(path)}


def keep_pristine(folder: Path) -> Path:
    """Copy ``folder`` beside itself (modification times kept), for :func:`restore_pristine`; return it."""
    shutil.copytree(folder, folder.with_name(f"{folder.name}-pristine"), symlinks=True)
    return folder


def restore_pristine(folder: Path) -> Path:
    """Put back ``folder`` as :func:`keep_pristine` copied it, in place (stage records hold absolute paths)."""
    shutil.rmtree(folder, ignore_errors=True)
    shutil.copytree(folder.with_name(f"{folder.name}-pristine"), folder, symlinks=True)
    return folder
