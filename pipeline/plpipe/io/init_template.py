"""``plpipe init``: a commented experiment.toml for a new folder of logs, generated from the schema.

The template lists the log files it finds in the folder with their columns
(a CSV's header row, a Parquet file's schema), then every key of
``schemas/experiment.schema.json`` in the schema's order: a key with a default
is written with it, a required key without one gets a placeholder (see
:mod:`plpipe.io.placeholders`) that the loader names until it is replaced,
and an optional key without a default is written commented out. Keys added
to the schema later appear in the template without a change here.
"""

from __future__ import annotations

import csv
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
from plpipe import __version__
from plpipe.errors import ConfigError
from plpipe.io.atomic import atomic_write_text
from plpipe.io.config import CONFIG_NAME
from plpipe.io.logs import CSV_SUFFIXES, PARQUET_SUFFIXES
from plpipe.io.placeholders import PLACEHOLDER, placeholder, unfilled_keys
from plpipe.io.schemas import load_schema
from plpipe.io.toml_text import aligned_comment, toml_line, toml_value

SCHEMA = "experiment"
RELPATH_REF = "#/$defs/relpath"  # the schema's definition of a path inside the folder: the log files found fit it
DOCS = "docs/data-contract.md"
EXAMPLE = "raw/demo-weaving/experiment.toml"
LINE_WIDTH = 110  # [characters] of the wrapped list of logs


@dataclass(frozen=True)
class LogFile:
    """A log found in the folder: its path relative to the folder and its columns (or why they could not be read)."""

    relative: str
    columns: tuple[str, ...]
    problem: str | None = None

    def comment_lines(self) -> list[str]:
        """Comment lines naming the file and its columns, wrapped between columns at ``LINE_WIDTH``."""
        if self.problem:
            items = [f"({self.problem})"]
        elif self.columns:
            items = [f"{column}," for column in self.columns[:-1]] + [self.columns[-1]]
        else:
            items = ["(no columns)"]
        lines, line = [], f"#   {self.relative}: {items[0]}"
        for item in items[1:]:
            if len(line) + 1 + len(item) > LINE_WIDTH:
                lines, line = [*lines, line], "#      "
            line += f" {item}"
        return [*lines, line]


@dataclass(frozen=True)
class Template:
    """The text of a new experiment.toml and what it was made from."""

    text: str
    logs: tuple[LogFile, ...]
    unfilled: tuple[str, ...]


def _columns(path: Path) -> tuple[str, ...]:
    """A CSV's header row, or a Parquet file's column names with their Arrow types."""
    if path.suffix.lower() in CSV_SUFFIXES:
        with path.open(newline="", encoding="utf-8") as handle:
            return tuple(next(csv.reader(handle), []))
    return tuple(f"{field.name} ({field.type})" for field in pq.read_schema(path))


def find_logs(folder: Path) -> tuple[LogFile, ...]:
    """Every CSV and Parquet file under ``folder`` (hidden ones skipped), sorted, with its columns."""
    logs = []
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder)
        if not path.is_file() or path.suffix.lower() not in CSV_SUFFIXES + PARQUET_SUFFIXES:
            continue
        if any(part.startswith(".") for part in relative.parts):
            continue
        try:
            logs.append(LogFile(relative.as_posix(), _columns(path)))
        except (OSError, UnicodeDecodeError, csv.Error, ValueError) as error:  # pyarrow's errors are ValueErrors or OSErrors
            logs.append(LogFile(relative.as_posix(), (), f"cannot read: {error}"))
    return tuple(logs)


def _resolve(schema: dict[str, Any], root: dict[str, Any]) -> dict[str, Any]:
    """A schema with a local ``$ref`` replaced by what it names (siblings of the reference kept)."""
    if "$ref" not in schema:
        return schema
    target: Any = root
    for part in schema["$ref"].removeprefix("#/").split("/"):
        target = target[part]
    return {**_resolve(target, root), **{k: v for k, v in schema.items() if k != "$ref"}}


def _bounds(schema: dict[str, Any]) -> str:
    """The numeric range of a schema as text (``> 0 and <= 1``)."""
    signs = {"exclusiveMinimum": ">", "minimum": ">=", "exclusiveMaximum": "<", "maximum": "<="}
    return " and ".join(f"{sign} {schema[key]}" for key, sign in signs.items() if key in schema)


KIND_WORDS = {"number": ("a number", "numbers"), "integer": ("an integer", "integers"), "string": ("a text", "texts"), "boolean": ("true or false", "booleans")}


def constraint(schema: dict[str, Any], root: dict[str, Any], plural: bool = False) -> str:
    """What a value must be, in words: ``one of "mm", "m"``, ``a number > 0``, ``a list of 2 numbers``."""
    schema = _resolve(schema, root)
    if "const" in schema:
        return f"always {toml_value(schema['const'])}"
    if "enum" in schema:
        values = [toml_value(v) for v in schema["enum"]]
        return " or ".join(values) if plural else "one of " + ", ".join(values)
    for combination in ("oneOf", "anyOf"):
        if combination in schema:
            return " or ".join(constraint(option, root, plural) for option in schema[combination])
    kind = schema.get("type")
    if kind == "array":
        low, high = schema.get("minItems"), schema.get("maxItems")
        size = f"{low} " if low is not None and low == high else ""
        items = constraint(schema.get("items", {}), root, plural=True)
        return f"a list of {size}{items}" + (f", at least {low}" if low and low > 1 and not size else "")
    single, many = KIND_WORDS.get(kind, ("a value", "values"))
    return " ".join(part for part in (many if plural else single, _bounds(schema)) if part)


def _hint(schema: dict[str, Any], root: dict[str, Any]) -> str:
    """Description and constraint of a key, for its comment or placeholder."""
    resolved = _resolve(schema, root)
    parts = [resolved["description"].rstrip(".")] if "description" in resolved else []
    return "; ".join([*parts, constraint(schema, root)])


def _is_table(schema: dict[str, Any]) -> bool:
    """Whether a (resolved) schema is a TOML table."""
    return schema.get("type") == "object"


def _is_table_array(schema: dict[str, Any], root: dict[str, Any]) -> bool:
    """Whether a schema is an array of tables (``[[name]]``)."""
    return schema.get("type") == "array" and _is_table(_resolve(schema.get("items", {}), root))


class _Writer:
    """Writes the keys of one schema object as TOML lines (leaves first, then tables, as TOML requires)."""

    def __init__(self, root: dict[str, Any], logs: tuple[LogFile, ...]):
        self.root, self.logs, self.lines = root, logs, []

    def leaf(self, key: str, schema: dict[str, Any], required: bool) -> None:
        """One key: its constant or default, else a placeholder (required) or a commented line (optional)."""
        hint = _hint(schema, self.root)
        resolved = _resolve(schema, self.root)
        if "const" in resolved:
            self.lines.append(toml_line(key, resolved["const"], hint))
        elif "default" in resolved:
            self.lines.append(toml_line(key, resolved["default"], hint))
        elif required:
            if schema.get("$ref") == RELPATH_REF and self.logs:
                hint += "; found here: " + ", ".join(log.relative for log in self.logs)
            self.lines.append(toml_line(key, placeholder(hint)))
        else:
            self.lines.append(aligned_comment(f"# {key} = ...", f"optional, no default: {hint}"))

    def table(self, path: str, schema: dict[str, Any], header: str) -> None:
        """A table's header and keys, then its sub-tables."""
        resolved = _resolve(schema, self.root)
        properties, required = resolved.get("properties", {}), set(resolved.get("required", ()))
        tables = {k: v for k, v in properties.items() if _is_table(_resolve(v, self.root)) or _is_table_array(v, self.root)}
        if header:
            self.lines.append(header)
        for key, item in properties.items():
            if key not in tables:
                self.leaf(key, item, key in required)
        for key, item in tables.items():
            self.nested(f"{path}.{key}" if path else key, item, key in required)

    def nested(self, path: str, schema: dict[str, Any], required: bool) -> None:
        """A sub-table, or an array of tables written as its minimum number of blocks, with a comment above."""
        resolved = _resolve(schema, self.root)
        about = [resolved["description"]] if "description" in resolved else []
        if _is_table(resolved):
            self.lines += ["", "# " + " ".join([*about, "" if required else "(An optional table.)"]).strip()]
            self.table(path, resolved, f"[{path}]")
            return
        count = max(resolved.get("minItems", 1), 1)
        self.lines += ["", "# " + " ".join([*about, f"{count} or more [[{path}]] blocks: copy one for each further entry."])]
        for index in range(count):
            self.lines += [""] if index else []
            self.table(path, resolved["items"], f"[[{path}]]  # {index + 1} of {count}")


def _header(folder: Path, logs: tuple[LogFile, ...], root: dict[str, Any]) -> list[str]:
    """The opening comments: what to do, and the logs found."""
    lines = [
        f"# experiment.toml of {folder.name}, written by `plpipe init` (plpipe {__version__}).",
        f"# Replace every value marked \"{PLACEHOLDER}\": plpipe names those left and refuses the file until none is.",
        "# The other values are the defaults: keep, change or delete them; commented keys are optional.",
        f"# {root.get('description', '')}",
        f"# Every key is explained in {DOCS}; a worked example is {EXAMPLE}.",
        "#",
    ]
    if not logs:
        return [*lines, "# No CSV or Parquet log found in this folder yet: put the logs here, then name them below."]
    lines.append("# Logs found in this folder, with their columns (CSV: header row; Parquet: schema):")
    return lines + [line for log in logs for line in log.comment_lines()]


def render_template(folder: str | Path) -> Template:
    """The experiment.toml that ``plpipe init`` writes for ``folder`` (nothing is written).

    Parameters
    ----------
    folder : str or Path
        A folder of logs.

    Returns
    -------
    Template
        The text, the logs it lists and the key paths left to fill in.
    """
    folder = Path(folder)
    root = load_schema(SCHEMA)
    logs = find_logs(folder)
    writer = _Writer(root, logs)
    writer.table("", root, "")
    text = "\n".join([*_header(folder, logs, root), *writer.lines]) + "\n"
    return Template(text, logs, tuple(unfilled_keys(tomllib.loads(text))))


def write_template(folder: str | Path, force: bool = False) -> tuple[Path, Template]:
    """Write the template as ``folder/experiment.toml`` (atomically); never over an existing one unless ``force``.

    Raises
    ------
    ConfigError
        ``folder`` is not a folder, or its experiment.toml exists and ``force`` is false.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError("is not a folder of logs", folder)
    target = folder / CONFIG_NAME
    if target.exists() and not force:
        raise ConfigError("exists already: plpipe init does not overwrite it (--force replaces it)", target)
    template = render_template(folder)
    atomic_write_text(target, template.text)
    return target, template
