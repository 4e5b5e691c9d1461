"""Report figures as matplotlib Figures (Agg canvas, no pyplot state).

Every long series goes through the min/max envelope first, so a figure costs
about the same for a 10-second and for a 10-hour log. Positions are plotted
in [mm] (errors in [um]), joint-angle biases in [mrad].
"""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from plpipe.report.decimate import band_envelope, envelope_indices, minmax_envelope, time_buckets
from plpipe.report.ellipses import display_scale, ellipse_outline, largest_semi_axis
from plpipe.report.numbers import MM_PER_M
from plpipe.report.style import LASER_COLOUR, display_name, series_colours
from plpipe.report.ticks import plain_log_labels
from plpipe.report.truth import UM_PER_M

DISPLAY_BUCKETS = 1000  # time buckets per plotted series (about the plot width in pixels)
FIGURE_WIDTH_IN = 10.0  # [in]
MRAD_PER_RAD = 1e3  # [mrad/rad]
ELLIPSES_PER_PATH = 5  # resolution ellipses drawn along each path
ELLIPSE_SHARE = 0.1  # magnified semi-axis as a share of the tighter path span [1]
LINE_WIDTH = 0.8  # [pt]
MEAN_LINE_WIDTH = 1.2  # [pt]

XY = tuple[np.ndarray, np.ndarray]
Covariance = tuple[np.ndarray, np.ndarray, np.ndarray]  # sxx, sxy, syy [m^2]


# Fixed margins [in]: constrained layout measured every label and cost ~40 % of a report's time.
MARGIN_LEFT_IN = 0.85  # y tick labels and axis label
MARGIN_RIGHT_IN = 1.55  # the legends sit outside the axes, on the right
MARGIN_BOTTOM_IN = 0.55  # x tick labels and axis label
MARGIN_TOP_IN = 0.35  # a panel title
GAP_ROWS_IN = 0.6  # between stacked panels: the lower one's title, the upper one's tick labels
GAP_COLUMNS_IN = 0.95  # between side-by-side panels: the right one's y labels


# Titles sit at the top of their axes (no tick labels up there): matplotlib's automatic title placement
# would lay out every tick label of the axes once more at every save to check for a clash.
AXES_STYLE = {"axes.titley": 1.0}


def new_figure(height_in: float, columns: int = 1, rows: int = 1, **subplot_options) -> tuple[Figure, np.ndarray]:
    """A figure with its own Agg canvas and a grid of axes (always a 2-D array), fixed margins."""
    figure = Figure(figsize=(FIGURE_WIDTH_IN, height_in))
    FigureCanvasAgg(figure)
    with matplotlib.rc_context(AXES_STYLE):
        axes = figure.subplots(rows, columns, squeeze=False, **subplot_options)
    panel_w = (FIGURE_WIDTH_IN - MARGIN_LEFT_IN - MARGIN_RIGHT_IN - (columns - 1) * GAP_COLUMNS_IN) / columns
    panel_h = (height_in - MARGIN_BOTTOM_IN - MARGIN_TOP_IN - (rows - 1) * GAP_ROWS_IN) / rows
    figure.subplots_adjust(
        left=MARGIN_LEFT_IN / FIGURE_WIDTH_IN,
        right=1.0 - MARGIN_RIGHT_IN / FIGURE_WIDTH_IN,
        bottom=MARGIN_BOTTOM_IN / height_in,
        top=1.0 - MARGIN_TOP_IN / height_in,
        wspace=GAP_COLUMNS_IN / panel_w,  # matplotlib counts gaps in mean panel sizes
        hspace=GAP_ROWS_IN / panel_h,
    )
    return figure, axes


def _legend_outside(ax: Axes) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize="small")


def _shade_outside_window(ax: Axes, t: np.ndarray, window: tuple[float, float]) -> None:
    """Grey the parts of the time axis the check window leaves out."""
    t0, t1 = window
    if t.size and t[0] < t0:
        ax.axvspan(t[0], t0, color="0.85", linewidth=0, zorder=0)
    if t.size and t[-1] > t1:
        ax.axvspan(t1, t[-1], color="0.85", linewidth=0, zorder=0)


def y_over_time(
    t: np.ndarray,
    y: Mapping[str, np.ndarray],
    laser: tuple[np.ndarray, np.ndarray, np.ndarray],
    means: Mapping[str, float],
    true_range: tuple[float, float],
    window: tuple[float, float],
    title: str,
) -> Figure:
    """Fig. 9 / Fig. 10 analogue: y of every estimate, the laser range as a band, dashed means.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    y : mapping of str to ndarray, shape (n,)
        y of every system and the MLE, in plotting order [m].
    laser : (t, yr_lo, yr_hi), ndarrays of shape (n_laser,)
        Laser range of existence of the true y (Eq. 31) [s, m, m]; NaN where absent.
    means : mapping of str to float
        Mean y of every estimate over the check window [m].
    true_range : (float, float)
        ``[mean(yr_lo), mean(yr_hi)]`` over the window [m].
    window : (float, float)
        Check window [s]; the time outside it is greyed.
    title : str
        Axes title.
    """
    figure, axes = new_figure(4.2)
    ax = axes[0, 0]
    colours = series_colours(list(y))
    axis = time_buckets(t, DISPLAY_BUCKETS)
    laser_t, laser_lo, laser_hi = laser
    t_band, lower, upper = band_envelope(time_buckets(laser_t, DISPLAY_BUCKETS), laser_lo, laser_hi)
    ax.fill_between(t_band, lower * MM_PER_M, upper * MM_PER_M, color=LASER_COLOUR, alpha=0.3, linewidth=0,
                    label="laser range Yr")
    for bound in true_range:
        ax.axhline(bound * MM_PER_M, color=LASER_COLOUR, linestyle="--", linewidth=MEAN_LINE_WIDTH)
    for name, values in y.items():
        t_shown, y_shown = minmax_envelope(axis, values)
        ax.plot(t_shown, y_shown * MM_PER_M, color=colours[name], linewidth=LINE_WIDTH, label=display_name(name))
        ax.axhline(means[name] * MM_PER_M, color=colours[name], linestyle="--", linewidth=MEAN_LINE_WIDTH)
    _shade_outside_window(ax, t, window)
    ax.set(xlabel="t [s]", ylabel="y [mm]", title=title)
    ax.margins(x=0)
    _legend_outside(ax)
    return figure


def bias_convergence(t: np.ndarray, biases: Mapping[str, Mapping[str, np.ndarray]]) -> Figure:
    """Joint-angle bias estimates over time (RLS, Eq. 34-35), one panel per system.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    biases : mapping of system to mapping of joint label to ndarray, shape (n,)
        Bias estimate of every joint [rad].
    """
    figure, axes = new_figure(1.0 + 1.9 * len(biases), rows=len(biases), sharex=True)
    axis = time_buckets(t, DISPLAY_BUCKETS)
    for ax, (system, joints) in zip(axes[:, 0], biases.items()):
        for label, values in joints.items():
            t_shown, b_shown = minmax_envelope(axis, values)
            ax.plot(t_shown, b_shown * MRAD_PER_RAD, linewidth=LINE_WIDTH, label=label)
        ax.set(ylabel="bias [mrad]", title=display_name(system))
        ax.margins(x=0)
        _legend_outside(ax)
    axes[-1, 0].set_xlabel("t [s]")
    return figure


def rls_diagnostics(t: np.ndarray, traces: Mapping[str, np.ndarray], eigenvalues: np.ndarray | None) -> Figure:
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
    """
    panels = len(traces) + (eigenvalues is not None)
    figure, axes = new_figure(1.0 + 1.9 * panels, rows=panels)
    axis = time_buckets(t, DISPLAY_BUCKETS)
    for ax, (name, values) in zip(axes[:, 0], traces.items()):
        t_shown, v_shown = minmax_envelope(axis, values)
        ax.plot(t_shown, v_shown, color="0.2", linewidth=LINE_WIDTH)
        ax.set(xlabel="t [s]", ylabel=name.removeprefix("trace_").replace("_", " "))
        ax.margins(x=0)
    if eigenvalues is not None:
        ax = axes[-1, 0]
        index = np.arange(1, eigenvalues.size + 1)
        positive = eigenvalues > 0
        ax.semilogy(index[positive], eigenvalues[positive], marker="o", color="tab:purple", linewidth=LINE_WIDTH)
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
    t: np.ndarray,
    paths: Mapping[str, XY],
    covariances: Mapping[str, Covariance],
    mean_pose_sigma: Mapping[str, np.ndarray],
) -> tuple[Figure, float]:
    """x-y path of every estimate with magnified resolution ellipses, and the ellipses at the mean pose.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    paths : mapping of str to (x, y), ndarrays of shape (n,)
        Path of every system and the MLE [m].
    covariances : mapping of str to (sxx, sxy, syy), ndarrays of shape (n,)
        Resolution covariance along each path (Eq. 5, 12) [m^2].
    mean_pose_sigma : mapping of str to ndarray, shape (2, 2)
        Sigma of every estimate at the mean pose [m^2], drawn true size in
        [um]; may be empty (no analysis at the mean pose).

    Returns
    -------
    figure : Figure
    scale : float
        Magnification of the ellipses on the path: 1, 2 or 5 times a power of
        ten, the largest that keeps the biggest semi-axis within 10 % of the
        tighter plot extent, at least 1.
    """
    figure, axes = new_figure(4.6, columns=2, width_ratios=(2.2, 1.0))
    ax_path, ax_mean = axes[0]
    colours = series_colours(list(paths))
    samples = np.unique(np.linspace(0, t.size - 1, ELLIPSES_PER_PATH).astype(int))
    semi_axis = max(largest_semi_axis(*(c[samples] for c in covariances[name])) for name in paths)
    span = _plot_span(paths)
    scale = max(display_scale(semi_axis, span, ELLIPSE_SHARE), 1.0) if span > 0 else 1.0  # never shrink
    axis = time_buckets(t, DISPLAY_BUCKETS)
    for name, (x, y) in paths.items():
        shown = np.union1d(envelope_indices(axis, x), envelope_indices(axis, y))
        ax_path.plot(x[shown] * MM_PER_M, y[shown] * MM_PER_M, color=colours[name], linewidth=LINE_WIDTH,
                     label=display_name(name))
        dx, dy = ellipse_outline(*(c[samples] for c in covariances[name]), scale=scale)
        ax_path.plot(((x[samples, None] + dx) * MM_PER_M).T, ((y[samples, None] + dy) * MM_PER_M).T,
                     color=colours[name], linewidth=LINE_WIDTH)
    ax_path.set(xlabel="x [mm]", ylabel="y [mm]", title=f"path, ellipses magnified x{scale:g}")
    for name, sigma in mean_pose_sigma.items():
        dx, dy = ellipse_outline(sigma[0, 0], sigma[0, 1], sigma[1, 1])
        ax_mean.plot(dx * UM_PER_M, dy * UM_PER_M, color=colours.get(name, "tab:gray"), label=display_name(name))
    ax_mean.set(xlabel="Δx [µm]", ylabel="Δy [µm]", title="at the mean pose, true size", aspect="equal")
    if mean_pose_sigma:
        _legend_outside(ax_mean)
    else:
        ax_mean.text(0.5, 0.5, "no resolution analysis\nat the mean pose", ha="center", va="center",
                     transform=ax_mean.transAxes, color="0.4")
    return figure, scale


def truth_errors(
    t: np.ndarray, before: Mapping[str, np.ndarray], after: Mapping[str, np.ndarray], true_y: np.ndarray
) -> Figure:
    """y error against the simulator's truth, before and after bias removal.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    before, after : mapping of str to ndarray, shape (n,)
        y of every system and the MLE before and after bias removal [m].
    true_y : ndarray, shape (n,)
        True y at the same samples [m].
    """
    figure, axes = new_figure(5.4, rows=2, sharex=True)
    colours = series_colours(list(before))
    axis = time_buckets(t, DISPLAY_BUCKETS)
    for ax, estimates, title in zip(axes[:, 0], (before, after), ("before bias removal", "after bias removal")):
        for name, values in estimates.items():
            t_shown, e_shown = minmax_envelope(axis, values - true_y)  # one error series in memory at a time
            ax.plot(t_shown, e_shown * UM_PER_M, color=colours[name], linewidth=LINE_WIDTH, label=display_name(name))
        ax.axhline(0.0, color="0.4", linewidth=0.6)
        ax.set(ylabel="y − y_true [µm]", title=title)
        ax.margins(x=0)
        _legend_outside(ax)
    axes[-1, 0].set_xlabel("t [s]")
    return figure
