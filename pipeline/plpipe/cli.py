"""The ``plpipe`` command line: parse options, call stages, map errors to exit codes.

Exit status, the same rule for every command (:func:`exit_status`): 0 done;
1 some experiment could not be processed while others were, or a verdict
was not passed under ``--strict``; 2 nothing could be processed, bad input or usage
(one line ``error: ...`` on stderr).

Each command takes only the options it uses: the option groups below are
combined per command (a stage command also takes the options of the earlier
stages it brings up to date).
"""

from __future__ import annotations

import functools
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import click
from plpipe import __version__
from plpipe.core.rls_settings import RlsEngine, RlsKernel, RlsMode
from plpipe.errors import PlpipeError
from plpipe.io.atomic import discards_done
from plpipe.simulate import defaults as simulation

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
QUIET_ONLY_ATTENTION = -1  # batch verbosity (-q): one line per experiment that failed or did not pass
QUIET_ALL = -2  # batch verbosity (-qq) that prints nothing but the exit status
CONNECT_TIMEOUT_S = 10.0  # [s] default of batch --connect-timeout: to reach the Dask scheduler and to see a first worker


class FiniteFloatRange(click.FloatRange):
    """click's FloatRange that also refuses NaN (it fails no comparison, so no range excludes it)."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value} is not a finite number", param, ctx)
        return number


POSITIVE = FiniteFloatRange(min=0, min_open=True)
NON_NEGATIVE = FiniteFloatRange(min=0)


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
        except OSError as error:  # what the system refused outside plpipe's own mapping: still one line naming the file
            if debug:
                raise
            _fail(f"{error.filename or 'plpipe'}: {error.strerror or error}")
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "-V", "--version", prog_name="plpipe")
@click.option("--debug", is_flag=True, help="Show tracebacks instead of one-line errors.")
def main(debug: bool) -> None:
    """Precise end-effector positions from passive link systems.

    \b
    Example:
      plpipe simulate raw/my-sim && plpipe run raw/my-sim
    """


@main.command()
@click.argument("experiment_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--force", is_flag=True, help="Replace an existing experiment.toml.")
@handle_errors
def init(experiment_dir: Path, force: bool) -> None:
    """Write a commented experiment.toml for a new folder of logs, to fill in.

    It lists the CSV and Parquet logs found in the folder with their columns,
    and every key of the contract with its default; values only you know are
    marked FILL IN, and plpipe names those left until none is. An existing
    experiment.toml is never overwritten (unless --force).

    \b
    Example:
      plpipe init raw/exp-01 && $EDITOR raw/exp-01/experiment.toml
    """
    from plpipe.io.init_template import write_template
    from plpipe.io.placeholders import PLACEHOLDER

    target, template = write_template(experiment_dir, force)
    click.echo(f"wrote {target}: {len(template.logs)} log file(s) listed, {len(template.unfilled)} value(s) to fill in (marked {PLACEHOLDER})")


def emit_json(document: Any) -> None:
    """Print a JSON document on stdout."""
    click.echo(json.dumps(document, indent=2, sort_keys=False))


@main.command()
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random errors, noise and homing biases.")
@click.option("--duration", "duration_s", type=POSITIVE, default=simulation.DEFAULT_DURATION_S, show_default=True, help="Length of the log [s].")
@click.option("--rate", "rate_hz", type=POSITIVE, default=simulation.DEFAULT_RATE_HZ, show_default=True, help="Sampling rate of the reference encoders [Hz].")
@click.option(
    "--biases", type=click.Choice([b.value for b in simulation.Biases]), default=simulation.Biases.DRAWN.value, show_default=True,
    help="Homing biases drawn from the seed, each system's of the size of the demo's (seed 0 keeps the demo's own), or the demo's for every seed.",
)
@click.option("--bias-scale", type=NON_NEGATIVE, default=simulation.DEFAULT_BIAS_SCALE, show_default=True, help="Factor on every injected homing bias (0: none).")
@click.option("--overwrite", is_flag=True, help="Replace the logs of an existing simulated experiment in OUT_DIR.")
@handle_errors
def simulate(out_dir: Path, seed: int, duration_s: float, rate_hz: float, biases: str, bias_scale: float, overwrite: bool) -> None:
    """Write a simulated experiment folder of the paper's set-up (plus truth.parquet).

    Every seed gives other tracking errors, clock jitter, laser noise and
    homing biases; the same seed and options give the same bytes. An
    existing experiment folder is refused unless --overwrite is given (and
    then only if it holds a simulation's truth.parquet).

    \b
    Example:
      plpipe simulate raw/sim-01 --seed 1 --duration 30 --rate 500
      plpipe simulate raw/sim-02 --seed 2 --bias-scale 3
    """
    from plpipe.simulate.writer import simulate_experiment

    folder = simulate_experiment(out_dir, seed=seed, duration_s=duration_s, rate_hz=rate_hz, biases=simulation.Biases(biases), bias_scale=bias_scale, overwrite=overwrite)
    click.echo(f"wrote {folder}")


def _forgetting_factor(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    """``--lambda``, checked by the rule of ``[rls] lambda`` (the one check of its range)."""
    if value is None:
        return None
    from plpipe.io.config import check_forgetting_factor

    try:
        return check_forgetting_factor(value, None, "--lambda")
    except PlpipeError as error:
        raise click.BadParameter(error.message, ctx, param) from None


def lambda_option(help_text: str) -> Callable[..., Any]:
    """The ``--lambda`` option (``forgetting_factor`` in the code)."""
    return click.option("--lambda", "forgetting_factor", type=float, default=None, callback=_forgetting_factor, help=help_text)


DIRECTORY = click.Path(file_okay=False, path_type=Path)


def option_group(*decorators: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """One decorator applying several click options, listed in the order ``--help`` shows them."""

    def apply(command: Callable[..., Any]) -> Callable[..., Any]:
        for decorator in reversed(decorators):
            command = decorator(command)
        return command

    return apply


#: What every command that runs stages takes: where the tables go, and whether to rerun.
STAGE_OPTIONS = option_group(
    click.option("--processed", "processed_root", type=DIRECTORY, default=Path("processed"), show_default=True, help="Root of the processed tables."),
    click.option("--force", is_flag=True, help="Rerun stages even when their inputs are unchanged."),
    click.option("--dry-run", is_flag=True, help="Only print which stages would run, and why."),
)
#: The RLS overrides: taken by the bias stage and every command that brings it up to date.
RLS_OPTIONS = option_group(
    lambda_option("RLS forgetting factor in (0, 1], overrides [rls] lambda."),
    click.option("--mode", type=click.Choice(RlsMode, case_sensitive=False), default=None, help="RLS mode, overrides [rls] mode."),
    click.option("--engine", type=click.Choice(RlsEngine, case_sensitive=False), default=None, help="RLS engine, overrides [rls] engine."),
)
#: Where the reports go: taken by the report stage, run and batch.
REPORT_OPTIONS = option_group(
    click.option("--reports", "reports_root", type=DIRECTORY, default=Path("reports"), show_default=True, help="Root of the reports."),
)
#: How much run and batch say.
VERBOSITY_OPTIONS = option_group(
    click.option("-q", "--quiet", count=True, help="Only what failed or did not pass (-qq: nothing but the exit status and an exit-2 error line)."),
    click.option("-v", "--verbose", count=True, help="A line for every stage or experiment, even unchanged ones, also when not on a terminal."),
)
#: Where one experiment's outputs go inside the roots: taken by run and every stage command (batch knows its root).
RAW_ROOT_OPTIONS = option_group(
    click.option("--raw-root", "raw_root", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None,
                 help="Root of the lab's raw tree: outputs mirror the folder's path below it, as a batch of that root writes them [default: named after the folder]."),
)
#: How the cache verifies files (run and batch): by content with --rehash.
REHASH_OPTIONS = option_group(
    click.option("--rehash", is_flag=True, help="Verify every input and output by content, not by size and modification time (slower; e.g. weekly)."),
)
#: Every option that changes what a run computes or writes (run and batch).
ALL_RUN_OPTIONS = option_group(STAGE_OPTIONS, RLS_OPTIONS, REPORT_OPTIONS, REHASH_OPTIONS)


def _options(**kwargs: Any):
    from plpipe.io.experiment import RunOptions

    return RunOptions(**kwargs)


def _stage_line(experiment: str, report: Any, dry_run: bool) -> str:
    if not report.ran:
        return f"{experiment}: {report.name}: up to date"
    return f"{experiment}: {report.name}: {'would run' if dry_run else 'ran'} ({report.reason})"


def run_one(experiment_dir: Path, options: Any, until: str | None = None, verbosity: int = 0) -> Any:
    """Run the stages of one experiment, saying what ran on stderr.

    Stage lines go to stderr on a terminal (always with ``verbosity > 0``,
    and on stdout in a dry run); the RLS warnings unless ``verbosity < 0``.
    """
    from plpipe.runner.pipeline import run_experiment

    name = experiment_dir.name
    chatty = options.dry_run or verbosity > 0 or (verbosity == 0 and sys.stderr.isatty())

    def on_stage(report: Any) -> None:
        if chatty:
            click.echo(_stage_line(name, report, options.dry_run), err=not options.dry_run)

    def on_wait() -> None:
        if verbosity >= 0:
            click.echo(f"{name}: waiting for another plpipe process to finish with it", err=True)

    result = run_experiment(experiment_dir, options, until=until, on_stage=on_stage, on_wait=on_wait)
    if "bias" in result.ran and not options.dry_run and verbosity >= 0 and result.context.rls.engine is RlsEngine.FAST:
        warn_fallback_kernel()
    if not options.dry_run and verbosity >= 0:
        for warning in stored_warnings(result):
            click.echo(f"warning: {name}: {warning}", err=True)
    return result


@functools.cache
def warn_fallback_kernel() -> None:
    """Say once per process when the fast RLS engine runs its numpy kernel (not compiled, or forced)."""
    from plpipe.core.rls_kernel import selected_kernel

    choice = selected_kernel()
    if choice.kernel is RlsKernel.NUMPY:
        click.echo(f"warning: RLS: the fast engine runs its numpy kernel ({choice.reason}): slower, the same numbers", err=True)


def stored_warnings(result: Any) -> list[str]:
    """The warnings stored with the outputs, the same on a cached rerun as on the first run.

    Up to ``check``: check.json's (every RLS and coverage warning); up to
    ``bias``: the RLS diagnostics'; none before.
    """
    from plpipe.stages import bias, check

    ran_to = {stage.name for stage in result.stages}
    if check.NAME in ran_to:
        return list(check.load(result.context)["warnings"])
    if bias.NAME in ran_to:
        return [check.RLS_PREFIX + warning for warning in check.rls_warnings(result.context)]
    return []


def exit_status(experiments: int, unusable: int, gate_failed: bool) -> int:
    """The one exit-status rule of ``run`` and ``batch`` (the README's table).

    2 when nothing could be processed (every experiment given had bad input
    or crashed); 1 when some experiment could not be processed or, under
    ``--strict``, a check did not pass; 0 otherwise.
    """
    if experiments and unusable == experiments:
        return EXIT_BAD_INPUT
    if unusable or gate_failed:
        return EXIT_FAILED
    return EXIT_OK


STAGE_HELP = {
    "ingest": "Read the raw logs: joint angles on the reference timeline and the laser interval (ingest.parquet).",
    "positions": "Forward kinematics and resolution covariance of every system (positions.parquet, Eq. 1-5).",
    "fuse": "Maximum-likelihood fusion of the systems (fused.parquet, Eq. 11-12).",
    "bias": "RLS joint-angle bias removal and corrected positions (bias.parquet, Eq. 32-36).",
    "check": "Table III, the consistency of the chains, the coverage of the logs and one verdict with its reasons (check.json).",
    "report": "Self-contained HTML report with figures and paper tables (reports/<experiment>/).",
}
STRICT_HELP = "Exit 1 when a verdict is not passed (failed, inconsistent or incomplete)."
#: The options of each stage command: its own and those of the earlier stages it brings up to date.
STAGE_COMMAND_OPTIONS = {
    "ingest": (STAGE_OPTIONS, RAW_ROOT_OPTIONS),
    "positions": (STAGE_OPTIONS, RAW_ROOT_OPTIONS),
    "fuse": (STAGE_OPTIONS, RAW_ROOT_OPTIONS),
    "bias": (STAGE_OPTIONS, RAW_ROOT_OPTIONS, RLS_OPTIONS),
    "check": (STAGE_OPTIONS, RAW_ROOT_OPTIONS, RLS_OPTIONS),
    "report": (STAGE_OPTIONS, RAW_ROOT_OPTIONS, RLS_OPTIONS, REPORT_OPTIONS),
}
STAGE_NOTE = (
    "Earlier stages are brought up to date first when their inputs changed; up-to-date stages are skipped. "
    "A stage takes only the options that it or an earlier stage uses."
)


def _stage_command(name: str) -> None:
    @option_group(*STAGE_COMMAND_OPTIONS[name])
    @click.argument("experiment_dir", type=DIRECTORY)
    @handle_errors
    def command(experiment_dir: Path, **kwargs: Any) -> None:
        as_json, strict = kwargs.pop("as_json", False), kwargs.pop("strict", False)
        result = run_one(experiment_dir, _options(**kwargs), until=name)
        if kwargs["dry_run"]:
            return
        if name != "check":
            click.echo(f"{name}: {result.stages[-1].outputs[0]}")
            return
        from plpipe.report.summary import format_check_summary
        from plpipe.stages import check

        document = check.load(result.context)
        if as_json:
            emit_json(document)
        else:
            click.echo(format_check_summary(document))
        if strict and not document["passed"]:
            sys.exit(EXIT_FAILED)

    command.__doc__ = f"{STAGE_HELP[name]}\n\n{STAGE_NOTE}\n\n\b\nExample:\n  plpipe {name} raw/demo-weaving"
    if name == "check":
        command.__doc__ = command.__doc__.replace("Example:", "Prints the verdict and Table III; --strict exits 1 unless the verdict is passed.\n\n\b\nExample:", 1)
        command = click.option("--json", "as_json", is_flag=True, help="Print check.json on stdout.")(command)
        command = click.option("--strict", is_flag=True, help=STRICT_HELP)(command)
    main.command(name=name)(command)


for _name in STAGE_HELP:
    _stage_command(_name)


@main.command()
@ALL_RUN_OPTIONS
@RAW_ROOT_OPTIONS
@VERBOSITY_OPTIONS
@click.argument("experiment_dirs", nargs=-1, required=True, type=DIRECTORY)
@click.option("--strict", is_flag=True, help=STRICT_HELP)
@handle_errors
def run(experiment_dirs: tuple[Path, ...], strict: bool, quiet: int, verbose: int, **kwargs: Any) -> None:
    """Run every stage (ingest, positions, fuse, bias, check, report) and print Table III.

    Stages whose inputs did not change since their last run are skipped
    (--force reruns them). A verdict other than passed (failed, inconsistent,
    incomplete) is reported with its reasons, but is an error only with
    --strict. With several experiments, one with bad input is reported
    (error: ...) and the others still run. Exit status: 0 done, 1 some
    experiment could not be processed (or a verdict was not passed under
    --strict), 2 nothing could be processed or usage (as for batch).

    \b
    Example:
      plpipe run raw/demo-weaving
      plpipe run raw/exp-01 raw/exp-02 --lambda 0.9999 --strict -q
    """
    from plpipe.report.summary import format_check_summary
    from plpipe.runner.guard import refuse_overlaps
    from plpipe.stages import check, report

    options, verbosity = _options(**kwargs), verbose - quiet
    refuse_overlaps(experiment_dirs, options)  # before any experiment is processed
    failed, bad = False, 0
    for folder in experiment_dirs:
        try:
            result = run_one(folder, options, verbosity=verbosity)
        except PlpipeError as error:
            if len(experiment_dirs) == 1:
                raise
            if verbosity > -2:
                click.echo(f"error: {error}", err=True)
            bad += 1
            continue
        if options.dry_run:
            continue
        document = check.load(result.context)
        failed |= document["verdict"] != "passed"
        if verbosity >= 0 or (verbosity == -1 and not document["passed"]):
            click.echo(format_check_summary(document, result.context.reports / report.OUTPUT))
    sys.exit(exit_status(len(experiment_dirs), bad, strict and failed))


def parse_pose(value: str) -> tuple[float, float, float]:
    """Parse ``X,Y,PHI`` (m, m, rad)."""
    try:
        x, y, phi = (float(part) for part in value.split(","))
        if not all(map(math.isfinite, (x, y, phi))):
            raise ValueError(value)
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
        raise error.located(config.path, f"--at {pose}")
    if as_json:
        emit_json(analysis.to_dict())
    else:
        click.echo(format_resolution_table(analysis))


TABLE_FORMATS = ("csv", "latex", "markdown")
FIGURE_FORMATS = ("pdf", "svg", "png")


@main.command()
@click.argument("processed_dirs", nargs=-1, required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--table", "kind", type=click.Choice(["means", "resolution"]), default=None, help="means: Table III; resolution: Table II.")
@click.option("--figures", "figures_dir", type=click.Path(file_okay=False, path_type=Path), default=None, help="Redraw the report's figures for a journal into DIR/<experiment>/.")
@click.option("--format", "fmt", type=click.Choice([*TABLE_FORMATS, *FIGURE_FORMATS]), default=None, help="Table: csv (default), latex, markdown. Figures: pdf (default), svg, png.")
@click.option("--layout", type=click.Choice(["paper", "long"]), default=None, help="LaTeX tables: paper (default, as the paper prints them) or long (one row per experiment and system, as CSV).")
@click.option("--width", default="single", show_default=True, help="Figures: single (3.5 in), double (7.16 in) or a width in inches.")
@click.option("--decimals", type=click.IntRange(min=0), default=2, show_default=True, help="Decimals of LaTeX and Markdown (CSV keeps full precision).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Write the table to FILE instead of stdout.")
@handle_errors
def export(processed_dirs: tuple[Path, ...], kind: str | None, figures_dir: Path | None, fmt: str | None,
           layout: str | None, width: str, decimals: int, output: Path | None) -> None:
    """A paper table across experiments, or the report's figures at a journal's column width.

    Each PROCESSED_DIR is a processed root (every experiment under it) or one
    experiment's folder. Give --table or --figures.

    \b
    Example:
      plpipe export processed --table means --format latex -o table3.tex
      plpipe export processed/demo-weaving --table resolution --format markdown
      plpipe export processed --figures paper-figures --width single --format pdf
    """
    if (kind is None) == (figures_dir is None):
        raise click.UsageError("give either --table or --figures")
    _refuse_given(("layout", "decimals", "output") if figures_dir is not None else ("width",),
                  "--figures" if figures_dir is not None else "--table")
    if figures_dir is not None:
        _export_figures(processed_dirs, figures_dir, fmt or "pdf", width)
        return
    from plpipe.io.atomic import atomic_write_text
    from plpipe.report.export import TableKind, export_table, load_checks
    from plpipe.report.formatting import TableFormat
    from plpipe.report.latex_layout import Layout

    if fmt not in (None, *TABLE_FORMATS):
        raise click.UsageError(f"--format {fmt} is for figures; a table is csv, latex or markdown")
    text = export_table(load_checks(list(processed_dirs)), TableKind(kind), TableFormat(fmt or "csv"), decimals,
                        None if layout is None else Layout(layout))
    if output is None:
        click.echo(text, nl=not text.endswith("\n"))
    else:
        atomic_write_text(output, text)
        click.echo(f"wrote {output}", err=True)


def _refuse_given(names: tuple[str, ...], mode: str) -> None:
    """Usage error for an option given on the command line that ``mode`` does not use."""
    context = click.get_current_context()
    given = [name for name in names if context.get_parameter_source(name) is click.core.ParameterSource.COMMANDLINE]
    if given:
        options = ", ".join(f"--{name}" for name in given)
        raise click.UsageError(f"{options} {'has' if len(given) == 1 else 'have'} no effect with {mode}")


def _export_figures(processed_dirs: tuple[Path, ...], figures_dir: Path, fmt: str, width: str) -> None:
    """``export --figures``: every experiment's figures at the journal width, one folder each."""
    from plpipe.report.export import check_files
    from plpipe.report.journal import FigureFormat, export_figures, parse_width
    from plpipe.report.load import inputs_from_processed
    from plpipe.stages.report import processed_files

    if fmt not in FIGURE_FORMATS:
        raise click.UsageError(f"--format {fmt} is for tables; figures are pdf, svg or png")
    style = parse_width(width)
    for folder in [path.parent for directory in processed_dirs for path in check_files(directory)]:
        written = export_figures(inputs_from_processed(processed_files(folder)), figures_dir / folder.name, style,
                                 FigureFormat(fmt))
        click.echo(f"wrote {len(written)} figures to {figures_dir / folder.name}", err=True)


def needs_attention(result: dict[str, Any]) -> bool:
    """An experiment that could not be processed, or whose verdict is not passed."""
    return result["status"] != "ok" or result.get("check", {}).get("verdict") != "passed"


class Progress:
    """A one-line progress bar on a terminal; plain log lines otherwise.

    Verbosity 0: a line for every experiment that did work or needs
    attention, with its warnings; 1: every experiment; -1: one line per
    experiment that needs attention (nothing when all passed); -2: nothing.
    """

    def __init__(self, total: int, verbosity: int):
        self.total, self.done, self.verbosity = total, 0, verbosity
        self.bar = sys.stderr.isatty() and verbosity >= 0

    def __call__(self, result: dict[str, Any]) -> None:
        self.done += 1
        if self.bar:
            width = 30
            filled = width * self.done // max(self.total, 1)
            click.echo(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} {result['experiment'][:40]:<40}", err=True, nl=False)
        if not self._shown(result):
            return
        click.echo(("\r" + self._line(result).ljust(80)) if self.bar else self._line(result), err=True)
        for warning in result.get("check", {}).get("warnings", []) if self.verbosity >= 0 else ():
            click.echo(f"{result['experiment']}: warning: {warning}", err=True)

    def _shown(self, result: dict[str, Any]) -> bool:
        if self.verbosity < 0:
            return self.verbosity == QUIET_ONLY_ATTENTION and needs_attention(result)
        return needs_attention(result) or self.verbosity > 0 or (bool(result["ran"]) and not self.bar)

    def _line(self, result: dict[str, Any]) -> str:
        if result["status"] != "ok":
            return f"{result['experiment']}: FAILED: {result['error']}"
        waited = " (waited for another plpipe process)" if result["waited_for_lock"] else ""
        ran = ", ".join(result["ran"]) or "nothing to do"
        return f"{result['experiment']}: ran {ran}{waited}; {self._verdict(result.get('check'))}; {result['seconds']:.1f} s"

    @staticmethod
    def _verdict(check: dict[str, Any] | None) -> str:
        if check is None:
            return "no check"
        warnings = len(check["warnings"])
        counted = f", {warnings} warning{'s' if warnings != 1 else ''}" if warnings else ""
        if check["verdict"] == "passed":
            return f"check passed{counted}"
        return f"check {check['verdict']}{counted}: {' '.join(check['reasons'])}"

    def close(self) -> None:
        if self.bar:
            click.echo("", err=True)


@main.command()
@click.argument("raw_root", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--jobs", "-j", type=click.IntRange(min=1), default=None, help="Parallel local processes [default: number of cores]; not used with --scheduler.")
@click.option("--scheduler", envvar="PLPIPE_SCHEDULER", default=None, metavar="tcp://HOST:PORT", help="Run the experiments on this Dask scheduler's workers (env: PLPIPE_SCHEDULER; needs plpipe[dask]).")
@click.option("--connect-timeout", "connect_timeout_s", type=click.FloatRange(min=0, min_open=True), default=CONNECT_TIMEOUT_S, show_default=True, help="Seconds to reach the scheduler and to see a worker.")
@ALL_RUN_OPTIONS
@VERBOSITY_OPTIONS
@click.option("--strict", is_flag=True, help="Exit 1 also when a verdict is not passed (failed, inconsistent or incomplete).")
@handle_errors
def batch(raw_root: Path, jobs: int | None, scheduler: str | None, connect_timeout_s: float, strict: bool, quiet: int, verbose: int, **kwargs: Any) -> None:
    """Process every experiment folder under RAW_ROOT in parallel, skipping what is up to date.

    Outputs mirror each folder's path below RAW_ROOT (raw/2026-01/run1 ->
    processed/2026-01/run1). One broken experiment never stops the others.
    Writes reports/index.html and processed/batch-summary.json. With
    --scheduler the experiments run on a Dask cluster whose workers see
    RAW_ROOT, --processed and --reports at the same paths. Exit status: 0
    all succeeded, 1 some experiment failed (bad input, a crash, a worker
    that died) or, with --strict, a verdict was not passed (a verdict is
    not a failure otherwise), 2 every experiment failed, or usage, or a
    cluster that cannot be used (as for run). With -q nothing is printed
    when every experiment was processed and passed, and one line for each
    that was not.

    \b
    Example:
      plpipe batch raw --jobs 2
      plpipe batch /data/lab/raw --processed /data/lab/processed --reports /data/lab/reports -q
      plpipe batch /data/lab/raw --scheduler tcp://head-node:8786 --processed /data/lab/processed --reports /data/lab/reports
    """
    import contextlib
    import time

    from plpipe.report.index import write_index
    from plpipe.runner.batch import batch_summary, default_jobs, find_experiments, run_batch, write_summary
    from plpipe.runner.guard import refuse_overlaps

    options = _options(raw_root=raw_root, **kwargs)
    folders = find_experiments(raw_root)
    verbosity = verbose - quiet
    if not folders:
        _fail(f"{raw_root}: no experiment.toml in this folder or below")
    refuse_overlaps([raw_root, *folders], options)  # nothing is written into raw data
    started = time.perf_counter()
    with contextlib.ExitStack() as stack:
        source = None
        if scheduler:
            from plpipe.runner.dask_batch import cluster_source

            source = stack.enter_context(cluster_source(scheduler, connect_timeout_s, folders, options))
        progress = Progress(len(folders), verbosity if not options.dry_run else QUIET_ALL)
        results = run_batch(folders, options, jobs or default_jobs(), on_result=progress, source=source)
        progress.close()
    if not options.dry_run and verbosity >= 0 and options.engine is not RlsEngine.FILTERPY and any("bias" in r["ran"] for r in results):
        warn_fallback_kernel()
    if options.dry_run:
        for result in results:
            reasons = result.get("reasons", {})
            todo = [f"{name} ({why})" for name, why in reasons.items() if name in result["ran"]]
            click.echo(f"{result['experiment']}: " + (result["error"] or ("would run " + ", ".join(todo) if todo else "up to date")))
        gate_failed = False
    else:
        summary = batch_summary(results, raw_root, options, time.perf_counter() - started, scheduler)
        write_summary(summary, options)
        index = write_index(summary, Path(options.reports_root))
        if verbosity >= 0:
            click.echo(f"{summary['succeeded']} of {summary['experiments']} experiments succeeded, {summary['checks_failed']} check(s) not passed; {index}")
        gate_failed = strict and summary["checks_failed"] > 0
    status = exit_status(len(results), sum(result["status"] != "ok" for result in results), gate_failed=gate_failed)
    if status == EXIT_BAD_INPUT:
        _fail(f"{raw_root}: none of the {len(results)} experiment(s) could be processed")
    sys.exit(status)


@main.command()
@click.option("--config", "config_path", type=click.Path(dir_okay=False, path_type=Path), default=None, help="DESIGN.toml; default: the paper's set-up (Table I manipulator, Eq. 20-24).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None, help="Write the design report (HTML) and an experiment.toml fragment here.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@handle_errors
def design(config_path: Path | None, out_dir: Path | None, as_json: bool) -> None:
    """Optimal design of the passive link systems (paper Section III, Eq. 13-19).

    Minimises the evaluation function of Eq. 13-17 under the constraints
    (each PL's end-effector at the manipulator's, each PL's link lengths
    summing to L) and configurable bounds, with SLSQP and analytic gradients.
    Reports the fused resolution at the design pose and over the weaving
    range of Eq. 29, and scores the paper's Table I design by the same
    function.

    \b
    Example:
      plpipe design --json
      plpipe design --config my-design.toml --out design-report
    """
    from plpipe.design.command import format_design_summary, run_design

    result = run_design(config_path, out_dir)
    if as_json:
        emit_json(result)
    else:
        click.echo(format_design_summary(result))


FLUSH_FAILED = 120  # exit status when the output streams cannot be flushed at the end, as Python's own


def _status(code: object) -> int:
    """The exit status of ``SystemExit(code)``, as the interpreter computes it (a message goes to stderr, status 1)."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def entry() -> NoReturn:
    """The ``plpipe`` command: :func:`main`, then leave without the interpreter's teardown.

    The teardown frees every object one by one (about 0.06 s after a run of
    1M samples, whose tables were held in memory); the kernel releases the
    process's memory at once. The files replaced in the background are
    removed (:func:`plpipe.io.atomic.discards_done`) and the output streams
    flushed first.
    """
    try:
        main()
        code = 0
    except SystemExit as leaving:
        code = _status(leaving.code)
    discards_done()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except OSError:  # a closed pipe (plpipe ... | head)
        code = code or FLUSH_FAILED
    os._exit(code)
