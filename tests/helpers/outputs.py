"""Every output under a folder, made comparable between two runs of the same experiments.

What may differ between two correct runs is taken out: times of day
(``created_utc``, ``finished_utc``), durations (``seconds``) and the
output roots themselves (absolute paths in results and stage records). The
stage records also stamp each output's modification time and each input's, so of
them only the settings and the inputs' paths and sizes are kept. Parquet files are compared by their
decoded tables and their schema metadata.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

TIMESTAMP = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(?:\.\d+)?\+00:00")
SECONDS = re.compile(r'("seconds": )[0-9.]+|[0-9.]+( s</p>)')
SKIPPED = {".lock"}


def _text(text: str, root: Path) -> str:
    text = TIMESTAMP.sub("<time>", text.replace(str(root.absolute()), "<root>"))
    return SECONDS.sub(lambda m: (m.group(1) or "") + "<s>" + (m.group(2) or ""), text)


def _record(path: Path, root: Path) -> Any:
    document = json.loads(_text(path.read_text(encoding="utf-8"), root))
    inputs = [[entry["path"], entry["size"]] for entry in document["inputs"]]  # their hashes cover provenance times
    return [document["stage"], document["params"], inputs]


def _parquet(path: Path, root: Path) -> Any:
    handle = pq.ParquetFile(path)
    metadata = {k.decode(): _text(v.decode(), root) for k, v in (handle.schema_arrow.metadata or {}).items()}
    return handle.read(), metadata


def snapshot(root: Path) -> dict[str, Any]:
    """Relative path -> comparable content of every file under ``root``."""
    found: dict[str, Any] = {}
    for path in sorted(p for p in Path(root).rglob("*") if p.is_file() and p.name not in SKIPPED):
        key = path.relative_to(root).as_posix()
        if path.suffix == ".parquet":
            found[key] = _parquet(path, root)
        elif path.parent.name == ".stages":
            found[key] = _record(path, root)
        elif path.suffix in (".json", ".html", ".svg", ".csv", ".tex", ".md"):
            found[key] = _text(path.read_text(encoding="utf-8"), root)
        else:
            found[key] = path.read_bytes()
    return found


def differences(left: dict[str, Any], right: dict[str, Any]) -> list[str]:
    """Keys present on one side only or with different contents (empty: the same outputs)."""
    keys = sorted(set(left) | set(right))
    return [k for k in keys if k not in left or k not in right or not _equal(left[k], right[k])]


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, tuple):  # (table, metadata) of a Parquet file
        return a[0].equals(b[0], check_metadata=False) and a[1] == b[1]
    return a == b
