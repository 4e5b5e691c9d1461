"""The values ``plpipe init`` leaves for the user to fill in, and the check that none is left.

A placeholder is a TOML string starting with ``PLACEHOLDER``, so the file is
valid TOML while it is being edited; the loader names every one left before
it validates the rest.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from plpipe.errors import ConfigError

PLACEHOLDER = "FILL IN"


def placeholder(hint: str) -> str:
    """The placeholder value of a key, telling what to write there."""
    return f"{PLACEHOLDER}: {hint}"


def _leaves(value: Any, path: str) -> Iterator[tuple[str, Any]]:
    """(key path, value) of every leaf, the path written as ``system[1].links_m``."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _leaves(item, f"{path}.{key}" if path else key)
    elif isinstance(value, list) and any(isinstance(item, dict) for item in value):
        for index, item in enumerate(value):
            yield from _leaves(item, f"{path}[{index}]")
    else:
        yield path, value


def unfilled_keys(document: dict[str, Any]) -> list[str]:
    """Key paths whose value is still a placeholder, in document order."""
    return [path for path, value in _leaves(document, "") if isinstance(value, str) and value.startswith(PLACEHOLDER)]


def require_filled_in(document: dict[str, Any], file: str | Path) -> None:
    """Raise a ConfigError naming every placeholder left in a parsed experiment.toml.

    Raises
    ------
    ConfigError
        At the first key left, listing all of them.
    """
    keys = unfilled_keys(document)
    if keys:
        raise ConfigError(
            f"still to fill in ({len(keys)} value(s) marked {PLACEHOLDER!r} by plpipe init): {', '.join(keys)}",
            file,
            keys[0],
        )
