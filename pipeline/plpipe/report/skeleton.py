"""Figure skeletons built before the report's data arrive: the figure, its axes and their first ticks.

Creating a report figure's axes and ticks costs about a quarter of drawing
it, and depends on nothing the stages compute: a figure's :class:`Layout`
(panel height, legend labels, grid of panels) follows from the experiment's
config. The drawing child of a run (:mod:`plpipe.report.drawer`) is told the
layouts it will draw when it is forked (:func:`forecast`) and, once it has
imported the drawing code, builds them meanwhile (:func:`prebuild`); the
figure functions then take a skeleton for their exact layout
(:func:`figure_for`), or build one afresh when there is none (another
process, a journal style, a layout the forecast did not foresee).

A skeleton is what :func:`plpipe.report.figures.new_figure` returns, plus
:data:`TICKS_PER_AXIS` major ticks created on every axis; matplotlib draws
only as many ticks as it has locations, copying the properties of an
axis's first tick to each new one, so the files are the same bits either way
(a test compares them).

This module imports no matplotlib: the parent forecasts, the child builds.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from plpipe.report.figure_style import FigureStyle
from plpipe.report.style import MLE, display_name

if TYPE_CHECKING:
    import numpy as np
    from matplotlib.figure import Figure

Y_PANEL, STACKED_PANEL, PATH_PANEL, TRUTH_PANEL = 1.0, 0.4, 1.12, 0.6  # panel heights as shares of the style's [1]
LASER_LABEL = "laser range Yr"
PATH_WIDTH_RATIOS = (2.2, 1.0)  # [1] the path panel beside the panel of the ellipses at the mean pose
TICKS_PER_AXIS = 10  # [1] major ticks created ahead on every axis (a report axis draws 4-9)


@dataclass(frozen=True)
class Layout:
    """What a figure's skeleton is made of: the arguments of ``new_figure`` besides the style.

    Attributes
    ----------
    panel_share : float
        Height of each panel as a share of the style's panel height [1].
    legend : tuple of str
        Labels the legend will hold (room is made for them).
    columns, rows : int
        Grid of panels.
    options : tuple of (str, object)
        Keyword arguments of ``Figure.subplots`` (``sharex``, ``width_ratios``).
    """

    panel_share: float
    legend: tuple[str, ...] = ()
    columns: int = 1
    rows: int = 1
    options: tuple[tuple[str, Any], ...] = ()


def y_layout(names: Sequence[str]) -> Layout:
    """Fig. 9 / Fig. 10: the laser band and every estimate, by display label."""
    return Layout(Y_PANEL, (LASER_LABEL, *names))


def joint_labels(columns: Sequence[str]) -> list[str]:
    """``Δθ1``, ``Δθ2``, ...: the legend labels of one system's bias columns, by joint number."""
    return [f"Δθ{j}" for j in range(1, len(columns) + 1)]


def bias_layout(joints: Sequence[str], rows: int) -> Layout:
    """Bias convergence: one panel per system, the legend of the one with most joints."""
    return Layout(STACKED_PANEL, tuple(joints), rows=rows, options=(("sharex", True),))


def rls_layout(panels: int) -> Layout:
    """RLS diagnostics: one panel per trace, and one of the eigenvalues."""
    return Layout(STACKED_PANEL, rows=panels)


def path_layout(names: Sequence[str]) -> Layout:
    """Path and resolution ellipses: two panels side by side."""
    return Layout(PATH_PANEL, tuple(names), columns=2, options=(("width_ratios", PATH_WIDTH_RATIOS),))


def truth_layout(names: Sequence[str]) -> Layout:
    """Errors against the truth: before and after bias removal, stacked."""
    return Layout(TRUTH_PANEL, tuple(names), rows=2, options=(("sharex", True),))


def forecast(systems: Sequence[str], labels: Mapping[str, str], bias_groups: Mapping[str, Sequence[str]],
             truth: bool) -> list[Layout]:
    """The layouts of the report's figures that the config decides, in page order (the RLS figure's is left out).

    Parameters
    ----------
    systems : sequence of str
        The measuring systems, in config order.
    labels : mapping of str to str
        Display label of a system.
    bias_groups : mapping of str to sequence of str
        Every system's bias columns (:func:`plpipe.report.inputs.bias_columns_by_system`).
    truth : bool
        Whether the experiment has a truth (its errors are drawn).
    """
    names = [display_name(name, labels) for name in (*systems, MLE)]
    layouts = [y_layout(names), y_layout(names)]
    if bias_groups:
        layouts.append(bias_layout(joint_labels(max(bias_groups.values(), key=len)), len(bias_groups)))
    layouts.append(path_layout(names))
    return layouts + ([truth_layout(names)] if truth else [])


Skeleton = tuple["Figure", "np.ndarray"]  # a figure and its 2-D array of axes
_built: dict[tuple[FigureStyle, Layout], list[Skeleton]] = {}  # skeletons waiting for their figure, in this process


def _build(style: FigureStyle, layout: Layout) -> Skeleton:
    from plpipe.report.figures import new_figure

    return new_figure(style, layout.panel_share, layout.legend, layout.columns, layout.rows, **dict(layout.options))


def prebuild(style: FigureStyle, layouts: Sequence[Layout], stopped: Callable[[], bool]) -> int:
    """Build a skeleton for each layout, with its ticks, until ``stopped()``; how many were built.

    ``stopped`` is asked before each skeleton and each axis' ticks, so a
    job that arrives meanwhile waits for one of them at most.
    """
    built = 0
    for layout in layouts:
        if stopped():
            break
        figure, axes = _build(style, layout)
        for ax in axes.flat:
            if stopped():
                break
            ax.xaxis.get_major_ticks(TICKS_PER_AXIS)
            ax.yaxis.get_major_ticks(TICKS_PER_AXIS)
        _built.setdefault((style, layout), []).append((figure, axes))
        built += 1
    return built


def figure_for(style: FigureStyle, layout: Layout) -> Skeleton:
    """A skeleton built ahead for exactly this style and layout, or a new one."""
    waiting = _built.get((style, layout))
    return waiting.pop(0) if waiting else _build(style, layout)

