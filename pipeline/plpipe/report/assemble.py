"""The figures and tables of one experiment's report, with their captions."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from plpipe.report import figures, path_view
from plpipe.report.decimate import DISPLAY_BUCKETS
from plpipe.report.digest import ReportDigest
from plpipe.report.figure_style import REPORT_STYLE, FigureStyle
from plpipe.report.latex_layout import means_latex, resolution_latex
from plpipe.report.rls_view import settled_samples
from plpipe.report.skeleton import joint_labels
from plpipe.report.numbers import format_fixed
from plpipe.report.style import display_name, series_colours
from plpipe.report.tables import RESOLUTION_SCIENTIFIC, Table, means_table, resolution_available, resolution_table
from plpipe.report.truth import truth_error_table
from plpipe.report.views import value_text

TRACE_PREFIX = "trace_"  # RLS diagnostics traced at the samples listed in trace_samples


@dataclass(frozen=True)
class FigureSpec:
    """One report figure before it is saved: file stem, heading, caption and the drawing."""

    name: str
    title: str
    caption: str
    figure: Figure


@dataclass(frozen=True)
class TableSpec:
    """One report table: file stem, the data, its scientific-notation columns and its paper LaTeX layout.

    ``paper_latex(table, decimals)`` gives the ``.tex`` file in the paper's
    layout (see :mod:`plpipe.report.latex_layout`); None: the long layout.
    """

    name: str
    table: Table
    scientific: tuple[str, ...] = ()
    paper_latex: Callable[[Table, int], str] | None = None


def colour_key(names: tuple[str, ...], labels: Mapping[str, str] | None = None) -> str:
    """``manipulator black, pl1 red, ...`` for a caption (display labels where given)."""
    colours = series_colours(list(names))
    return ", ".join(f"{display_name(n, labels)} {colours[n].removeprefix('tab:')}" for n in names)


def _decimation_note(samples: int) -> str:
    if samples <= 2 * DISPLAY_BUCKETS:
        return f"All {samples} samples drawn."
    return (f"The {samples} samples are drawn as a min/max envelope of {DISPLAY_BUCKETS} time buckets "
            "(every extreme kept).")


def _y_figure(inputs: ReportDigest, style: FigureStyle, when: str) -> FigureSpec:
    """Fig. 9 (``when="before"``) or Fig. 10 (``"after"``) analogue."""
    check = inputs.check
    means = {name: float(check["systems"][name][f"mean_y_{when}_m"]) for name in inputs.estimates}
    window = tuple(float(v) for v in check["window_s"])
    number, action = (9, "before") if when == "before" else (10, "after")
    paper = f"Fig. {number}"
    timeline = inputs.timeline
    figure = figures.y_over_time(
        (timeline.first, timeline.last), inputs.before if when == "before" else inputs.after, inputs.laser, means,
        tuple(float(v) for v in check["true_range_m"]), window, f"{action} bias removal", style, inputs.labels,
    )
    caption = (
        f"End-effector y over time {action} bias removal (cf. the paper's {paper}): {colour_key(inputs.estimates, inputs.labels)}. "
        "Green band: laser range of existence of the true y, min(L1, L2) <= Yr <= max(L1, L2) (Eq. 31); "
        "green dashed lines: the true range [mean(yr_lo), mean(yr_hi)]; other dashed lines: the mean of each "
        f"estimate over the check window t = {format_fixed(window[0], 2)} to {format_fixed(window[1], 2)} s "
        f"(grey: outside the window). {_decimation_note(timeline.samples)}"
    )
    return FigureSpec(f"fig{number}_y_{when}", f"y {action} bias removal ({paper})", caption, figure)


def _bias_figure(inputs: ReportDigest, style: FigureStyle) -> FigureSpec | None:
    columns = inputs.biases
    if not columns:
        return None
    timeline = inputs.timeline
    biases = {system: dict(zip(joint_labels(names), names.values())) for system, names in columns.items()}
    settled_at = settled_samples(inputs.rls_diagnostics, timeline.samples)
    settled = {
        system: {label: (timeline.at(settled_at[c]), inputs.bias_at[c][settled_at[c]])
                 for label, c in zip(joint_labels(names), names) if c in settled_at}
        for system, names in columns.items()
    }
    final = "; ".join(
        f"{display_name(s, inputs.labels)}: "
        + ", ".join(f"{value_text(inputs.final_biases[c] * figures.MRAD_PER_RAD)}" for c in names)
        for s, names in columns.items()
    )
    provenance = inputs.provenance
    caption = (
        "Joint-angle bias estimates of the recursive least squares (Eq. 32-34) over time, used to correct the "
        f"joint angles (Eq. 35); forgetting factor λ = {value_text(provenance.get('lambda'))}, "
        f"mode {value_text(provenance.get('mode'))}. Final values [mrad]: {final}. "
        + ("Dots: where each estimate enters the tolerance band around its final value for good (the settling "
           "times of the RLS diagnostics table). " if any(settled.values()) else "")
        + _decimation_note(timeline.samples)
    )
    figure = figures.bias_convergence(biases, style, inputs.labels, settled)
    return FigureSpec("bias_convergence", "Bias estimates (convergence)", caption, figure)


def numeric_vector(value: Any) -> np.ndarray | None:
    """``value`` as a non-empty 1-D float array of finite numbers, or None if it is anything else."""
    if not isinstance(value, (list, tuple)) or not value:
        return None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return None
    array = np.asarray(value, dtype=float)
    return array if np.all(np.isfinite(array)) else None


def _rls_figure(inputs: ReportDigest, style: FigureStyle) -> FigureSpec | None:
    """Scalar RLS traces over time and the information eigenvalues, when the diagnostics hold them."""
    diagnostics = inputs.rls_diagnostics
    samples_key = f"{TRACE_PREFIX}samples"
    samples = numeric_vector(diagnostics.get(samples_key))
    traces = {}
    if samples is not None and np.all((samples >= 0) & (samples < inputs.timeline.samples) & (samples == np.round(samples))):
        candidates = {k: numeric_vector(v) for k, v in diagnostics.items() if k.startswith(TRACE_PREFIX)}
        traces = {k: v for k, v in candidates.items() if k != samples_key and v is not None and v.size == samples.size}
    eigenvalues = numeric_vector(diagnostics.get("information_eigenvalues"))
    if eigenvalues is not None and not np.any(eigenvalues > 0):
        eigenvalues = None
    if not traces and eigenvalues is None:
        return None
    t = np.array([inputs.timeline.at(s) for s in samples]) if traces else np.zeros(0)
    traced = ", ".join(name.removeprefix(TRACE_PREFIX).replace("_", " ") for name in traces)
    parts = [f"the {traced} at {samples.size} traced samples over time"] if traces else []
    if eigenvalues is not None:
        parts.append("the eigenvalues of the information matrix of the bias unknowns (ascending; a small one is a "
                     "weakly excited direction of Eq. 33)")
    caption = (
        f"RLS diagnostics of the bias stage: {' and '.join(parts)}. Wind-up flagged: "
        f"{value_text(diagnostics.get('windup'))}; warnings: {len(diagnostics.get('warnings') or [])}."
    )
    figure = figures.rls_diagnostics(t, traces, eigenvalues, style)
    return FigureSpec("rls_diagnostics", "RLS excitation and wind-up", caption, figure)


def _path_figure(inputs: ReportDigest, style: FigureStyle) -> FigureSpec:
    sigma = {}
    if resolution_available(inputs.check):
        resolution = inputs.check["resolution"]
        sigma = {name: np.asarray(entry["sigma_m2"], dtype=float) for name, entry in resolution["systems"].items()}
        sigma["mle"] = np.asarray(resolution["mle"]["sigma_m2"], dtype=float)
    view = inputs.path
    figure, scale = figures.path_with_ellipses(view, sigma, style, inputs.labels)
    first, last = view.span_s
    drawn = ("the whole log" if view.whole else
             f"t = {format_fixed(first, 2)} to {format_fixed(last, 2)} s, {path_view.PATH_CYCLES} periods of "
             "the motion from the middle of the log (the other periods repeat them)")
    caption = (
        f"Left: x-y path of every estimate before bias removal ({colour_key(inputs.estimates, inputs.labels)}) over {drawn}, "
        f"with the resolution ellipses of Eq. 5 and 12 at {path_view.POSES_PER_PATH} poses spread along it, "
        f"magnified {scale:g} times; "
        "the axes are not to the same scale. Right: the resolution ellipses at the mean pose, true size in µm "
        "(unit encoder pulse), whose projections on x and y are the resolutions of Table II"
        + ("." if sigma else " (not available: no resolution analysis at the mean pose).")
    )
    return FigureSpec("xy_path_ellipses", "Path and resolution ellipses", caption, figure)


def _truth_figure(inputs: ReportDigest, style: FigureStyle) -> FigureSpec:
    caption = (
        "Error of y against the simulated truth (truth.parquet) before (top) and after (bottom) bias removal, "
        f"{colour_key(inputs.estimates, inputs.labels)}. {_decimation_note(inputs.timeline.samples)}"
    )
    truth = inputs.truth
    figure = figures.truth_errors(truth.before, truth.after, style, inputs.labels)
    return FigureSpec("truth_errors", "Errors against the truth", caption, figure)


FigureBuilder = Callable[[], FigureSpec | None]  # builds one figure (None: nothing to draw)


def figure_builders(inputs: ReportDigest, style: FigureStyle = REPORT_STYLE) -> list[FigureBuilder]:
    """Every figure of the report in page order, as a function building it, drawn in ``style``.

    Each builder can run in any process holding the digest, one at a time
    (save and drop each figure before the next); the bias and RLS figures
    give None when the inputs hold nothing to draw.
    """
    builders: list[FigureBuilder] = [
        partial(_y_figure, inputs, style, "before"),
        partial(_y_figure, inputs, style, "after"),
        partial(_bias_figure, inputs, style),
        partial(_rls_figure, inputs, style),
        partial(_path_figure, inputs, style),
    ]
    if inputs.truth is not None:
        builders.append(partial(_truth_figure, inputs, style))
    return builders


def report_tables(inputs: ReportDigest) -> list[TableSpec]:
    """Table III, Table II and, with truth, the errors against it."""
    tables = [
        TableSpec("table3_means", means_table([inputs.check]), (), partial(means_latex, labels=inputs.labels)),
        TableSpec("table2_resolution", resolution_table([inputs.check]), RESOLUTION_SCIENTIFIC,
                  partial(resolution_latex, labels=inputs.labels)),
    ]
    if inputs.truth is not None:
        tables.append(TableSpec("truth_errors", truth_error_table(inputs.experiment, inputs.truth.sums)))
    return tables
