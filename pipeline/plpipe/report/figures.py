"""Report figures as matplotlib Figures (Agg canvas, no pyplot state).

Every long series arrives as its min/max envelope (:mod:`plpipe.report.digest`
builds them block by block), so a figure costs the same for a 10-second and
for a 10-hour log. Positions are plotted
in [mm] (errors in [um]), joint-angle biases in [mrad].

One function per figure; each takes a :class:`FigureStyle` (the report's by
default, or a journal column's for ``plpipe export --figures``) and the
display labels of the series. Draw and save a journal-style figure under
``matplotlib.rc_context(style.rc())``: type sizes are read while drawing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from plpipe.report.decimate import DISPLAY_BUCKETS, Band, Envelope, minmax_envelope, time_buckets
from plpipe.report.ellipses import display_scale, ellipse_outline, largest_semi_axis
from plpipe.report.numbers import MM_PER_M
from plpipe.report.figure_style import REPORT_STYLE, FigureStyle, LegendPlace
from plpipe.report.path_view import PathView
from plpipe.report.skeleton import (
    LASER_LABEL,
    bias_layout,
    figure_for,
    path_layout,
    rls_layout,
    truth_layout,
    y_layout,
)
from plpipe.report.style import LASER_COLOUR, display_name, series_colours
from plpipe.report.ticks import plain_log_labels
from plpipe.report.truth import UM_PER_M

MRAD_PER_RAD = 1e3  # [mrad/rad]
ELLIPSE_SHARE = 0.1  # magnified semi-axis as a share of the tighter path span [1]

XY = tuple[np.ndarray, np.ndarray]
Labels = Mapping[str, str]  # display label of a series name (see style.display_name)


def new_figure(
    style: FigureStyle, panel_share: float, legend: Sequence[str] = (), columns: int = 1, rows: int = 1,
    **subplot_options: Any,
) -> tuple[Figure, np.ndarray]:
    """A figure of the style's width with its own Agg canvas and a grid of axes (always 2-D), fixed margins.

    Parameters
    ----------
    style : FigureStyle
        Width, margins and legend placement.
    panel_share : float
        Height of each panel as a share of ``style.panel_height_in`` [1].
    legend : sequence of str
        Labels the figure's legend will hold (room is made above the panels
        for a legend on top).
    columns, rows : int
        Grid of panels.

    Constrained layout is not used: measuring every label cost about 40 % of
    a report's time.
    """
    top_in = style.margin_top_in + style.legend_height_in(legend)
    panel_h = style.panel_height_in * panel_share
    height_in = top_in + style.margin_bottom_in + rows * panel_h + (rows - 1) * style.gap_rows_in
    figure = Figure(figsize=(style.width_in, height_in), dpi=style.dpi)
    FigureCanvasAgg(figure)
    with matplotlib.rc_context(style.rc()):
        axes = figure.subplots(rows, columns, squeeze=False, **subplot_options)
    panel_w = (style.width_in - style.margin_left_in - style.margin_right_in - (columns - 1) * style.gap_columns_in)
    figure.subplots_adjust(
        left=style.margin_left_in / style.width_in,
        right=1.0 - style.margin_right_in / style.width_in,
        bottom=style.margin_bottom_in / height_in,
        top=1.0 - top_in / height_in,
        wspace=style.gap_columns_in / (panel_w / columns),  # matplotlib counts gaps in mean panel sizes
        hspace=style.gap_rows_in / panel_h,
    )
    return figure, axes


def _legend(ax: Axes, style: FigureStyle, first: bool = True) -> None:
    """Name the series of ``ax``: beside every axes (report), or once above the panels (journal)."""
    if style.legend is LegendPlace.RIGHT:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize="small")
    elif first:
        handles, labels = ax.get_legend_handles_labels()
        ax.figure.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 1.0), frameon=False,
                         ncols=style.legend_columns(labels), borderaxespad=0.1, columnspacing=1.0,
                         handlelength=1.6)


def _shade_outside_window(ax: Axes, span: tuple[float, float], window: tuple[float, float]) -> None:
    """Grey the parts of the time axis (from ``span[0]`` to ``span[1]``) the check window leaves out."""
    (first, last), (t0, t1) = span, window
    if first < t0:
        ax.axvspan(first, t0, color="0.85", linewidth=0, zorder=0)
    if last > t1:
        ax.axvspan(t1, last, color="0.85", linewidth=0, zorder=0)


def y_over_time(
    span: tuple[float, float],
    y: Mapping[str, Envelope],
    laser: Band,
    means: Mapping[str, float],
    true_range: tuple[float, float],
    window: tuple[float, float],
    title: str,
    style: FigureStyle = REPORT_STYLE,
    labels: Labels | None = None,
) -> Figure:
    """Fig. 9 / Fig. 10 analogue: y of every estimate, the laser range as a band, dashed means.

    Parameters
    ----------
    span : (float, float)
        Times of the first and the last sample [s].
    y : mapping of str to Envelope
        Envelope of y of every system and the MLE, in plotting order [m].
    laser : Band
        Outline of the laser range of existence of the true y (Eq. 31) [m]; NaN where absent.
    means : mapping of str to float
        Mean y of every estimate over the check window [m].
    true_range : (float, float)
        ``[mean(yr_lo), mean(yr_hi)]`` over the window [m].
    window : (float, float)
        Check window [s]; the time outside it is greyed.
    title : str
        Axes title.
    style : FigureStyle
        Size, type and legend placement (the report's by default).
    labels : mapping of str to str, optional
        Display label of each series name (default: the name, ``MLE``).
    """
    names = {name: display_name(name, labels) for name in y}
    figure, axes = figure_for(style, y_layout(list(names.values())))
    ax = axes[0, 0]
    colours = series_colours(list(y))
    ax.fill_between(laser.t, laser.lower * MM_PER_M, laser.upper * MM_PER_M, color=LASER_COLOUR, alpha=0.3,
                    linewidth=0, label=LASER_LABEL)
    for bound in true_range:
        ax.axhline(bound * MM_PER_M, color=LASER_COLOUR, linestyle="--", linewidth=style.mean_line_width_pt)
    for name, shown in y.items():
        ax.plot(shown.t, shown.values * MM_PER_M, color=colours[name], linewidth=style.line_width_pt, label=names[name])
        ax.axhline(means[name] * MM_PER_M, color=colours[name], linestyle="--", linewidth=style.mean_line_width_pt)
    _shade_outside_window(ax, span, window)
    ax.set(xlabel="t [s]", ylabel="y [mm]", title=title)
    ax.margins(x=0)
    _legend(ax, style)
    return figure


def bias_convergence(
    biases: Mapping[str, Mapping[str, Envelope]],
    style: FigureStyle = REPORT_STYLE,
    labels: Labels | None = None,
    settled: Mapping[str, Mapping[str, tuple[float, float]]] | None = None,
) -> Figure:
    """Joint-angle bias estimates over time (RLS, Eq. 34-35), one panel per system.

    Parameters
    ----------
    biases : mapping of system to mapping of joint label to Envelope
        Envelope of the bias estimate of every joint [rad].
    style : FigureStyle
        Size, type and legend placement.
    labels : mapping of str to str, optional
        Display label of each system (the panel titles).
    settled : mapping of system to mapping of joint label to (float, float), optional
        Time [s] and value [rad] of the sample after which each estimate stays
        in its tolerance band (the RLS diagnostics' ``settled_after``), marked
        with a dot on its curve.
    """
    joints = max((list(j) for j in biases.values()), key=len, default=[])
    figure, axes = figure_for(style, bias_layout(joints, len(biases)))
    for row, (ax, (system, estimates)) in enumerate(zip(axes[:, 0], biases.items())):
        marks = (settled or {}).get(system, {})
        for label, shown in estimates.items():
            (line,) = ax.plot(shown.t, shown.values * MRAD_PER_RAD, linewidth=style.line_width_pt, label=label)
            if label in marks:
                t_mark, value = marks[label]
                ax.plot([t_mark], [value * MRAD_PER_RAD], marker="o", linestyle="none",
                        markersize=2 * style.line_width_pt + 2.5, color=line.get_color())
        ax.set(ylabel="bias [mrad]", title=display_name(system, labels))
        ax.margins(x=0)
        _legend(ax, style, first=row == 0)
    axes[-1, 0].set_xlabel("t [s]")
    return figure


def rls_diagnostics(
    t: np.ndarray, traces: Mapping[str, np.ndarray], eigenvalues: np.ndarray | None, style: FigureStyle = REPORT_STYLE
) -> Figure:
    """RLS excitation and wind-up diagnostics: traces over time and the information eigenvalues.

    Parameters
    ----------
    t : ndarray, shape (m,)
        Times of the traced samples [s].
    traces : mapping of str to ndarray, shape (m,)
        Scalar traces of the RLS (e.g. the variance growth ``P_jj / P0_jj``) [1].
    eigenvalues : ndarray, shape (k,), or None
        Eigenvalues of the information matrix of the bias unknowns, ascending
        (small = weakly excited direction); only the positive ones are drawn.
    style : FigureStyle
        Size and type.
    """
    panels = len(traces) + (eigenvalues is not None)
    figure, axes = figure_for(style, rls_layout(panels))
    axis = time_buckets(t, DISPLAY_BUCKETS)
    for ax, (name, values) in zip(axes[:, 0], traces.items()):
        t_shown, v_shown = minmax_envelope(axis, values)
        ax.plot(t_shown, v_shown, color="0.2", linewidth=style.line_width_pt)
        ax.set(xlabel="t [s]", ylabel=name.removeprefix("trace_").replace("_", " "))
        ax.margins(x=0)
    if eigenvalues is not None:
        ax = axes[-1, 0]
        index = np.arange(1, eigenvalues.size + 1)
        positive = eigenvalues > 0
        ax.semilogy(index[positive], eigenvalues[positive], marker="o", markersize=3 * style.line_width_pt + 2,
                    color="tab:purple", linewidth=style.line_width_pt)
        plain_log_labels(ax.yaxis)
        ax.set(xlabel="eigenvalue number (ascending)", ylabel="information eigenvalue", xticks=index)
    return figure


def _plot_span(paths: Mapping[str, XY]) -> float:
    """Extent of the plotted paths along the tighter of x and y [m] (0 if they are one point)."""
    extents = []
    for axis in (0, 1):
        lows = [np.nanmin(xy[axis]) for xy in paths.values()]
        highs = [np.nanmax(xy[axis]) for xy in paths.values()]
        extents.append(float(max(highs) - min(lows)))
    positive = [e for e in extents if e > 0]
    return min(positive) if positive else 0.0


def path_with_ellipses(
    view: PathView,
    mean_pose_sigma: Mapping[str, np.ndarray],
    style: FigureStyle = REPORT_STYLE,
    labels: Labels | None = None,
) -> tuple[Figure, float]:
    """x-y path of every estimate with magnified resolution ellipses, and the ellipses at the mean pose.

    The path is drawn over the view's span (a few periods of a repeated
    motion, the whole log otherwise, see :mod:`plpipe.report.path_view`),
    min/max-decimated, with the ellipses at the view's poses, spread over the
    reference's x extent (the same samples for every estimate).

    Parameters
    ----------
    view : PathView
        Decimated path of every system and the MLE (the reference first), and
        their positions and resolution covariances (Eq. 5, 12) at the poses [m, m^2].
    mean_pose_sigma : mapping of str to ndarray, shape (2, 2)
        Sigma of every estimate at the mean pose [m^2], drawn true size in
        [um]; may be empty (no analysis at the mean pose).
    style : FigureStyle
        Size, type and legend placement.
    labels : mapping of str to str, optional
        Display label of each series name.

    Returns
    -------
    figure : Figure
    scale : float
        Magnification of the ellipses on the path: 1, 2 or 5 times a power of
        ten, the largest that keeps the biggest semi-axis within 10 % of the
        tighter plot extent, at least 1.
    """
    names = {name: display_name(name, labels) for name in view.paths}
    figure, axes = figure_for(style, path_layout(list(names.values())))
    ax_path, ax_mean = axes[0]
    colours = series_colours(list(view.paths))
    posed = any(x.size for x, _ in view.poses.values())
    semi_axis = max(largest_semi_axis(*view.covariances[name]) for name in view.paths) if posed else 0.0
    extent = _plot_span(view.paths)
    scale = max(display_scale(semi_axis, extent, ELLIPSE_SHARE), 1.0) if extent > 0 and semi_axis > 0 else 1.0
    for name, (x, y) in view.paths.items():
        ax_path.plot(x * MM_PER_M, y * MM_PER_M, color=colours[name], linewidth=style.line_width_pt,
                     label=names[name])
        dx, dy = ellipse_outline(*view.covariances[name], scale=scale)
        x_pose, y_pose = view.poses[name]
        ax_path.plot(((x_pose[:, None] + dx) * MM_PER_M).T, ((y_pose[:, None] + dy) * MM_PER_M).T,
                     color=colours[name], linewidth=style.line_width_pt)
    ax_path.set(xlabel="x [mm]", ylabel="y [mm]", title=f"path, ellipses magnified x{scale:g}")
    for name, sigma in mean_pose_sigma.items():
        dx, dy = ellipse_outline(sigma[0, 0], sigma[0, 1], sigma[1, 1])
        ax_mean.plot(dx * UM_PER_M, dy * UM_PER_M, color=colours.get(name, "tab:gray"),
                     linewidth=style.mean_line_width_pt, label=display_name(name, labels))
    ax_mean.set(xlabel="Δx [µm]", ylabel="Δy [µm]", title="mean pose", aspect="equal")
    if not mean_pose_sigma:
        ax_mean.text(0.5, 0.5, "no resolution analysis\nat the mean pose", ha="center", va="center",
                     transform=ax_mean.transAxes, color="0.4")
    if style.legend is LegendPlace.TOP:
        _legend(ax_path, style)  # the figure's legend: the same series in both panels
    elif mean_pose_sigma:
        _legend(ax_mean, style)
    return figure, scale


def truth_errors(
    before: Mapping[str, Envelope],
    after: Mapping[str, Envelope],
    style: FigureStyle = REPORT_STYLE,
    labels: Labels | None = None,
) -> Figure:
    """y error against the simulator's truth, before and after bias removal.

    Parameters
    ----------
    before, after : mapping of str to Envelope
        Envelope of the y error (estimate minus truth) of every system and
        the MLE before and after bias removal [m].
    style : FigureStyle
        Size, type and legend placement.
    labels : mapping of str to str, optional
        Display label of each series name.
    """
    names = {name: display_name(name, labels) for name in before}
    figure, axes = figure_for(style, truth_layout(list(names.values())))
    colours = series_colours(list(before))
    panels = zip(axes[:, 0], (before, after), ("before bias removal", "after bias removal"))
    for row, (ax, estimates, title) in enumerate(panels):
        for name, shown in estimates.items():
            ax.plot(shown.t, shown.values * UM_PER_M, color=colours[name], linewidth=style.line_width_pt,
                    label=names[name])
        ax.axhline(0.0, color="0.4", linewidth=0.6)
        ax.set(ylabel="y − y_true [µm]", title=title)
        ax.margins(x=0)
        _legend(ax, style, first=row == 0)
    axes[-1, 0].set_xlabel("t [s]")
    return figure
