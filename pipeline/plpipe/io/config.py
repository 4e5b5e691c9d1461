"""Loading and validating ``experiment.toml`` (the raw-data contract).

The schema in ``schemas/experiment.schema.json`` checks types, ranges and
unknown keys; the checks here cover what a schema cannot say (every number
finite and of a sane magnitude, nesting depth, lengths that must agree,
unique names, paths that must stay inside the folder).

The file is read once: its bytes are parsed and hashed together, so the
hash a run records is that of the configuration it used, even if the file
is edited meanwhile. ``experiment.toml`` must be a regular file in the
experiment folder, not a symbolic link (a link would let one folder's name
stand for another folder's logs).
"""

from __future__ import annotations

import hashlib
import json
import math
import operator
import os
import sys
import tomllib
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.kinematics import TWO_PI, Chain, encoder_resolution
from plpipe.core.rls_settings import RlsEngine, RlsMode
from plpipe.errors import ConfigError, plain
from plpipe.io.files import regular_file
from plpipe.io.placeholders import require_filled_in
from plpipe.io.schemas import key_path, load_schema, validate

CONFIG_NAME = "experiment.toml"
RLS_RULES = load_schema("experiment")["properties"]["rls"]["properties"]  # [rls] keys: range, choices, default
DEFAULT_FORGETTING_FACTOR = float(RLS_RULES["lambda"]["default"])  # 1 - 1e-6, the paper's (Eq. 36)
DEFAULT_P0 = float(RLS_RULES["p0"]["default"])  # prior variance of each joint bias [rad^2] (Eq. 36)
DEFAULT_MODE = RlsMode(RLS_RULES["mode"]["default"])
DEFAULT_ENGINE = RlsEngine(RLS_RULES["engine"]["default"])
CHECK_RULES = load_schema("experiment")["properties"]["check"]["properties"]  # [check] keys: range, default
DEFAULT_MAX_DISAGREEMENT_M = float(CHECK_RULES["max_disagreement_m"]["default"])  # [m] RMS distance of two corrected chains above which they disagree (docs/data-contract.md)
DEFAULT_MIN_COVERAGE = float(CHECK_RULES["min_coverage"]["default"])  # [1] share of the experiment below which the check is incomplete
MM_PER_M = 1000.0
MIN_LINKS = 2  # a chain of one link has a singular resolution covariance Sigma_i (rank 1)
MAX_NESTING = 16  # [1] levels of tables and arrays in a config (experiment.toml needs 3)
MAX_MAGNITUDE = 1e12  # [SI unit of the key] largest |number| in a config: beyond any quantity of the set-up
MIN_PRIOR_VARIANCE_RAD2 = 1e-30  # [rad^2] smallest p0 / rls_p0: a 1e-15 rad deviation, far below any encoder's resolution
INT64_BITS = 64  # [bit] integers wider than this are shown by their size, not their digits
ENCODER_KEYS = ("pulses_per_rev", "quadrature", "gear_ratio")  # a number, or a list of one per joint (Eq. 3)
ENCODER_DEFAULTS = {"quadrature": 4.0, "gear_ratio": 1.0}  # [1]


class TimeUnit(StrEnum):
    """Unit of a log's time column (``time_unit``)."""

    S = "s"
    MS = "ms"
    US = "us"
    NS = "ns"

    @property
    def per_second(self) -> float:
        """Logged units per second [1/s] (an exact integer, so ``logged / per_second`` rounds once)."""
        return {TimeUnit.S: 1.0, TimeUnit.MS: 1e3, TimeUnit.US: 1e6, TimeUnit.NS: 1e9}[self]


@dataclass(frozen=True)
class SystemConfig:
    """One link system: where its counts are logged and its geometry."""

    name: str
    file: Path
    time_column: str
    time_unit: TimeUnit
    time_offset_s: float
    columns: tuple[str, ...]
    links_m: tuple[float, ...]
    base_m: tuple[float, float]
    base_angle_rad: float
    home_rad: tuple[float, ...]
    pulses_per_rev: tuple[float, ...]
    quadrature: tuple[float, ...]
    gear_ratio: tuple[float, ...]
    direction: tuple[int, ...]
    counter_bits: int
    weight: float
    tool_angle_offset_rad: float
    elbow: int
    rls_p0: float | None
    label: str | None = None  # display name in the report and tables; None: the name as written

    @property
    def resolution_rad(self) -> tuple[float, ...]:
        """Encoder resolution r_j of each joint, the diagonal of R in Eq. 3 [rad/count]."""
        return tuple(encoder_resolution(self.pulses_per_rev, self.quadrature, self.gear_ratio).tolist())

    @property
    def n_joints(self) -> int:
        """Number of joints k."""
        return len(self.links_m)

    @property
    def chain(self) -> Chain:
        """The geometry as the pure-numpy core sees it."""
        return Chain(
            name=self.name,
            links_m=self.links_m,
            base_m=self.base_m,
            base_angle_rad=self.base_angle_rad,
            resolution_rad=self.resolution_rad,
            weight=self.weight,
            tool_angle_offset_rad=self.tool_angle_offset_rad,
            elbow=self.elbow,
        )

    def theta_columns(self) -> list[str]:
        """Names of this system's joint-angle columns in ingest.parquet."""
        return [f"{self.name}_theta{j}" for j in range(1, self.n_joints + 1)]


@dataclass(frozen=True)
class LaserSensor:
    """One laser displacement sensor: ``y = y_at_zero_m + sign * reading``."""

    column: str
    y_at_zero_m: float
    sign: int


@dataclass(frozen=True)
class LaserConfig:
    """The laser log and its sensors."""

    file: Path
    time_column: str
    time_unit: TimeUnit
    time_offset_s: float
    unit: str
    sensors: tuple[LaserSensor, ...]

    @property
    def metres_per_unit(self) -> float:
        """Factor from the logged unit to metres."""
        return 1.0 / MM_PER_M if self.unit == "mm" else 1.0


@dataclass(frozen=True)
class RlsConfig:
    """Settings of the RLS bias removal (Eq. 34-36); ``forgetting_factor`` is ``[rls] lambda``."""

    forgetting_factor: float = DEFAULT_FORGETTING_FACTOR
    p0: float = DEFAULT_P0
    mode: RlsMode = DEFAULT_MODE
    engine: RlsEngine = DEFAULT_ENGINE


@dataclass(frozen=True)
class CheckConfig:
    """Settings of the check: its optional time window and the verdict's tolerances.

    Attributes
    ----------
    t_start, t_end : float, optional
        Window of the truth-interval check [s], bounds included.
    max_disagreement_m : float
        Largest RMS distance between two chains after bias removal that is
        still consistent [m].
    min_coverage : float
        Smallest share of the longest log's span kept by the timeline, and of
        the window with a laser interval, that makes a complete check [1].
    """

    t_start: float | None = None
    t_end: float | None = None
    max_disagreement_m: float = DEFAULT_MAX_DISAGREEMENT_M
    min_coverage: float = DEFAULT_MIN_COVERAGE


@dataclass(frozen=True)
class ExperimentConfig:
    """A validated experiment.toml."""

    path: Path
    systems: tuple[SystemConfig, ...]
    laser: LaserConfig
    rls: RlsConfig
    check: CheckConfig
    metadata: dict[str, str] = field(default_factory=dict)
    document: dict[str, Any] = field(default_factory=dict, repr=False)
    source_sha256: str = ""
    source_bytes: int = 0

    @property
    def folder(self) -> Path:
        """The experiment folder."""
        return self.path.parent

    @property
    def name(self) -> str:
        """The experiment's name: its folder's name (output folders use it)."""
        return self.folder.name

    @property
    def reference(self) -> SystemConfig:
        """The reference system (the manipulator): the first one."""
        return self.systems[0]

    @property
    def config_hash(self) -> str:
        """SHA-256 of the whole parsed document (comments and layout ignored)."""
        return hashlib.sha256(json.dumps(self.document, sort_keys=True).encode()).hexdigest()

    def input_record(self) -> dict[str, Any]:
        """The provenance entry of experiment.toml: the bytes that were parsed, not the file as it is now."""
        return {"path": self.path.name, "sha256": self.source_sha256, "bytes": self.source_bytes}


def _inside(folder: Path, relative: str, file: Path, key: str) -> Path:
    """Resolve ``relative`` in ``folder``; refuse paths that leave it."""
    if "\0" in relative:
        raise ConfigError("the file name contains a NUL character", file, key)
    if Path(relative).is_absolute():
        raise ConfigError(f"must be a path relative to the experiment folder, got {relative!r}", file, key)
    try:
        resolved = (folder / relative).resolve()
    except OSError as exc:  # a name the OS refuses (too long) or a loop of links
        raise ConfigError(f"cannot resolve {relative!r}: {exc.strerror or exc}", file, key) from None
    if not resolved.is_relative_to(folder.resolve()):
        raise ConfigError(f"path {relative!r} leaves the experiment folder", file, key)
    return resolved


def per_joint(value: float | list[float], joints: int, file: Path | None, key: str) -> tuple[float, ...]:
    """A setting given as one number for every joint or as a list of one per joint, as k floats.

    Raises
    ------
    ConfigError
        A list whose length is not the number of joints (naming ``key``).
    """
    if not isinstance(value, list):
        return (float(value),) * joints
    if len(value) != joints:
        raise ConfigError(f"has {len(value)} values for {joints} joints (give one number, or one per joint)", file, key)
    return tuple(float(v) for v in value)


def _system(entry: dict[str, Any], index: int, folder: Path, file: Path) -> SystemConfig:
    """Build one SystemConfig, checking that per-joint lists agree in length."""
    key = f"system[{index}]"
    k = len(entry["links_m"])
    if k < MIN_LINKS:
        raise ConfigError(f"a chain needs at least {MIN_LINKS} links: the resolution ellipse of one link is flat (Eq. 5), it cannot be fused", file, f"{key}.links_m")
    direction = entry.get("direction", [1] * k)
    for name, values in (("columns", entry["columns"]), ("home_rad", entry["home_rad"]), ("direction", direction)):
        if len(values) != k:
            raise ConfigError(f"has {len(values)} values but links_m has {k}", file, f"{key}.{name}")
    if len(set(entry["columns"])) != k:
        raise ConfigError("column names must be distinct", file, f"{key}.columns")
    if entry.get("time_column", "t") in entry["columns"]:
        raise ConfigError("the time column cannot also be a joint column", file, f"{key}.columns")
    system = SystemConfig(
        name=entry["name"],
        file=_inside(folder, entry["file"], file, f"{key}.file"),
        time_column=entry.get("time_column", "t"),
        time_unit=TimeUnit(entry.get("time_unit", TimeUnit.S)),
        time_offset_s=float(entry.get("time_offset_s", 0.0)),
        columns=tuple(entry["columns"]),
        links_m=tuple(float(v) for v in entry["links_m"]),
        base_m=tuple(float(v) for v in entry.get("base_m", (0.0, 0.0))),
        base_angle_rad=float(entry.get("base_angle_rad", 0.0)),
        home_rad=tuple(float(v) for v in entry["home_rad"]),
        **{name: per_joint(entry.get(name, ENCODER_DEFAULTS.get(name)), k, file, f"{key}.{name}") for name in ENCODER_KEYS},
        direction=tuple(int(v) for v in direction),
        counter_bits=int(entry.get("counter_bits", 0)),
        weight=float(entry.get("weight", 1.0)),
        tool_angle_offset_rad=float(entry.get("tool_angle_offset_rad", 0.0)),
        elbow=int(entry.get("elbow", -1)),
        rls_p0=None if "rls_p0" not in entry else float(entry["rls_p0"]),
        label=entry.get("label"),
    )
    if not np.all(np.asarray(system.resolution_rad) <= TWO_PI):
        raise ConfigError(
            f"encoder resolution 2 pi / (pulses_per_rev x quadrature x gear_ratio) = {plain(system.resolution_rad)} rad "
            "per count is more than a turn: their product must be at least 1", file, f"{key}.pulses_per_rev",
        )
    if system.rls_p0 is not None:
        _prior_variance(system.rls_p0, file, f"{key}.rls_p0")
    return system


def _prior_variance(value: float, file: Path, key: str) -> float:
    """A prior variance of the joint biases, or ConfigError when it is too small to invert safely."""
    if value < MIN_PRIOR_VARIANCE_RAD2:
        raise ConfigError(f"must be at least {MIN_PRIOR_VARIANCE_RAD2:g} rad^2, got {plain(value)}", file, key)
    return value


def _check_shared_clocks(systems: tuple[SystemConfig, ...], file: Path) -> None:
    """Systems read from the same log and time column must agree on its time_unit and time_offset_s."""
    first: dict[tuple[Path, str], SystemConfig] = {}
    for index, system in enumerate(systems):
        owner = first.setdefault((system.file, system.time_column), system)
        for key in ("time_unit", "time_offset_s"):
            if getattr(system, key) != getattr(owner, key):
                raise ConfigError(
                    f"'{getattr(system, key)}' differs from '{getattr(owner, key)}' of system {owner.name!r}, "
                    "which reads the same log's time column", file, f"system[{index}].{key}",
                )


def _laser(entry: dict[str, Any], folder: Path, file: Path) -> LaserConfig:
    """Build the LaserConfig."""
    sensors = tuple(LaserSensor(s["column"], float(s["y_at_zero_m"]), int(s.get("sign", 1))) for s in entry["sensor"])
    if len({s.column for s in sensors}) != len(sensors):
        raise ConfigError("sensor columns must be distinct", file, "laser.sensor")
    time_column = entry.get("time_column", "t")
    clash = next((i for i, s in enumerate(sensors) if s.column == time_column), None)
    if clash is not None:
        raise ConfigError(f"the laser's time column {time_column!r} cannot also be a sensor column", file, f"laser.sensor[{clash}].column")
    return LaserConfig(
        file=_inside(folder, entry["file"], file, "laser.file"),
        time_column=time_column,
        time_unit=TimeUnit(entry.get("time_unit", TimeUnit.S)),
        time_offset_s=float(entry.get("time_offset_s", 0.0)),
        unit=entry.get("unit", "mm"),
        sensors=sensors,
    )


def _check(entry: dict[str, Any], file: Path) -> CheckConfig:
    """Build the CheckConfig; the window must not be empty."""
    check = CheckConfig(
        entry.get("t_start"),
        entry.get("t_end"),
        float(entry.get("max_disagreement_m", DEFAULT_MAX_DISAGREEMENT_M)),
        float(entry.get("min_coverage", DEFAULT_MIN_COVERAGE)),
    )
    if check.t_start is not None and check.t_end is not None and check.t_end <= check.t_start:
        raise ConfigError(f"t_end ({plain(check.t_end)}) must be after t_start ({plain(check.t_start)})", file, "check.t_end")
    return check


RANGE_KEYWORDS = {"minimum": operator.ge, "maximum": operator.le, "exclusiveMinimum": operator.gt, "exclusiveMaximum": operator.lt}
ANNOTATION_KEYWORDS = frozenset({"type", "default", "description"})  # keywords of a number rule that accept every number


def plainly_in_range(value: Any, rule: dict[str, Any]) -> bool:
    """Whether ``value`` is a finite number that a JSON Schema rule of a number's range only accepts.

    True only when the rule says nothing but ``"type": "number"``, its
    bounds and annotations, and the value meets every bound: then the
    schema accepts it. False means: ask the schema (a value out of range,
    not a number, or a rule this does not read); its message is the error.
    """
    if rule.get("type") != "number" or set(rule) - RANGE_KEYWORDS.keys() - ANNOTATION_KEYWORDS:
        return False
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return False
    return all(meets(value, rule[keyword]) for keyword, meets in RANGE_KEYWORDS.items() if keyword in rule)


def check_forgetting_factor(value: float, file: str | Path | None, where: str) -> float:
    """The forgetting factor lambda as a float, checked by the schema's rule for ``[rls] lambda`` (Eq. 34).

    The one check of its range: at config load and for the command line's
    ``--lambda``; the numerical code trusts the value.

    Raises
    ------
    ConfigError
        At ``file`` and ``where``, when the value is not a finite number in (0, 1].
    """
    if plainly_in_range(value, RLS_RULES["lambda"]):  # what the rule accepts, without importing jsonschema
        return float(value)
    import jsonschema

    rule = jsonschema.Draft202012Validator(RLS_RULES["lambda"])
    error = jsonschema.exceptions.best_match(rule.iter_errors(value))
    if error is None and not math.isfinite(value):  # NaN satisfies any range of a JSON Schema
        error = jsonschema.ValidationError(f"{plain(value)} is not a finite number")
    if error is not None:
        raise ConfigError(f"forgetting factor: {error.message}", file, where)
    return float(value)


def _rls(entry: dict[str, Any], file: Path) -> RlsConfig:
    """Build the RlsConfig of a validated ``[rls]`` table, choices as their enums."""
    return RlsConfig(
        forgetting_factor=check_forgetting_factor(entry.get("lambda", DEFAULT_FORGETTING_FACTOR), file, "rls.lambda"),
        p0=_prior_variance(float(entry.get("p0", DEFAULT_P0)), file, "rls.p0"),
        mode=RlsMode(entry.get("mode", DEFAULT_MODE)),
        engine=RlsEngine(entry.get("engine", DEFAULT_ENGINE)),
    )


def read_bytes(path: Path) -> bytes:
    """The bytes of a config file (a regular file: never a FIFO or a folder), or ConfigError."""
    regular_file(path, ConfigError)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror or exc}", path) from None


def parse_toml_bytes(data: bytes, path: Path) -> dict[str, Any]:
    """Parse the bytes of a TOML file, turning every failure into a ConfigError naming ``path``."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not UTF-8 text: {exc}", path) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"TOML syntax error: {exc}", path) from None
    except ValueError:  # an integer literal of more digits than Python converts
        raise ConfigError(f"TOML syntax error: an integer of more than {sys.get_int_max_str_digits()} digits", path) from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ConfigError(f"nested too deeply (at most {MAX_NESTING} levels of tables and arrays)", path) from None


def parse_toml(path: Path) -> dict[str, Any]:
    """Read and parse a TOML file, turning every failure into a ConfigError."""
    return parse_toml_bytes(read_bytes(path), path)


def _number(value: int | float, path: Path, parts: list[Any]) -> None:
    """ConfigError unless a TOML number is finite and at most MAX_MAGNITUDE in magnitude."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"must be a finite number, got {plain(value)}", path, key_path(parts))
    if abs(value) > MAX_MAGNITUDE:
        got = plain(value) if isinstance(value, float) or value.bit_length() <= INT64_BITS else f"an integer of {value.bit_length()} bits"
        raise ConfigError(f"must be at most {MAX_MAGNITUDE:g} in magnitude, got {got}", path, key_path(parts))


def plain_document(value: Any, path: Path, parts: list[Any] | None = None) -> Any:
    """The parsed TOML as plain JSON data, every number checked.

    Dates and times become ISO strings; a NaN, an infinity, a number larger
    than MAX_MAGNITUDE or nesting deeper than MAX_NESTING is a ConfigError
    naming its key (``system[1].weight``), before anything else uses it.
    """
    parts = parts or []
    if len(parts) > MAX_NESTING:
        raise ConfigError(f"nested too deeply (at most {MAX_NESTING} levels of tables and arrays)", path, key_path(parts))
    if isinstance(value, dict):
        return {k: plain_document(v, path, [*parts, k]) for k, v in value.items()}
    if isinstance(value, list):
        return [plain_document(v, path, [*parts, i]) for i, v in enumerate(value)]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        _number(value, path, parts)
    if hasattr(value, "isoformat"):
        return value.isoformat()
    return value


def _config_file(experiment: str | Path) -> Path:
    """The absolute path of experiment.toml (its folder resolved, the file itself not: links are refused)."""
    path = Path(experiment)
    try:
        if path.is_dir():
            path = path / CONFIG_NAME
        folder = path.parent.resolve()
    except (OSError, ValueError) as exc:  # a NUL character or a name the OS refuses
        regular_file(path, ConfigError)
        raise ConfigError(f"cannot read: {exc}", path) from None
    if not folder.is_dir():
        raise ConfigError("experiment folder not found", folder)
    path = folder / path.name
    if path.is_symlink():
        raise ConfigError(f"is a symbolic link (to {os.readlink(path)}); plpipe reads only a real {CONFIG_NAME} in the experiment folder", path)
    return path


def load_config(experiment: str | Path) -> ExperimentConfig:
    """Load and validate an experiment.

    Parameters
    ----------
    experiment : str or Path
        The experiment folder, or its experiment.toml.

    Returns
    -------
    ExperimentConfig

    Raises
    ------
    ConfigError
        With the file and key of the first problem found.
    """
    path = _config_file(experiment)
    source = read_bytes(path)
    document = plain_document(parse_toml_bytes(source, path), path)
    require_filled_in(document, path)  # a template of plpipe init: name what is left before the schema complains
    validate(document, "experiment", path)
    folder = path.parent
    systems = tuple(_system(entry, i, folder, path) for i, entry in enumerate(document["system"]))
    names = [s.name for s in systems]
    duplicate = next((n for n in names if names.count(n) > 1), None)
    if duplicate:
        raise ConfigError(f"system name {duplicate!r} is used twice", path, "system.name")
    _check_shared_clocks(systems, path)
    return ExperimentConfig(
        path=path,
        systems=systems,
        laser=_laser(document["laser"], folder, path),
        rls=_rls(document.get("rls", {}), path),
        check=_check(document.get("check", {}), path),
        metadata={k: str(v) for k, v in document.get("experiment", {}).items()},
        document=document,
        source_sha256=hashlib.sha256(source).hexdigest(),
        source_bytes=len(source),
    )
