"""HTML report of ``plpipe design``: Fig. 4, Table I and Table II analogues, weave analysis.

One self-contained page: inline CSS and inline SVG figures (matplotlib Agg
canvases, no pyplot state), no script and no external reference; every
text is escaped by Jinja2.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

import jinja2
import matplotlib
import numpy as np
from markupsafe import Markup
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import plpipe
from plpipe.core.design import (
    EQUALITY_TOLERANCE,
    INEQUALITY_TOLERANCE_M,
    DesignPoint,
    DesignProblem,
    DesignResult,
    DesignScope,
    WeaveResolution,
)
from plpipe.core.kinematics import joint_positions
from plpipe.core.resolution import ResolutionAnalysis
from plpipe.report.ellipses import display_scale, ellipse_outline, largest_semi_axis
from plpipe.report.figure_files import inline_svg
from plpipe.report.numbers import MM_PER_M, format_fixed, format_scientific
from plpipe.report.style import MLE, display_name, series_colours

TEMPLATE = "design.html"
FIGURE_WIDTH_IN = 10.0  # [in]
ELLIPSE_SHARE = 0.3  # magnified largest semi-axis as a share of the drawing's span [1]
REFERENCE_COLOUR = "goldenrod"  # reference ellipse (yellow in Fig. 4)
TABLE_I_STYLE = "--"  # line style of the comparison design in the weave figure
FLOOR_COLOUR = "0.5"
LENGTH_DECIMALS = 1  # [mm] as Table I prints
ANGLE_DECIMALS = 3  # [rad] as Table I prints
RESOLUTION_DECIMALS = 2  # Table II mantissas: three significant digits
RATIO_DECIMALS = 3  # Eq. 27-28
OBJECTIVE_DECIMALS = 2
POINT_NAMES = {"initial": "Initial (Eq. 21-23)", "optimum": "Optimised", "comparison": "Table I (paper)"}


@dataclass(frozen=True)
class DesignReport:
    """Everything the design report shows.

    Attributes
    ----------
    problem : DesignProblem
    result : DesignResult
    analyses : mapping of str to ResolutionAnalysis
        Section III-C at the weaving centre of ``"initial"``, ``"optimum"``
        and (with a comparison design) ``"comparison"``.
    weaves : mapping of str to WeaveResolution
        Resolution across the weave of ``"optimum"`` (and ``"comparison"``).
    document : dict
        The JSON document of ``plpipe design --json``.
    """

    problem: DesignProblem
    result: DesignResult
    analyses: Mapping[str, ResolutionAnalysis]
    weaves: Mapping[str, WeaveResolution]
    document: Mapping[str, Any]

    def point(self, name: str) -> DesignPoint:
        """The design point ``initial``, ``optimum`` or ``comparison``."""
        return getattr(self.result, name)

    @property
    def points(self) -> list[str]:
        """Names of the design points shown, in table order."""
        return [name for name in ("initial", "optimum", "comparison") if name in self.analyses]


def _new_figure(height_in: float, columns: int = 1, rows: int = 1) -> tuple[Figure, np.ndarray]:
    """A figure on its own Agg canvas with a 2-D array of axes."""
    figure = Figure(figsize=(FIGURE_WIDTH_IN, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure, figure.subplots(rows, columns, squeeze=False)


def svg_element(figure: Figure, name: str) -> Markup:
    """The figure as an inline ``<svg>`` element, its ids prefixed with ``name``."""
    buffer = io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "plpipe"}):  # salt: stable ids
        figure.savefig(buffer, format="svg", metadata={"Date": None})
    return Markup(inline_svg(buffer.getvalue().decode("utf-8"), name))


def _normalised(analysis: ResolutionAnalysis, resolution_rad: float) -> dict[str, tuple[float, float, float]]:
    """Manipulator and fused covariance divided by ``r_0^2`` (the scale of Eq. 14) [m^2/rad^2]."""
    scale = resolution_rad * resolution_rad
    manipulator, mle = analysis.systems[0].covariance, analysis.mle
    return {
        "manipulator": (manipulator.sxx / scale, manipulator.sxy / scale, manipulator.syy / scale),
        MLE: (mle.sxx / scale, mle.sxy / scale, mle.syy / scale),
    }


def _draw_chain(ax: Axes, points: np.ndarray, colour: str, label: str) -> None:
    """A link system as a polyline with joint markers and a square base."""
    ax.plot(points[:, 0], points[:, 1], "-o", color=colour, markersize=3, linewidth=1.5, label=label)
    ax.plot(points[0, 0], points[0, 1], "s", color=colour, markersize=6)


def _design_panel(ax: Axes, report: DesignReport, name: str, scale: float) -> None:
    """One panel of Fig. 4: manipulator, PLs and the three ellipses at the end-effector."""
    problem, point = report.problem, report.point(name)
    manipulator = problem.manipulator
    colours = series_colours(["manipulator", *(pl.name for pl in point.pls), MLE])
    theta0 = report.analyses[name].systems[0].theta_rad
    _draw_chain(ax, joint_positions(np.array([theta0]), manipulator.links_m, manipulator.base_m, manipulator.base_angle_rad)[0], colours["manipulator"], "Manipulator")
    for pl in point.pls:
        _draw_chain(ax, joint_positions(np.array([pl.theta_rad]), pl.links_m, pl.base_m)[0], colours[pl.name], display_name(pl.name))
    sigma_r = np.asarray(problem.reference_covariance) / point.alpha**2  # the reference ellipse alpha^-2 Sigma_r
    ellipses = {"reference": (sigma_r[0, 0], sigma_r[0, 1], sigma_r[1, 1]), **_normalised(report.analyses[name], manipulator.resolution_rad)}
    styles = {"reference": (REFERENCE_COLOUR, "Reference"), "manipulator": (colours["manipulator"], "Manipulator ellipse"), MLE: (colours[MLE], "Fused (MLE)")}
    for key, covariance in ellipses.items():
        dx, dy = ellipse_outline(*covariance, scale=scale)
        colour, label = styles[key]
        ax.plot(problem.pose.x_m + dx, problem.pose.y_m + dy, color=colour, linewidth=1.2, linestyle="--" if key == "manipulator" else "-", label=label)
    ax.set_title(f"{POINT_NAMES[name]}: I = {point.objective:.1f}, alpha = {point.alpha:.3f}", fontsize="medium")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.3)


def ellipse_scale(report: DesignReport) -> float:
    """Common display magnification of the Fig. 4 ellipses (1, 2 or 5 times a power of ten)."""
    covariances = [c for name in ("initial", "optimum") for c in _normalised(report.analyses[name], report.problem.manipulator.resolution_rad).values()]
    semi = largest_semi_axis(*np.array(covariances).T)
    return display_scale(semi, sum(report.problem.manipulator.links_m), ELLIPSE_SHARE)


def design_figure(report: DesignReport) -> Figure:
    """Fig. 4 analogue: (a) initial and (b) optimised PLs with the manipulator and the ellipses."""
    figure, axes = _new_figure(5.0, columns=2)
    scale = ellipse_scale(report)
    for ax, name in zip(axes[0], ("initial", "optimum")):
        _design_panel(ax, report, name, scale)
    axes[0, 1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize="small")
    return figure


def weave_figure(report: DesignReport) -> Figure:
    """Resolution and PL singular values across the weave, optimised (solid) and Table I (dashed)."""
    figure, axes = _new_figure(3.8, columns=3)
    names = [pl.name for pl in report.result.optimum.pls]
    colours = series_colours(["manipulator", *names, MLE])
    for key, weave in report.weaves.items():
        style = TABLE_I_STYLE if key == "comparison" else "-"
        suffix = " (Table I)" if key == "comparison" else ""
        x_mm = weave.x_m * MM_PER_M
        for column, axis in enumerate("xy"):
            ax = axes[0, column]
            if key == "optimum":
                ax.plot(x_mm, weave.manipulator[:, column] * MM_PER_M, color=colours["manipulator"], label="Manipulator")
            ax.plot(x_mm, weave.mle[:, column] * MM_PER_M, style, color=colours[MLE], label=f"MLE{suffix}")
            ax.set_title(f"{axis} resolution", fontsize="medium")
            ax.set_ylabel(f"{axis} resolution [mm]")
        for pl, values in zip(names, weave.singular_values_m):
            axes[0, 2].plot(x_mm, values, style, color=colours[pl], label=f"{display_name(pl)}{suffix}")
    axes[0, 2].axhline(report.problem.singular_value_floor_m, color=FLOOR_COLOUR, linestyle=":", label="floor")
    axes[0, 2].set_title("sigma_min of each PL's J", fontsize="medium")
    axes[0, 2].set_ylabel("sigma_min [m/rad]")
    for ax in axes[0]:
        ax.set_xlabel("weave x [mm]")
        ax.grid(True, linewidth=0.3)
        ax.legend(frameon=False, fontsize="x-small")
    return figure


def _mm(value: float) -> str:
    return format_fixed(value * MM_PER_M, LENGTH_DECIMALS)


def table_i_rows(report: DesignReport) -> tuple[list[str], list[list[str]]]:
    """Table I analogue: header and rows of l_1.., x_0, y_0 [mm] and phi [rad] per chain."""
    manipulator = report.problem.manipulator
    columns = [("Manipulator", manipulator.links_m, manipulator.base_m, report.problem.pose.phi_rad)]
    columns += [(display_name(pl.name), pl.links_m, pl.base_m, pl.phi_rad) for pl in report.result.optimum.pls]
    if report.result.comparison is not None:
        columns += [(f"{display_name(pl.name)} (Table I)", pl.links_m, pl.base_m, pl.phi_rad) for pl in report.result.comparison.pls]
    rows = [[f"l{j + 1} [mm]"] + [_mm(links[j]) for _, links, _, _ in columns] for j in range(len(manipulator.links_m))]
    rows.append(["x0 [mm]"] + [_mm(base[0]) for _, _, base, _ in columns])
    rows.append(["y0 [mm]"] + [_mm(base[1]) for _, _, base, _ in columns])
    rows.append(["phi [rad]"] + [format_fixed(phi, ANGLE_DECIMALS) for *_, phi in columns])
    return ["eta"] + [title for title, *_ in columns], rows


def _resolution_mm(value: float) -> str:
    return format_scientific(value * MM_PER_M, RESOLUTION_DECIMALS)


def table_ii_rows(report: DesignReport) -> tuple[list[str], list[list[str]]]:
    """Table II analogue at the centre, plus the worst fused resolution across the weave."""
    header = ["Resolution", "Manipulator [mm]"]
    optimum = report.analyses["optimum"]
    cells = {axis: [_resolution_mm(getattr(optimum.systems[0].covariance, f"resolution_{axis}_m"))] for axis in "xy"}
    for key in [k for k in ("optimum", "comparison") if k in report.analyses]:
        analysis, weave = report.analyses[key], report.weaves[key]
        title = "designed" if key == "optimum" else "Table I"
        header += [f"Fusion, {title} [mm]", f"Ratio, {title}", f"Worst over weave, {title} [mm]", f"Worst ratio over weave, {title}"]
        for column, axis in enumerate("xy"):
            ratio = getattr(analysis, f"ratio_{axis}")
            worst = weave.mle[:, column] / weave.manipulator[:, column]
            cells[axis] += [
                _resolution_mm(getattr(analysis.mle, f"resolution_{axis}_m")),
                format_fixed(ratio, RATIO_DECIMALS),
                _resolution_mm(weave.mle[:, column].max()),
                format_fixed(worst.max(), RATIO_DECIMALS),
            ]
    return header, [[f"{axis} direction", *cells[axis]] for axis in "xy"]


def objective_rows(report: DesignReport) -> tuple[list[str], list[list[str]]]:
    """Terms of Eq. 13 and the constraint residuals of every design point."""
    names = [display_name(pl.name) for pl in report.result.optimum.pls]
    header = ["Design", "alpha", "I1", "I2"] + [f"I{3 + i} ({n})" for i, n in enumerate(names)] + ["I", "ee error [m]", "length-sum error [m]"]
    header += [f"sigma_min {n} [m/rad]" for n in names]
    rows = []
    for key in report.points:
        point = report.point(key)
        terms = [point.terms.resolution, point.terms.scale, *point.terms.shape, point.objective]
        rows.append(
            [POINT_NAMES[key], format_fixed(point.alpha, 4)]
            + [format_fixed(v, OBJECTIVE_DECIMALS) for v in terms]
            + [format_scientific(point.ee_error_m, 1), format_scientific(point.length_sum_error_m, 1)]
            + [format_fixed(v, 4) for v in point.singular_values_m]
        )
    return header, rows


class CheckStatus(Enum):
    """Outcome of one property of the design."""

    PASS = "pass"
    FAIL = "fail"
    WARN = "warn"  # a property the optimisation was not asked to enforce


def _status(passed: bool, enforced: bool = True) -> CheckStatus:
    if passed:
        return CheckStatus.PASS
    return CheckStatus.FAIL if enforced else CheckStatus.WARN


def checks(report: DesignReport) -> list[dict[str, Any]]:
    """The properties the design must have: text and status of each."""
    optimum, ratio = report.result.optimum, report.document["ratio"]
    floor = report.problem.singular_value_floor_m
    weave_floor = float(report.weaves["optimum"].singular_values_m.min())
    over_weave = report.problem.weave.scope is DesignScope.WEAVE
    residual = max(optimum.ee_error_m, optimum.length_sum_error_m)
    items = [
        (f"Constraints met: end-effector error {optimum.ee_error_m:.1e} m, length-sum error {optimum.length_sum_error_m:.1e} m "
         f"(tolerance {EQUALITY_TOLERANCE:g})", _status(residual <= EQUALITY_TOLERANCE)),
        (f"Fused resolution better than the manipulator alone at the centre: R_x = {ratio['x']:.3f}, R_y = {ratio['y']:.3f}",
         _status(ratio["x"] < 1.0 and ratio["y"] < 1.0)),
        (f"Smallest singular value of the PLs across the weave: {weave_floor:.4f} m/rad, floor {floor} m/rad"
         + ("" if over_weave else " (enforced at the centre only; set weave.optimise = true to enforce it across the weave)"),
         _status(weave_floor >= floor - INEQUALITY_TOLERANCE_M, over_weave)),
    ]
    if report.result.comparison is not None:
        comparison = report.result.comparison.objective
        items.append((f"No worse than Table I under the same function and bounds: I = {optimum.objective:.2f} vs {comparison:.2f}",
                      _status(optimum.objective <= comparison)))
    return [{"text": text, "status": status.value, "label": status.name} for text, status in items]


def settings_rows(report: DesignReport) -> list[tuple[str, str]]:
    """The problem's settings as (name, value) text."""
    problem = report.problem
    rows = [
        ("Design pose (x, y, phi)", f"{problem.pose.x_m} m, {problem.pose.y_m} m, {problem.pose.phi_rad} rad"),
        ("Weave amplitude (Eq. 29)", f"{problem.weave.amplitude_m} m along x"),
        ("Scope of the optimisation", problem.weave.scope.value),
        ("Weights w0, w1, w2 (Eq. 20)", ", ".join(str(w) for w in problem.weights.joints)),
        ("w_alpha, alpha_ini (Eq. 20-21)", f"{problem.weights.alpha}, {problem.alpha_initial}"),
        ("Sigma_r (Eq. 24)", str([list(row) for row in problem.reference_covariance])),
        ("n (Eq. 24)", str(problem.manipulator.weight)),
        ("Encoder resolution, manipulator", f"{np.rad2deg(problem.manipulator.resolution_rad):.3g} deg"),
        ("Bounds: alpha", f"[{problem.alpha_range[0]}, {problem.alpha_range[1]}]"),
        ("Bounds: sigma_min floor", f"{problem.singular_value_floor_m} m/rad"),
        ("Bounds: joint margin", f"{problem.joint_margin_rad} rad"),
    ]
    for spec in problem.pls:
        rows.append((
            f"{display_name(spec.name)}: L, links, base region",
            f"L = {spec.length_sum_m} m, links in [{spec.link_range_m[0]}, {spec.link_range_m[1]}] m, "
            f"x0 in [{spec.base_x_range_m[0]:.4g}, {spec.base_x_range_m[1]:.4g}] m, y0 in [{spec.base_y_range_m[0]:.4g}, {spec.base_y_range_m[1]:.4g}] m, "
            f"encoders {np.rad2deg(spec.resolution_rad):.3g} deg",
        ))
    return rows


def environment() -> jinja2.Environment:
    """Jinja2 environment of the templates, autoescaping everything."""
    return jinja2.Environment(
        loader=jinja2.PackageLoader("plpipe.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def render_design_report(report: DesignReport) -> str:
    """The HTML page of the design report.

    Parameters
    ----------
    report : DesignReport

    Returns
    -------
    str
        A self-contained HTML document.
    """
    table_i, table_ii, objectives = table_i_rows(report), table_ii_rows(report), objective_rows(report)
    figures = [
        {"id": "fig4_design", "title": "Fig. 4 analogue: initial and optimised PLs",
         "caption": f"Manipulator (black), PLs and, at the end-effector, the reference ellipse alpha^-2 Sigma_r, the manipulator's ellipse and the fused one, "
                    f"all divided by r^2 (the scale of Eq. 14) and drawn x{ellipse_scale(report):g} [m/rad].",
         "svg": svg_element(design_figure(report), "fig4_design")},
        {"id": "weave_resolution", "title": "Resolution across the weaving range (Eq. 29)",
         "caption": "Projections of the manipulator's and the fused resolution ellipses on x and y, and the smallest singular value of every PL's Jacobian, "
                    "at poses across the weave; dashed: the paper's Table I design.",
         "svg": svg_element(weave_figure(report), "weave_resolution")},
    ]
    return environment().get_template(TEMPLATE).render(
        version=plpipe.__version__,
        start=report.result.start,
        iterations=report.result.iterations,
        message=report.result.message,
        checks=checks(report),
        figures=figures,
        table_i={"header": table_i[0], "rows": table_i[1]},
        table_ii={"header": table_ii[0], "rows": table_ii[1]},
        objectives={"header": objectives[0], "rows": objectives[1]},
        settings=settings_rows(report),
    )
