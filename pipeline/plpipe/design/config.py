"""Loading and validating ``DESIGN.toml`` (``plpipe design --config``).

Every key is optional: a missing key takes the paper's set-up (Table I
manipulator, weaving centre of Eq. 29, Eq. 20-24, Table I as the
comparison design), optimised over the weave of Eq. 29 (the paper: at its
centre only, ``weave.optimise = false``). The schema ``schemas/design.schema.json`` checks types,
ranges and unknown keys; the checks here cover what a schema cannot say
(unique names, a comparison design for every PL or none). Geometric
feasibility (reach, bounds) is checked by :func:`plpipe.design.prepare`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plpipe.core.kinematics import Chain, encoder_resolution
from plpipe.design import DesignProblem, DesignScope, PlGeometry, PlSpec, Pose, Weave, Weights
from plpipe.errors import ConfigError
from plpipe.io.config import ENCODER_KEYS, parse_toml, per_joint
from plpipe.io.schemas import validate

SCHEMA = "design"
EncoderValue = float | list[float]  # one number for every joint, or one per joint

# the paper's set-up: Table I manipulator, Section III-C encoders (9.0e-4 deg), Eq. 20-24, Eq. 29
MANIPULATOR_LINKS_M = (0.335, 0.4395, 0.25)  # Table I [m]
MANIPULATOR_WEIGHT = 0.5  # n (Eq. 24) [1]
PULSES_PER_REV = 1000.0  # Section IV-A encoder lines [1]
QUADRATURE = 4.0  # [1]
GEAR_RATIO = 100.0  # [1]; 2 pi / (1000 x 4 x 100) = 9.0e-4 deg
WEAVING_CENTRE = (0.444, 0.050, -1.571)  # Eq. 29 [m, m, rad]
WEAVE_AMPLITUDE_M = 0.020  # Eq. 29 [m]
WEAVE_OPTIMISE = True  # design over the weave; the paper's centre-only design cannot follow it with the tool angle bounds
POINTS_PER_SIDE = 1  # weave design poses each side of the centre [1]
REPORT_POINTS = 41  # poses across the weave in the report [1]
JOINT_WEIGHTS = (9.0, 0.55, 4.0)  # w0, w1, w2 (Eq. 20) [1/m]
ALPHA_WEIGHT = 40.0  # w_alpha (Eq. 20) [1]
ALPHA_INITIAL = 3.0  # alpha_ini (Eq. 21) [1]
SIGMA_R = ((1.0, 0.0), (0.0, 1.0))  # Eq. 24 [1]
ALPHA_RANGE = (1.0, 30.0)  # [1]; Table I's own optimal alpha is 5.16, the design's about 6
SINGULAR_VALUE_FLOOR_M = 0.2  # [m/rad]; Table I's PLs have 0.245 and 0.391 at the centre
JOINT_MARGIN_RAD = 0.3  # [rad]; Table I's joints keep 0.89 rad or more
LINKS_INITIAL_M = (0.5, 0.45, 0.3)  # l_ini (Eq. 22) [m]
LENGTH_SUM_M = 1.15  # L (Eq. 24) [m]
LINK_RANGE_M = (0.15, 0.75)  # [m]; Table I's links span 0.223-0.681 m
BASE_HALF_WIDTH_M = 0.05  # default base region: initial base +- this [m]
TOOL_ANGLE_OFFSET_RANGE_RAD = (-0.5, 0.5)  # phi^i - phi [rad]; Table I's PLs have -0.180 and +0.008
ELBOW = -1  # sign of theta_2 of every chain (Table I)
DEFAULT_PLS = (
    {"name": "pl1", "base_initial_m": [0.0, -0.02], "table_i": {"links_m": [0.246, 0.681, 0.223], "base_m": [0.008, -0.025], "phi_rad": -1.751}},
    {"name": "pl2", "base_initial_m": [0.0, 0.02], "table_i": {"links_m": [0.538, 0.364, 0.248], "base_m": [0.032, 0.0], "phi_rad": -1.563}},
)  # Eq. 23 and Table I


@dataclass(frozen=True)
class DesignConfig:
    """A validated design configuration.

    Attributes
    ----------
    path : Path or None
        The DESIGN.toml read, None for the built-in paper set-up.
    problem : DesignProblem
        The optimisation problem.
    encoders : dict of str to tuple
        ``(pulses_per_rev, quadrature, gear_ratio)`` of every chain by name,
        each a number or a list of one per joint, as given.
    """

    path: Path | None
    problem: DesignProblem
    encoders: dict[str, tuple[EncoderValue, EncoderValue, EncoderValue]]


def _pair(values: Any) -> tuple[float, float]:
    return float(values[0]), float(values[1])


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _encoder(entry: dict[str, Any]) -> tuple[EncoderValue, EncoderValue, EncoderValue]:
    """``(pulses_per_rev, quadrature, gear_ratio)`` of a chain as given (numbers or lists), the paper's by default."""
    return tuple(entry.get(name, default) for name, default in zip(ENCODER_KEYS, (PULSES_PER_REV, QUADRATURE, GEAR_RATIO)))


def _resolution(entry: dict[str, Any], joints: int, file: Path | None, key: str) -> tuple[float, ...]:
    """r_j of every joint of a chain (Eq. 3) from its encoder keys, each a number or one per joint [rad]."""
    values = [per_joint(value, joints, file, f"{key}.{name}") for name, value in zip(ENCODER_KEYS, _encoder(entry))]
    return tuple(encoder_resolution(*values).tolist())


def _manipulator(entry: dict[str, Any], file: Path | None) -> Chain:
    links = _floats(entry.get("links_m", MANIPULATOR_LINKS_M))
    return Chain(
        name="manipulator",
        links_m=links,
        base_m=_pair(entry.get("base_m", (0.0, 0.0))),
        base_angle_rad=float(entry.get("base_angle_rad", 0.0)),
        resolution_rad=_resolution(entry, len(links), file, "manipulator"),
        weight=float(entry.get("weight", MANIPULATOR_WEIGHT)),
        tool_angle_offset_rad=0.0,
        elbow=int(entry.get("elbow", ELBOW)),
    )


def _geometry(entry: dict[str, Any]) -> PlGeometry:
    """The comparison design of one PL (``[pl.table_i]``)."""
    return PlGeometry(_floats(entry["links_m"]), _pair(entry["base_m"]), float(entry["phi_rad"]), int(entry.get("elbow", ELBOW)))


def _pl(entry: dict[str, Any], index: int, pose: Pose, joints: int, file: Path | None) -> PlSpec:
    """One PL; its encoders have one value, or one per joint of the manipulator (``joints``)."""
    base = _pair(entry["base_initial_m"])
    return PlSpec(
        name=entry.get("name", f"pl{index + 1}"),
        initial=PlGeometry(
            links_m=_floats(entry.get("links_initial_m", LINKS_INITIAL_M)),
            base_m=base,
            phi_rad=float(entry.get("phi_initial_rad", pose.phi_rad)),
            elbow=int(entry.get("elbow", ELBOW)),
        ),
        length_sum_m=float(entry.get("length_sum_m", LENGTH_SUM_M)),
        link_range_m=_pair(entry.get("link_range_m", LINK_RANGE_M)),
        base_x_range_m=_pair(entry.get("base_x_range_m", (base[0] - BASE_HALF_WIDTH_M, base[0] + BASE_HALF_WIDTH_M))),
        base_y_range_m=_pair(entry.get("base_y_range_m", (base[1] - BASE_HALF_WIDTH_M, base[1] + BASE_HALF_WIDTH_M))),
        tool_angle_offset_range_rad=_pair(entry.get("tool_angle_offset_range_rad", TOOL_ANGLE_OFFSET_RANGE_RAD)),
        resolution_rad=_resolution(entry, joints, file, f"pl[{index}]"),
    )


def _comparison(entries: list[dict[str, Any]], file: Path | None) -> tuple[PlGeometry, ...] | None:
    """The comparison designs, given for every PL or for none."""
    given = ["table_i" in entry for entry in entries]
    if not any(given):
        return None
    if not all(given):
        missing = given.index(False)
        raise ConfigError("table_i must be given for every PL or for none", file, f"pl[{missing}].table_i")
    return tuple(_geometry(entry["table_i"]) for entry in entries)


def _check_names(names: list[str], file: Path | None) -> None:
    for index, name in enumerate(names):
        if names.index(name) != index:
            raise ConfigError(f"PL name {name!r} is used twice", file, f"pl[{index}].name")


def design_problem(document: dict[str, Any], file: Path | None = None) -> DesignConfig:
    """Build the design problem from a parsed, schema-valid document.

    Parameters
    ----------
    document : dict
        Parsed DESIGN.toml (``{}`` for the paper's set-up).
    file : Path, optional
        Where the document came from, for error messages.

    Returns
    -------
    DesignConfig

    Raises
    ------
    ConfigError
        Repeated PL names, or a comparison design for some PLs only.
    """
    pose_entry = document.get("pose", {})
    pose = Pose(
        x_m=float(pose_entry.get("x_m", WEAVING_CENTRE[0])),
        y_m=float(pose_entry.get("y_m", WEAVING_CENTRE[1])),
        phi_rad=float(pose_entry.get("phi_rad", WEAVING_CENTRE[2])),
    )
    manipulator_entry = document.get("manipulator", {})
    manipulator = _manipulator(manipulator_entry, file)
    entries = document.get("pl", list(DEFAULT_PLS))
    pls = tuple(_pl(entry, index, pose, manipulator.n_joints, file) for index, entry in enumerate(entries))
    _check_names([spec.name for spec in pls], file)
    weave, weights = document.get("weave", {}), document.get("weights", {})
    reference, bounds = document.get("reference", {}), document.get("bounds", {})
    problem = DesignProblem(
        manipulator=manipulator,
        pose=pose,
        pls=pls,
        weights=Weights(_floats(weights.get("joints", JOINT_WEIGHTS)), float(weights.get("alpha", ALPHA_WEIGHT))),
        reference_covariance=tuple(_pair(row) for row in reference.get("sigma_r", SIGMA_R)),
        alpha_initial=float(reference.get("alpha_initial", ALPHA_INITIAL)),
        alpha_range=_pair(bounds.get("alpha", ALPHA_RANGE)),
        singular_value_floor_m=float(bounds.get("singular_value_floor_m", SINGULAR_VALUE_FLOOR_M)),
        joint_margin_rad=float(bounds.get("joint_margin_rad", JOINT_MARGIN_RAD)),
        weave=Weave(
            amplitude_m=float(weave.get("amplitude_m", WEAVE_AMPLITUDE_M)),
            points_per_side=int(weave.get("points_per_side", POINTS_PER_SIDE)),
            report_points=int(weave.get("report_points", REPORT_POINTS)),
            scope=DesignScope.WEAVE if weave.get("optimise", WEAVE_OPTIMISE) else DesignScope.CENTRE,
        ),
        comparison=_comparison(entries, file),
    )
    encoders = {"manipulator": _encoder(manipulator_entry)} | {spec.name: _encoder(entry) for spec, entry in zip(pls, entries)}
    return DesignConfig(path=file, problem=problem, encoders=encoders)


def load_design_config(path: str | Path | None) -> DesignConfig:
    """Load and validate a DESIGN.toml, or the paper's set-up when ``path`` is None.

    Parameters
    ----------
    path : str or Path or None
        The DESIGN.toml.

    Returns
    -------
    DesignConfig

    Raises
    ------
    ConfigError
        Unreadable file, TOML syntax, unknown key, wrong type or range
        (``file:key: message``).
    """
    if path is None:
        return design_problem({})
    file = Path(path).resolve()
    document = parse_toml(file)
    validate(document, SCHEMA, file)
    return design_problem(document, file)
