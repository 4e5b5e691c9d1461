"""The table contracts of ``schemas/``: column names and units of every processed table.

Units written to the Parquet field metadata are taken from the schema, so the
schema is the single statement of what each column means.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from plpipe.io.schemas import load_schema


def table_units(table: str, columns: Iterable[str]) -> dict[str, str]:
    """Unit of each column of ``table`` as its schema states it.

    Raises
    ------
    KeyError
        A column the schema does not allow (a bug in plpipe, not user input).
    """
    schema = load_schema(table)
    fixed = schema.get("properties", {})
    patterns = [(re.compile(p), spec) for p, spec in schema.get("patternProperties", {}).items()]
    units = {}
    for column in columns:
        spec = fixed.get(column) or next((s for p, s in patterns if p.search(column)), None)
        if spec is None:
            raise KeyError(f"column {column!r} is not in the {table} table contract")
        units[column] = spec["x-unit"]
    return units
