"""Provenance: what produced an output (plpipe version, config hash, input hashes)."""

from __future__ import annotations

import hashlib
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from plpipe import __version__

HASH_CHUNK_BYTES = 1 << 20  # read files in 1 MiB pieces


def file_sha256(path: str | Path, fresh: bool = False) -> str:
    """SHA-256 of a file's bytes, read in chunks.

    Each version of a file (path, size, modification time) is hashed once per
    process: the cache and the provenance of a stage read the same inputs
    (and a version whose hash is known, :func:`remember_sha256`, not at
    all). ``fresh`` reads the bytes again even so (a file rewritten with its old
    size and modification time), and remembers the new hash.
    """
    stat = os.stat(path)
    key = (str(Path(path).resolve()), stat.st_size, stat.st_mtime_ns)
    if fresh or key not in _HASHED:
        digest = hashlib.sha256()
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(HASH_CHUNK_BYTES), b""):
                digest.update(block)
        _HASHED[key] = digest.hexdigest()
    return _HASHED[key]


_HASHED: dict[tuple[str, int, int], str] = {}  # (resolved path, size, mtime_ns) -> SHA-256, for this process


def remember_sha256(path: str | Path, sha256: str, version: tuple[int, int] | None = None) -> None:
    """Record the SHA-256 of one version of a file, so that :func:`file_sha256` does not read it.

    Either a file this process has just written (hashed as its bytes went
    out; ``version`` None: its size and modification time now), or one whose
    hash a stage record holds for the ``version`` (size [B], mtime [ns]) seen
    unchanged, the cache's rule (``--rehash`` hashes afresh instead).
    """
    if version is None:
        stat = os.stat(path)
        version = (stat.st_size, stat.st_mtime_ns)
    _HASHED[(str(Path(path).resolve()), *version)] = sha256


def input_record(path: Path, root: Path) -> dict[str, Any]:
    """Path (relative to the experiment folder), hash and size of one input file."""
    return {"path": path.relative_to(root).as_posix(), "sha256": file_sha256(path), "bytes": path.stat().st_size}


def provenance(config_hash: str, inputs: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    """The provenance document stored in every output."""
    return {
        "plpipe_version": __version__,
        "config_hash": config_hash,
        "inputs": inputs,
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        **extra,
    }
