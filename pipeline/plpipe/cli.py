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
