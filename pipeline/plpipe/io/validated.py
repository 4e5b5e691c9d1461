"""A memo of the documents that passed their schema, so that a rerun does not import jsonschema.

Importing jsonschema (with referencing and rpds) takes about 0.1 s, a third
of a command's start-up, and a lab reruns the same experiment.toml many
times. Once a document has passed a schema, an empty marker file named by
the SHA-256 of (plpipe's version, the schema's name and text, the document
as canonical JSON) records it; a later load of the same document against
the same schema finds the marker and skips the validation. The document is
plain JSON data by then (:func:`plpipe.io.config.plain_document`), so
equal JSON means an equal document; any edit of the file, of the schema or
an upgrade of plpipe gives a new name. A failed validation is never
recorded, and every check made after the schema still runs.

The markers live in ``$PLPIPE_CACHE_DIR``, else ``$XDG_CACHE_HOME/plpipe``,
else ``~/.cache/plpipe`` (as matplotlib keeps its font list): never in a raw
folder. ``PLPIPE_CACHE_DIR=`` (empty) turns the memo off. A folder that
cannot be read or written only means that the schema runs every time.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from plpipe import __version__

CACHE_VARIABLE = "PLPIPE_CACHE_DIR"  # environment variable naming the cache folder (empty: no memo)
MARKERS = "validated"  # subfolder of the cache holding one empty file per validated document
MARKER_MODE = 0o644


def cache_folder() -> Path | None:
    """plpipe's cache folder, from the environment (None: the memo is off)."""
    chosen = os.environ.get(CACHE_VARIABLE)
    if chosen is not None:
        return Path(chosen) if chosen.strip() else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "plpipe"


def marker_name(document: Any, schema_name: str, schema_text: str) -> str:
    """The marker's name: SHA-256 of plpipe's version, the schema and the document as canonical JSON."""
    canonical = json.dumps([__version__, schema_name, schema_text, document], sort_keys=True, ensure_ascii=True, allow_nan=True)
    return hashlib.sha256(canonical.encode("ascii")).hexdigest()


def _marker(name: str) -> Path | None:
    folder = cache_folder()
    return None if folder is None else folder / MARKERS / name


def known_valid(name: str) -> bool:
    """Whether a document of this marker name has passed its schema before."""
    marker = _marker(name)
    try:
        return marker is not None and marker.is_file()
    except OSError:
        return False


def remember_valid(name: str) -> None:
    """Record that the document of this marker name passed its schema (quietly nothing if the cache is unwritable)."""
    marker = _marker(name)
    if marker is None:
        return
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        os.close(os.open(marker, os.O_WRONLY | os.O_CREAT, MARKER_MODE))
    except OSError:
        pass
