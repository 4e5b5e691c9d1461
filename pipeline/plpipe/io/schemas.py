"""Access to the JSON Schemas shipped with plpipe, and one-line validation errors."""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from plpipe.errors import ConfigError
from plpipe.io.validated import known_valid, marker_name, remember_valid

if TYPE_CHECKING:  # imported where a document is validated, and not at all when the memo knows it
    import jsonschema


@lru_cache(maxsize=None)
def schema_text(name: str) -> str:
    """The text of the shipped schema ``schemas/<name>.schema.json``."""
    return resources.files("plpipe.schemas").joinpath(f"{name}.schema.json").read_text(encoding="utf-8")


@lru_cache(maxsize=None)
def load_schema(name: str) -> dict[str, Any]:
    """Return the parsed schema ``schemas/<name>.schema.json``."""
    return json.loads(schema_text(name))


def key_path(parts: Any) -> str:
    """Format a jsonschema path (``['system', 1, 'links_m']``) as ``system[1].links_m``."""
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _describe(error: jsonschema.ValidationError) -> tuple[str, str]:
    """Turn one schema violation into (key, message)."""
    where = key_path(error.absolute_path)
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        extra = sorted(set(error.instance) - set(allowed))
        key = f"{where}.{extra[0]}" if where else extra[0]
        return key, f"unknown key '{extra[0]}' (allowed here: {', '.join(allowed)})"
    if error.validator == "required":
        missing = error.message.split("'")[1]
        key = f"{where}.{missing}" if where else missing
        return key, "required key is missing"
    if error.validator == "oneOf" and error.context:  # a number or a list of one per joint
        deepest = max(error.context, key=lambda e: len(e.absolute_path))
        if len(deepest.absolute_path) > len(error.absolute_path):
            return _describe(deepest)  # a bad item of the list
        return where, f"must be one positive number or a list of one per joint, got {error.instance!r}"
    if error.validator == "not":
        return where, f"{error.instance!r} is reserved"
    return where, error.message


def validate(document: Any, schema_name: str, file: str | Path) -> None:
    """Validate ``document`` against a shipped schema; raise ConfigError on the first violation.

    The violation reported first is the one deepest in the document, so the
    message names the most specific key. A document that passed the same
    schema before is not validated again (:mod:`plpipe.io.validated`).
    """
    memo = marker_name(document, schema_name, schema_text(schema_name))
    if known_valid(memo):
        return
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_schema(schema_name))
    errors = sorted(validator.iter_errors(document), key=lambda e: (-len(e.absolute_path), str(e.absolute_path)))
    if errors:
        where, message = _describe(errors[0])
        raise ConfigError(message, file=file, where=where or None)
    remember_valid(memo)
