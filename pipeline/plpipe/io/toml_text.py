"""TOML text for the files plpipe writes for people to read and edit (commented experiment.toml)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

COMMENT_COLUMN = 32  # where trailing comments start


def toml_value(value: Any) -> str:
    """A TOML literal for a boolean, string, integer, float or list of them."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return repr(float(value))


def toml_line(key: str, value: Any, comment: str = "") -> str:
    """``key = value``, with the comment aligned at ``COMMENT_COLUMN``."""
    line = f"{key} = {toml_value(value)}"
    return aligned_comment(line, comment)


def aligned_comment(line: str, comment: str) -> str:
    """``line`` with ``# comment`` at ``COMMENT_COLUMN`` (or one space after a longer line)."""
    return f"{line:<{COMMENT_COLUMN - 1}} # {comment}" if comment else line
