"""Stage caching, like ``make`` or ``dvc repro``.

Each stage leaves a record ``processed/<experiment>/.stages/<stage>.json``
beside its outputs: the fingerprints of what it read (every input file, the
part of the config it uses, the plpipe version) and of what it wrote. A
stage is skipped when its inputs are unchanged and its outputs are intact.

The record is written last, after every output is in place, and it stamps
the outputs (size, modification time). A stage interrupted (Ctrl-C, kill -9,
a full disk) leaves either the previous outputs with their own record (its
inputs no longer match: rerun) or new outputs that the old record does not
describe (rerun): never a state that a later run would trust.

Input files are identified by their SHA-256; the hash is reused from the
record while the file's size and modification time are unchanged, so a run
over unchanged folders only stats files.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plpipe import __version__
from plpipe.io.atomic import atomic_write_text
from plpipe.io.files import regular_file
from plpipe.io.provenance import file_sha256

RECORD_DIR = ".stages"


@dataclass(frozen=True)
class FileStamp:
    """What identifies one file: its size, modification time and content hash."""

    path: str
    size: int
    mtime_ns: int
    sha256: str

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "size": self.size, "mtime_ns": self.mtime_ns, "sha256": self.sha256}


def _stat(path: Path) -> tuple[int, int] | None:
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    return stat.st_size, stat.st_mtime_ns


def stamp(path: Path, known: dict[str, Any] | None = None) -> FileStamp | None:
    """Stamp a file, reusing the known hash while size and mtime are unchanged (None if missing).

    Anything but a regular file (a FIFO, a folder, a device) is an InputError
    before the file is opened: hashing a FIFO would wait forever.
    """
    if not os.path.exists(path):  # also False for a name the OS refuses: reading the input then names the problem
        return None
    status = regular_file(path)
    size, mtime_ns = status.st_size, status.st_mtime_ns
    if known is not None and known.get("size") == size and known.get("mtime_ns") == mtime_ns:
        return FileStamp(str(path), size, mtime_ns, known["sha256"])
    return FileStamp(str(path), size, mtime_ns, file_sha256(path))  # several stages read one table: hashed once


def params_hash(params: Any) -> str:
    """SHA-256 of a JSON-serialisable description of the settings a stage uses."""
    return hashlib.sha256(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()


def record_path(processed: Path, stage: str) -> Path:
    """Where a stage's record lives."""
    return processed / RECORD_DIR / f"{stage}.json"


def load_record(processed: Path, stage: str) -> dict[str, Any] | None:
    """A stage's record, or None when there is none or it is unreadable."""
    try:
        return json.loads(record_path(processed, stage).read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None


@dataclass(frozen=True)
class Decision:
    """Whether a stage must run, and why (for ``--dry-run`` and the logs)."""

    run: bool
    reason: str


def _known(record: dict[str, Any] | None, key: str) -> dict[str, dict[str, Any]]:
    return {entry["path"]: entry for entry in (record or {}).get(key, [])}


def input_stamps(inputs: list[Path], record: dict[str, Any] | None) -> list[FileStamp | None]:
    """Stamps of a stage's input files (None for a missing one)."""
    known = _known(record, "inputs")
    return [stamp(path, known.get(str(path))) for path in inputs]


def decide_without_inputs(record: dict[str, Any] | None, params: str, force: bool) -> Decision | None:
    """The decision when it does not depend on the input files (force, no record, new version or settings), else None."""
    if force:
        return Decision(True, "--force")
    if record is None:
        return Decision(True, "never run (no record)")
    if record.get("plpipe_version") != __version__:
        return Decision(True, f"plpipe version changed ({record.get('plpipe_version')} -> {__version__})")
    if record.get("params") != params:
        return Decision(True, "its settings in experiment.toml or on the command line changed")
    return None


def decide(
    record: dict[str, Any] | None,
    inputs: list[FileStamp | None],
    input_paths: list[Path],
    params: str,
    outputs: list[Path],
    force: bool,
) -> Decision:
    """Compare the current inputs with a stage's record."""
    settled = decide_without_inputs(record, params, force)
    if settled is not None:
        return settled
    recorded = _known(record, "inputs")
    for path, current in zip(input_paths, inputs):
        previous = recorded.get(str(path))
        if previous is None or current is None or previous["sha256"] != current.sha256:
            return Decision(True, f"input changed: {path.name}")
    if set(recorded) != {str(p) for p in input_paths}:
        return Decision(True, "its list of inputs changed")
    written = _known(record, "outputs")
    for path in outputs:
        entry = written.get(str(path))
        if entry is None or _stat(path) != (entry["size"], entry["mtime_ns"]):
            return Decision(True, f"output missing or modified: {path.name}")
    return Decision(False, "up to date")


def write_record(processed: Path, stage: str, inputs: list[FileStamp | None], params: str, outputs: list[Path]) -> None:
    """Record a completed stage (after every output is in place).

    Outputs are identified by size and modification time only: their content
    is hashed when a later stage reads them as inputs.
    """
    written = [(str(path), _stat(path)) for path in outputs]
    document = {
        "stage": stage,
        "plpipe_version": __version__,
        "params": params,
        "inputs": [s.to_dict() for s in inputs if s is not None],
        "outputs": [{"path": path, "size": st[0], "mtime_ns": st[1]} for path, st in written if st is not None],
    }
    atomic_write_text(record_path(processed, stage), json.dumps(document, indent=1) + "\n")
