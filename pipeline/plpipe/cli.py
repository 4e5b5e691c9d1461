"""The ``plpipe`` command line: parse options, call stages, map errors to exit codes.

Exit status: 0 done; 1 a check failed under ``--strict`` or a batch had
failures; 2 bad input or usage (one line ``error: ...`` on stderr).
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from plpipe import __version__
from plpipe.errors import PlpipeError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def _fail(message: str) -> None:
    click.echo(f"error: {message}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def handle_errors(command: Callable[..., Any]) -> Callable[..., Any]:
    """Turn plpipe errors into one line and exit 2 (a traceback only with --debug)."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        debug = click.get_current_context().find_root().params.get("debug", False)
        try:
            return command(*args, **kwargs)
        except PlpipeError as error:
            if debug:
                raise
            _fail(str(error))
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="plpipe")
@click.option("--debug", is_flag=True, help="Show tracebacks instead of one-line errors.")
def main(debug: bool) -> None:
    """Precise end-effector positions from passive link systems.

    \b
    Example:
      plpipe simulate raw/my-sim && plpipe run raw/my-sim
    """


def emit_json(document: Any) -> None:
    """Print a JSON document on stdout."""
    click.echo(json.dumps(document, indent=2, sort_keys=False))


@main.command()
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random errors and noise.")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0, min_open=True), default=None, help="Length of the log [s].")
@click.option("--rate", "rate_hz", type=click.FloatRange(min=0, min_open=True), default=None, help="Sampling rate of the reference encoders [Hz].")
@handle_errors
def simulate(out_dir: Path, seed: int, duration_s: float | None, rate_hz: float | None) -> None:
    """Write a simulated experiment folder of the paper's set-up (plus truth.parquet).

    \b
    Example:
      plpipe simulate raw/sim-01 --seed 1 --duration 30 --rate 500
    """
    from plpipe.stages.simulate import simulate_experiment

    kwargs = {k: v for k, v in {"duration_s": duration_s, "rate_hz": rate_hz}.items() if v is not None}
    folder = simulate_experiment(out_dir, seed=seed, **kwargs)
    click.echo(f"wrote {folder}")


def experiment_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """Options shared by ``run`` and every stage command."""
    decorators = [
        click.option("--processed", "processed_root", type=click.Path(file_okay=False, path_type=Path), default=Path("processed"), show_default=True, help="Root of the processed tables."),
        click.option("--reports", "reports_root", type=click.Path(file_okay=False, path_type=Path), default=Path("reports"), show_default=True, help="Root of the reports."),
        click.option("--lambda", "forgetting_factor", type=click.FloatRange(0, 1, min_open=True), default=None, help="RLS forgetting factor, overrides [rls] lambda."),
        click.option("--mode", type=click.Choice(["online", "offline"]), default=None, help="RLS mode, overrides [rls] mode."),
        click.option("--engine", type=click.Choice(["fast", "filterpy"]), default=None, help="RLS engine, overrides [rls] engine."),
        click.option("--force", is_flag=True, help="Rerun stages even when their inputs are unchanged."),
    ]
    for decorator in reversed(decorators):
        command = decorator(command)
    return command


def _options(**kwargs: Any):
    from plpipe.stages.context import RunOptions

    return RunOptions(**kwargs)


STAGE_HELP = {
    "ingest": "Read the raw logs: joint angles on the reference timeline and the laser interval (ingest.parquet).",
    "positions": "Forward kinematics and resolution covariance of every system (positions.parquet, Eq. 1-5).",
    "fuse": "Maximum-likelihood fusion of the systems (fused.parquet, Eq. 11-12).",
    "bias": "RLS joint-angle bias removal and corrected positions (bias.parquet, Eq. 32-36).",
    "check": "Means before/after bias removal against the laser interval (check.json, Table III).",
    "report": "Self-contained HTML report with figures and paper tables (reports/<experiment>/).",
}


def _stage_command(name: str) -> None:
    @experiment_options
    @click.argument("experiment_dir", type=click.Path(file_okay=False, path_type=Path))
    @handle_errors
    def command(experiment_dir: Path, **kwargs: Any) -> None:
        from plpipe.stages.pipeline import run_experiment

        result = run_experiment(experiment_dir, _options(**kwargs), only=[name])
        for stage in result.stages:
            click.echo(f"{stage.name}: wrote {stage.output}")

    command.__doc__ = f"{STAGE_HELP[name]}\n\n\b\nExample:\n  plpipe {name} raw/demo-weaving"
    main.command(name=name)(command)


for _name in ("ingest", "positions", "fuse"):
    _stage_command(_name)


def parse_pose(value: str) -> tuple[float, float, float]:
    """Parse ``X,Y,PHI`` (m, m, rad)."""
    try:
        x, y, phi = (float(part) for part in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected X,Y,PHI in m, m, rad (e.g. 0.444,0.050,-1.571), got {value!r}") from None
    return x, y, phi


@main.command()
@click.argument("experiment_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--at", "pose", required=True, metavar="X,Y,PHI", help="Pose of the reference end-effector [m, m, rad].")
@click.option("--json", "as_json", is_flag=True, help="Print JSON for machines instead of the table.")
@handle_errors
def resolution(experiment_dir: Path, pose: str, as_json: bool) -> None:
    """Resolution of every system and of the MLE fusion at one pose (Section III-C, Table II).

    Each system's joint angles come from inverse kinematics (its elbow branch,
    its tool angle offset); the resolution along x and y is the projection of
    its resolution ellipse on each axis.

    \b
    Example:
      plpipe resolution raw/demo-weaving --at 0.444,0.050,-1.571
      plpipe resolution raw/demo-weaving --at 0.444,0.050,-1.571 --json
    """
    from plpipe.core.resolution import format_resolution_table, resolution_at_pose
    from plpipe.io.config import load_config

    x, y, phi = parse_pose(pose)
    config = load_config(experiment_dir)
    try:
        analysis = resolution_at_pose([s.chain for s in config.systems], x, y, phi)
    except PlpipeError as error:  # say which file and option the pose came from
        if error.file is not None:
            raise
        raise type(error)(error.message, config.path, f"--at {pose}") from error
    if as_json:
        emit_json(analysis.to_dict())
    else:
        click.echo(format_resolution_table(analysis))
