"""``plpipe simulate``: write a simulated experiment folder of the paper's set-up.

The folder holds what a real experiment would (``experiment.toml``,
``encoders.csv``, ``pl.csv``, ``laser.csv``) plus ``truth.parquet``: the true
joint angles, pose and injected errors on the reference timeline. Every file
is written atomically, and the same seed and options give byte-identical
logs and config.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from plpipe.errors import ConfigError
from plpipe.io.atomic import atomic_path, atomic_write_text, make_folder
from plpipe.io.config import DEFAULT_FORGETTING_FACTOR
from plpipe.io.toml_text import toml_line
from plpipe.simulate.defaults import DEFAULT_BIAS_SCALE, DEFAULT_DURATION_S, DEFAULT_RATE_HZ
from plpipe.simulate.model import (
    REFERENCE_BIAS_SEED,
    TIME_DECIMALS,
    Biases,
    Simulation,
    SimulationSetup,
    SystemSetup,
    counter_register,
    seeded_biases,
    simulate,
)

CONFIG_FILE = "experiment.toml"
REFERENCE_FILE = "encoders.csv"
PASSIVE_FILE = "pl.csv"
LASER_FILE = "laser.csv"
TRUTH_FILE = "truth.parquet"
TIME_COLUMN = "t"
TIME_FORMAT = "%.6f"  # [s] 1 us, the core rounds sample times to it
LASER_FORMAT = "%.4f"  # [mm] 0.1 um
MM_PER_M = 1000.0  # [mm/m]
RLS_P0 = 0.15  # [rad^2] P0 = p0 I (Eq. 36)
RLS_MODE = "online"
REFERENCE_BIASES_TEXT = "PL1 carries a homing bias of about -0.25 mm in y, PL2 is nearly exact"
OTHER_BIASES_TEXT = "the PLs carry the homing biases that truth.parquet holds"


def format_number(value: float) -> str:
    """A number as TOML and the command line write it: integral values without a fraction."""
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def command_line(seed: int, duration_s: float, rate_hz: float, biases: Biases = Biases.DRAWN, bias_scale: float = DEFAULT_BIAS_SCALE) -> str:
    """The ``plpipe simulate`` options that regenerate a folder (bias options only where they differ from the defaults)."""
    line = f"--seed {seed} --duration {format_number(duration_s)} --rate {format_number(rate_hz)}"
    if biases is not Biases.DRAWN and seed != REFERENCE_BIAS_SEED:
        line += f" --biases {biases.value}"
    if bias_scale != DEFAULT_BIAS_SCALE:
        line += f" --bias-scale {format_number(bias_scale)}"
    return line


def reference_biases(seed: int, biases: Biases, bias_scale: float) -> bool:
    """Whether the injected homing biases are the set-up's own, unscaled (the shipped demo's)."""
    return (biases is Biases.REFERENCE or seed == REFERENCE_BIAS_SEED) and bias_scale == DEFAULT_BIAS_SCALE


def reference_columns(system: SystemSetup) -> list[str]:
    """Count columns of the reference log: m1, m2, ..."""
    return [f"m{j}" for j in range(1, len(system.links_m) + 1)]


def passive_columns(system: SystemSetup) -> list[str]:
    """Count columns of a passive system in the PL log: ``<name>_1``, ..."""
    return [f"{system.name}_{j}" for j in range(1, len(system.links_m) + 1)]


def _system_toml(system: SystemSetup, file: str, columns: list[str], reference: bool) -> list[str]:
    """One ``[[system]]`` table with a comment on every key."""
    encoder = system.encoder
    degrees = np.degrees(encoder.resolution_rad)
    if encoder.counter_bits:
        counter = f"the log holds the low {encoder.counter_bits} bits; plpipe unwraps them"
    else:
        counter = "0: the log holds absolute counts"
    if system.rls_p0 is None:
        prior = []
    else:
        prior = [
            "# A small prior variance of the joint biases [rad^2] says this chain is homed precisely; it pins",
            "# the offset common to all chains, which the consistency equations (Eq. 32) cannot see.",
            toml_line("rls_p0", system.rls_p0),
        ]
    weight = "n of Eq. 6: below 1, the manipulator deflects" if reference else "n of Eq. 6"
    return [
        "[[system]]",
        toml_line("name", system.name, "the reference (first) system" if reference else "a passive link system"),
        toml_line("file", file, "relative to this folder"),
        toml_line("time_column", TIME_COLUMN, "seconds, strictly increasing"),
        toml_line("columns", columns, "raw counts, one per joint, base joint first"),
        toml_line("links_m", system.links_m, "link lengths (Table I)"),
        toml_line("base_m", system.base_m, "base position (Table I)"),
        toml_line("base_angle_rad", system.chain.base_angle_rad, "angle of the base frame"),
        toml_line("home_rad", system.home_rad, "joint angles at count 0"),
        toml_line("pulses_per_rev", encoder.pulses_per_rev, f"encoder lines; r = {degrees:.1e} deg per count"),
        toml_line("quadrature", encoder.quadrature, "edge multiplication"),
        toml_line("gear_ratio", encoder.gear_ratio, "motor turns per joint turn"),
        toml_line("direction", system.direction, "+1 or -1: sense of counting per joint"),
        toml_line("counter_bits", encoder.counter_bits, counter),
        toml_line("weight", system.weight, weight),
        toml_line("tool_angle_offset_rad", system.tool_angle_offset_rad, "last-link angle minus the reference's"),
        toml_line("elbow", system.elbow, "sign of theta2 for inverse kinematics"),
        *prior,
        "",
    ]


def experiment_toml(setup: SimulationSetup, name: str, options: str, window_s: tuple[float, float], biases_text: str = REFERENCE_BIASES_TEXT) -> str:
    """The commented experiment.toml of a simulated folder; ``window_s`` is the [check] span [s]."""
    lines = [
        "# A simulated weaving experiment of the paper's set-up, written by `plpipe simulate`.",
        f"# Regenerate it with: plpipe simulate <this folder> {options}",
        "# truth.parquet (not read by the pipeline) holds the true joint angles, pose and injected errors.",
        "# Units are SI (m, rad, s) unless a key's name says otherwise. Copy this file for a real experiment.",
        "schema_version = 1",
        "",
        "[experiment]",
        toml_line("id", name, "optional; outputs are named after the folder"),
        toml_line(
            "description",
            f"Simulated weaving of Eq. 29 with a small y and phi excitation ({options}): the manipulator "
            f"sags about 1.35 mm under gravity, {biases_text}, two lasers bracket the true y.",
        ),
        "",
        "# One [[system]] per link system; the first is the reference and its timestamps are the timeline.",
        "# Joint angle: theta_j = home_rad[j] + direction[j] * count_j * 2 pi / (pulses_per_rev * quadrature * gear_ratio).",
        *_system_toml(setup.reference, REFERENCE_FILE, reference_columns(setup.reference), reference=True),
        "# The PLs are logged together, on their own clock; plpipe interpolates them onto the timeline.",
    ]
    for system in setup.passive:
        lines += _system_toml(system, PASSIVE_FILE, passive_columns(system), reference=False)
    lines += [
        "# Laser displacement sensors (Fig. 8): their y readings bracket the true y (Eq. 31).",
        "[laser]",
        toml_line("file", LASER_FILE, "own clock"),
        toml_line("time_column", TIME_COLUMN),
        toml_line("unit", "mm", "unit of the raw readings: mm or m"),
    ]
    for index, sensor in enumerate(setup.laser.sensors, start=1):
        looks = "looks up at the tool face" if sensor.sign > 0 else "looks down at the tool face"
        lines += [
            "",
            "[[laser.sensor]]",
            toml_line("column", f"L{index}", looks),
            toml_line("y_at_zero_m", sensor.y_at_zero_m, "y = y_at_zero_m + sign * reading"),
            toml_line("sign", sensor.sign),
        ]
    lines += [
        "",
        "# RLS bias removal (Eq. 32-36); P0 is diagonal: rls_p0 of a system, else p0.",
        "[rls]",
        toml_line("lambda", DEFAULT_FORGETTING_FACTOR, "forgetting factor, 1 - 1e-6 (Eq. 36)"),
        toml_line("p0", RLS_P0, "P0 = p0 I (Eq. 36) [rad^2]"),
        toml_line("mode", RLS_MODE, "online (the paper) or offline"),
        "",
        "# Window of the means compared with the laser interval (Table III).",
        "[check]",
        toml_line("t_start", window_s[0], "the whole log"),
        toml_line("t_end", window_s[1]),
    ]
    return "\n".join(lines) + "\n"


def csv_text(header: Sequence[str], columns: Sequence[np.ndarray]) -> str:
    """CSV text from already formatted string columns of equal length."""
    rows = np.stack(columns, axis=1)
    return ",".join(header) + "\n" + "".join(",".join(row) + "\n" for row in rows)


def _count_columns(counts: np.ndarray, bits: int) -> list[np.ndarray]:
    """Logged counter values of each joint, as decimal text."""
    return list(counter_register(counts, bits).astype(str).T)


def reference_csv(simulation: Simulation) -> str:
    """encoders.csv: the reference's absolute or low-bit counts on the timeline."""
    system = simulation.setup.reference
    columns = _count_columns(simulation.counts[system.name], system.encoder.counter_bits)
    return csv_text([TIME_COLUMN, *reference_columns(system)], [np.char.mod(TIME_FORMAT, simulation.t), *columns])


def passive_csv(simulation: Simulation) -> str:
    """pl.csv: the logged counts of every passive system on the PL clock."""
    passive = simulation.setup.passive
    header, columns = [TIME_COLUMN], [np.char.mod(TIME_FORMAT, simulation.clock_t[passive[0].name])]
    for system in passive:
        header += passive_columns(system)
        columns += _count_columns(simulation.counts[system.name], system.encoder.counter_bits)
    return csv_text(header, columns)


def laser_csv(simulation: Simulation) -> str:
    """laser.csv: every sensor's reading in mm on the laser clock."""
    readings = [np.char.mod(LASER_FORMAT, MM_PER_M * row) for row in simulation.laser_readings_m]
    header = [TIME_COLUMN, *(f"L{i}" for i in range(1, len(readings) + 1))]
    return csv_text(header, [np.char.mod(TIME_FORMAT, simulation.laser_t), *readings])


def truth_columns(simulation: Simulation) -> dict[str, tuple[np.ndarray, str]]:
    """Every column of truth.parquet with its unit, in order.

    ``<system>_deflection<j>`` and ``<system>_homing_bias<j>`` are true minus
    sensed joint angle, the correction of Eq. 35 that would remove each error.
    """
    truth, setup = simulation.truth, simulation.setup
    columns = {"t": (simulation.t, "s")}
    for system in setup.systems:
        columns.update({f"{system.name}_theta{j + 1}": (v, "rad") for j, v in enumerate(truth.theta[system.name].T)})
    columns.update({"x": (truth.x, "m"), "y": (truth.y, "m"), "phi": (truth.phi, "rad")})
    for system in setup.systems:
        k = len(system.links_m)
        deflection = truth.deflection if system is setup.reference else np.zeros((simulation.t.size, k))
        homing = np.broadcast_to(np.asarray(system.homing_bias_rad, dtype=float), (simulation.t.size, k))
        columns.update({f"{system.name}_deflection{j + 1}": (v, "rad") for j, v in enumerate(deflection.T)})
        columns.update({f"{system.name}_homing_bias{j + 1}": (v, "rad") for j, v in enumerate(homing.T)})
    return columns


def write_truth(path: Path, simulation: Simulation, document: dict[str, Any]) -> None:
    """Write truth.parquet atomically: float64 columns, unit in each field's metadata."""
    columns = truth_columns(simulation)
    schema = pa.schema(
        [pa.field(name, pa.float64(), metadata={"unit": unit}) for name, (_, unit) in columns.items()],
        metadata={"plpipe": json.dumps(document, sort_keys=True)},
    )
    table = pa.Table.from_arrays([pa.array(np.ascontiguousarray(v, dtype=np.float64)) for v, _ in columns.values()], schema=schema)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", use_dictionary=False, use_byte_stream_split=True)


def _check_target(out_dir: Path, overwrite: bool) -> None:
    """Refuse a file, a non-empty folder that is not a simulated experiment, and a simulated one unless ``overwrite``."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError("is not a folder", out_dir)
    if not out_dir.is_dir() or not any(out_dir.iterdir()):
        return
    if not (out_dir / TRUTH_FILE).is_file():
        raise ConfigError(f"folder is not empty and holds no {TRUTH_FILE}: refusing to overwrite a real experiment", out_dir)
    if not overwrite:
        raise ConfigError("folder already holds a simulated experiment: --overwrite replaces its logs", out_dir)


def _setup(options: dict[str, Any]) -> SimulationSetup:
    """The paper's set-up with the given fields replaced."""
    allowed = [f.name for f in dataclasses.fields(SimulationSetup)]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ConfigError(f"unknown simulation option {unknown[0]!r} (allowed: {', '.join(allowed)})", where=unknown[0])
    return SimulationSetup(**options)


def simulate_experiment(
    out_dir: Path,
    seed: int = 0,
    duration_s: float = DEFAULT_DURATION_S,
    rate_hz: float = DEFAULT_RATE_HZ,
    biases: Biases = Biases.REFERENCE,
    bias_scale: float = DEFAULT_BIAS_SCALE,
    overwrite: bool = False,
    **options: Any,
) -> Path:
    """Simulate an experiment and write its folder.

    Parameters
    ----------
    out_dir : Path
        The experiment folder (created if missing).
    seed : int
        Seed of the tracking error, clock jitter and laser noise (and of the
        homing biases with ``biases=Biases.DRAWN``).
    duration_s : float
        Length of the reference log [s].
    rate_hz : float
        Sampling rate of the reference encoders [Hz].
    biases : Biases
        ``REFERENCE`` (the default here, so that set-ups passed in keep their
        biases): the set-up's own homing biases; ``DRAWN`` (the command's
        default): drawn from the seed, see
        :func:`~plpipe.simulate.model.seeded_biases`.
    bias_scale : float
        Factor on every homing bias [1].
    overwrite : bool
        Replace a previous simulation in ``out_dir`` (refused otherwise).
    **options
        Fields of :class:`~plpipe.simulate.model.SimulationSetup` to replace
        (``weaving=Weaving(excitation_y_m=0.0)``, ``passive=(...)``).

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    ConfigError
        ``out_dir`` is a file, a non-empty folder without truth.parquet, a
        simulated experiment without ``overwrite``, an unknown option, or a
        set-up the simulator refuses.
    OutputError
        ``out_dir`` cannot be created or written.
    """
    out_dir = Path(out_dir)
    _check_target(out_dir, overwrite)
    setup = seeded_biases(_setup(options), seed, biases, bias_scale)
    simulation = simulate(setup, duration_s, rate_hz, seed)
    arguments = command_line(seed, duration_s, rate_hz, biases, bias_scale)
    if options:
        arguments += f" (and set-up options {', '.join(sorted(options))})"
    document = {"generator": f"plpipe simulate {arguments}", "setup": dataclasses.asdict(setup)}
    make_folder(out_dir)
    write_truth(out_dir / TRUTH_FILE, simulation, document)
    atomic_write_text(out_dir / REFERENCE_FILE, reference_csv(simulation))
    atomic_write_text(out_dir / PASSIVE_FILE, passive_csv(simulation))
    atomic_write_text(out_dir / LASER_FILE, laser_csv(simulation))
    window = (setup.reference_clock.start_s, round(setup.reference_clock.start_s + duration_s, TIME_DECIMALS))
    biases_text = REFERENCE_BIASES_TEXT if reference_biases(seed, biases, bias_scale) else OTHER_BIASES_TEXT
    atomic_write_text(out_dir / CONFIG_FILE, experiment_toml(setup, out_dir.name, arguments, window, biases_text))
    return out_dir
