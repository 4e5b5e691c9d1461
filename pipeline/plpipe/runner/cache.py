"""Stage caching, like ``make`` or ``dvc repro``.

Each stage leaves a record ``processed/<experiment>/.stages/<stage>.json``
beside its outputs: the fingerprints of what it read (every input file, the
part of the config it uses, the plpipe version) and of what it wrote. A
stage is skipped when its inputs are unchanged and its outputs are intact.

The record is written last, after every output is in place, and it stamps
the outputs (size, modification time, SHA-256). A stage interrupted (Ctrl-C, kill -9,
a full disk) leaves either the previous outputs with their own record (its
inputs no longer match: rerun) or new outputs that the old record does not
describe (rerun): never a state that a later run would trust.

Input files are identified by their SHA-256; the hash is reused from the
record while the file's size and modification time are unchanged, so a run
over unchanged folders only stats files. Outputs are checked by size and
modification time, and small ones (check.json, the report's tables) by
content too: they are cheap to hash and hold what a reader takes for the
verdict. With ``rehash`` (``--rehash``) every input and output is verified
by content, for a file rewritten with its old size and modification time.

A record that is not what :func:`write_record` writes (not JSON, not an
object, entries of the wrong type) counts as no record: the stage reruns.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plpipe import __version__
from plpipe.io.atomic import atomic_write_text
from plpipe.io.files import regular_file
from plpipe.io.provenance import file_sha256, remember_sha256

RECORD_DIR = ".stages"
VERIFY_BYTES = 1 << 16  # [B] outputs up to this size are verified by content on every run
STAMP_TYPES = {"path": str, "size": int, "mtime_ns": int, "sha256": str}  # every entry of a record's inputs and outputs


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


def stamp(path: Path, known: dict[str, Any] | None = None, rehash: bool = False) -> FileStamp | None:
    """Stamp a file, reusing the known hash while size and mtime are unchanged unless ``rehash`` (None if missing).

    Anything but a regular file (a FIFO, a folder, a device) is an InputError
    before the file is opened: hashing a FIFO would wait forever.
    """
    if not os.path.exists(path):  # also False for a name the OS refuses: reading the input then names the problem
        return None
    status = regular_file(path)
    size, mtime_ns = status.st_size, status.st_mtime_ns
    if not rehash and known is not None and known.get("size") == size and known.get("mtime_ns") == mtime_ns:
        remember_sha256(path, known["sha256"], (size, mtime_ns))  # the stage's provenance names it too, without reading the file
        return FileStamp(str(path), size, mtime_ns, known["sha256"])
    return FileStamp(str(path), size, mtime_ns, file_sha256(path, fresh=rehash))  # several stages read one table: hashed once


def params_hash(params: Any) -> str:
    """SHA-256 of a JSON-serialisable description of the settings a stage uses."""
    return hashlib.sha256(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()


def record_path(processed: Path, stage: str) -> Path:
    """Where a stage's record lives."""
    return processed / RECORD_DIR / f"{stage}.json"


def load_record(processed: Path, stage: str) -> dict[str, Any] | None:
    """A stage's record, or None when there is none or it is unreadable or malformed."""
    try:
        document = json.loads(record_path(processed, stage).read_text(encoding="utf-8"))
    except (OSError, ValueError):  # missing, unreadable, not UTF-8, not JSON
        return None
    return document if well_formed(document) else None


def well_formed(document: Any) -> bool:
    """Whether ``document`` has the shape :func:`write_record` gives a record."""
    if not isinstance(document, dict) or not isinstance(document.get("params"), str):
        return False
    entries = [document.get("inputs"), document.get("outputs")]
    return all(isinstance(group, list) and all(_is_stamp(entry) for entry in group) for group in entries)


def _is_stamp(entry: Any) -> bool:
    return isinstance(entry, dict) and all(type(entry.get(key)) is kind for key, kind in STAMP_TYPES.items())


def remove_record(processed: Path, stage: str) -> None:
    """Delete a stage's record, so that nothing trusts its outputs."""
    record_path(processed, stage).unlink(missing_ok=True)


@dataclass(frozen=True)
class Decision:
    """Whether a stage must run, and why (for ``--dry-run`` and the logs)."""

    run: bool
    reason: str


def _known(record: dict[str, Any] | None, key: str) -> dict[str, dict[str, Any]]:
    return {entry["path"]: entry for entry in (record or {}).get(key, [])}


def input_stamps(inputs: list[Path], record: dict[str, Any] | None, rehash: bool = False) -> list[FileStamp | None]:
    """Stamps of a stage's input files (None for a missing one); ``rehash`` hashes every one."""
    known = _known(record, "inputs")
    return [stamp(path, known.get(str(path)), rehash) for path in inputs]


def recorded_outputs(record: dict[str, Any] | None) -> list[Path]:
    """The outputs a record lists."""
    return [Path(path) for path in _known(record, "outputs")]


def output_intact(path: Path, entry: dict[str, Any] | None, rehash: bool = False) -> bool:
    """Whether an output is as its record entry stamped it (small files and, with ``rehash``, all by content)."""
    stat = _stat(path)
    if entry is None or stat != (entry["size"], entry["mtime_ns"]):
        return False
    return not (rehash or stat[0] <= VERIFY_BYTES) or file_sha256(path, fresh=True) == entry["sha256"]


def decide(
    record: dict[str, Any] | None,
    params: str,
    input_stamps: Callable[[], list[FileStamp | None]],
    input_paths: list[Path],
    outputs: list[Path],
    force: bool,
    rehash: bool = False,
) -> Decision:
    """Whether a stage must run: its record against its settings, its inputs and ``outputs``.

    ``input_stamps`` is called only when the answer depends on the input
    files (not for --force, a missing record, a new plpipe version or new
    settings), so the caller may be hashing them meanwhile. The caller lists
    the outputs to verify: the stage's own and those of the record that lie
    in the experiment's output folders (a tampered record cannot make plpipe
    read any other file).
    """
    if force:
        return Decision(True, "--force")
    if record is None:
        return Decision(True, "never run (no record)")
    if record.get("plpipe_version") != __version__:
        return Decision(True, f"plpipe version changed ({record.get('plpipe_version')} -> {__version__})")
    if record.get("params") != params:
        return Decision(True, "its settings in experiment.toml or on the command line changed")
    recorded = _known(record, "inputs")
    for path, current in zip(input_paths, input_stamps()):
        previous = recorded.get(str(path))
        if previous is None or current is None or previous["sha256"] != current.sha256:
            return Decision(True, f"input changed: {path.name}")
    if set(recorded) != {str(p) for p in input_paths}:
        return Decision(True, "its list of inputs changed")
    written = _known(record, "outputs")
    for path in dict.fromkeys(outputs):
        if not output_intact(path, written.get(str(path)), rehash):
            return Decision(True, f"output missing or modified: {path.name}")
    return Decision(False, "up to date")


def output_hashes(record: dict[str, Any] | None) -> dict[str, str]:
    """SHA-256 of every output a record lists, by path."""
    return {path: entry["sha256"] for path, entry in _known(record, "outputs").items()}


def write_record(processed: Path, stage: str, inputs: list[FileStamp | None], params: str, outputs: list[Path]) -> list[FileStamp]:
    """Record a completed stage (after every output is in place).

    Outputs are stamped like inputs (the hash is remembered for this process:
    the next stage reads them as its inputs without hashing them again).
    Returns the stamps of the outputs.
    """
    written = [s for s in (stamp(path) for path in outputs) if s is not None]
    document = {
        "stage": stage,
        "plpipe_version": __version__,
        "params": params,
        "inputs": [s.to_dict() for s in inputs if s is not None],
        "outputs": [s.to_dict() for s in written],
    }
    # not fsync'ed: a record lost in a crash, or left unreadable, only reruns its stage (load_record gives None)
    atomic_write_text(record_path(processed, stage), json.dumps(document, indent=1) + "\n", durable=False)
    return written
