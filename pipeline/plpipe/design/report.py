"""HTML report of ``plpipe design``: Fig. 4, Table I and Table II analogues, weave analysis.

One self-contained page: inline CSS and inline SVG figures (matplotlib Agg
canvases, no pyplot state), no script and no external reference; every
text is escaped by Jinja2.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

import matplotlib
import numpy as np
import plpipe
from markupsafe import Markup
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from plpipe.core.kinematics import joint_positions, joint_resolutions
from plpipe.core.resolution import ResolutionAnalysis
from plpipe.design import (
    EQUALITY_TOLERANCE,
    INEQUALITY_TOLERANCE_M,
    DesignPoint,
    DesignProblem,
    DesignResult,
    DesignScope,
    WeaveResolution,
)
from plpipe.design.setup import reference_resolution
from plpipe.report.ellipses import display_scale, ellipse_outline, largest_semi_axis
from plpipe.report.figure_files import inline_svg
from plpipe.report.pages import environment
from plpipe.report.numbers import MM_PER_M, format_fixed, format_scientific
from plpipe.report.style import MLE, display_name, series_colours

TEMPLATE = "design.html"
FIGURE_WIDTH_IN = 10.0  # [in]
DESIGN_HEIGHT_IN = 3.9  # [in] Fig. 4 analogue, legend included
WEAVE_HEIGHT_IN = 3.6  # [in]
ELLIPSE_SHARE = 0.3  # magnified largest semi-axis as a share of the manipulator's length [1]
REFERENCE_COLOUR = "goldenrod"  # reference ellipse (yellow in Fig. 4)
WEAVE_COLOUR = "0.6"  # the weave's segment in Fig. 4
CENTRE_COLOUR = "0.75"  # the weaving centre in the weave figure
TABLE_I_STYLE = "--"  # line style of the comparison design in the weave figure
FLOOR_COLOUR = "0.5"
UM_PER_M = 1e6  # [um/m]
LENGTH_DECIMALS = 1  # [mm] as Table I prints
ANGLE_DECIMALS = 3  # [rad] as Table I prints
RESOLUTION_DECIMALS = 2  # Table II mantissas: three significant digits
RATIO_DECIMALS = 3  # Eq. 27-28
OBJECTIVE_DECIMALS = 2
OFFSET_TOLERANCE_RAD = 1e-6  # [rad] accepted excess of a tool angle offset over its bound
POINT_NAMES = {"initial": "Initial (Eq. 21-23)", "optimum": "Optimised", "comparison": "Table I (paper)"}
DESIGN_TITLES = {"optimum": "designed", "comparison": "Table I"}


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


def _new_figure(height_in: float, columns: int = 1, share: bool = False) -> tuple[Figure, np.ndarray]:
    """A figure on its own Agg canvas with one row of axes (shared x and y with ``share``)."""
    figure = Figure(figsize=(FIGURE_WIDTH_IN, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure, figure.subplots(1, columns, squeeze=False, sharex=share, sharey=share)[0]


def svg_element(figure: Figure, name: str) -> Markup:
    """The figure as an inline ``<svg>`` element, its ids prefixed with ``name``."""
    buffer = io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "plpipe"}):  # salt: stable ids
        figure.savefig(buffer, format="svg", metadata={"Date": None})
    return Markup(inline_svg(buffer.getvalue().decode("utf-8"), name))


def panel_ellipses(report: DesignReport, name: str) -> dict[str, tuple[float, float, float]]:
    """Covariances drawn at the end-effector of a design point, ``(sxx, sxy, syy)`` [m^2].

    The reference ``r_0^2 alpha^-2 Sigma_r`` (the target of Eq. 14 in metres),
    the manipulator's Sigma_0 (Eq. 5) and the fused Sigma (Eq. 12).
    """
    r0 = reference_resolution(report.problem.manipulator)
    reference = np.asarray(report.problem.reference_covariance, dtype=float) * (r0 / report.point(name).alpha) ** 2
    analysis = report.analyses[name]
    manipulator, mle = analysis.systems[0].covariance, analysis.mle
    return {
        "reference": (reference[0, 0], reference[0, 1], reference[1, 1]),
        "manipulator": (manipulator.sxx, manipulator.sxy, manipulator.syy),
        MLE: (mle.sxx, mle.sxy, mle.syy),
    }


def ellipse_magnification(report: DesignReport) -> float:
    """Common magnification of the Fig. 4 ellipses (1, 2 or 5 times a power of ten) [1]."""
    covariances = [c for name in report.points for c in panel_ellipses(report, name).values()]
    semi = largest_semi_axis(*np.array(covariances).T)
    return display_scale(semi, sum(report.problem.manipulator.links_m), ELLIPSE_SHARE)


def _draw_chain(ax: Axes, points: np.ndarray, colour: str, label: str) -> None:
    """A link system as a polyline with joint markers and a square base."""
    ax.plot(points[:, 0], points[:, 1], "-o", color=colour, markersize=3, linewidth=1.5, label=label)
    ax.plot(points[0, 0], points[0, 1], "s", color=colour, markersize=6)


def _design_panel(ax: Axes, report: DesignReport, name: str, magnification: float, letter: str) -> None:
    """One panel of Fig. 4: manipulator, PLs, the weave and the three ellipses at the end-effector."""
    problem, point = report.problem, report.point(name)
    manipulator, pose, amplitude = problem.manipulator, problem.pose, problem.weave.amplitude_m
    colours = series_colours(["manipulator", *(pl.name for pl in point.pls), MLE])
    theta0 = report.analyses[name].systems[0].theta_rad
    _draw_chain(ax, joint_positions(np.array([theta0]), manipulator.links_m, manipulator.base_m, manipulator.base_angle_rad)[0], colours["manipulator"], "Manipulator")
    for pl in point.pls:
        _draw_chain(ax, joint_positions(np.array([pl.theta_rad]), pl.links_m, pl.base_m)[0], colours[pl.name], display_name(pl.name))
    ax.plot([pose.x_m - amplitude, pose.x_m + amplitude], [pose.y_m, pose.y_m], color=WEAVE_COLOUR, linewidth=5, solid_capstyle="butt",
            zorder=0, label=f"Weave, x ± {amplitude * MM_PER_M:g} mm (Eq. 29)")
    styles = {
        "reference": (REFERENCE_COLOUR, "-", "Reference r² α⁻² Σ_r (Eq. 14)"),
        "manipulator": (colours["manipulator"], "--", "Manipulator alone Σ_0 (Eq. 5)"),
        MLE: (colours[MLE], "-", "Fused (MLE) Σ (Eq. 12)"),
    }
    for key, covariance in panel_ellipses(report, name).items():
        dx, dy = ellipse_outline(*covariance, scale=magnification)
        colour, style, label = styles[key]
        ax.plot(pose.x_m + dx, pose.y_m + dy, color=colour, linewidth=1.2, linestyle=style, label=label)
    ax.set_title(f"({letter}) {POINT_NAMES[name]}\nI = {point.objective:.1f}, α = {point.alpha:.3f}", fontsize="medium")
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.grid(True, linewidth=0.3)


def design_figure(report: DesignReport) -> Figure:
    """Fig. 4 analogue: (a) initial, (b) optimised and (c) Table I PLs with the manipulator and the ellipses, on common axes."""
    names = report.points
    figure, axes = _new_figure(DESIGN_HEIGHT_IN, columns=len(names), share=True)
    magnification = ellipse_magnification(report)
    for ax, name, letter in zip(axes, names, "abcdefgh"):
        _design_panel(ax, report, name, magnification, letter)
    axes[0].set_ylabel("y [m]")
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncols=4, frameon=False, fontsize="small")
    return figure


def weave_figure(report: DesignReport) -> Figure:
    """Resolution and PL singular values across the weave, optimised (solid) and Table I (dashed)."""
    figure, axes = _new_figure(WEAVE_HEIGHT_IN, columns=3)
    names = [pl.name for pl in report.result.optimum.pls]
    colours = series_colours(["manipulator", *names, MLE])
    for key, weave in report.weaves.items():
        style, suffix = (TABLE_I_STYLE if key == "comparison" else "-"), f", {DESIGN_TITLES[key]}"
        x_mm = weave.x_m * MM_PER_M
        for column in range(2):
            if key == "optimum":
                axes[column].plot(x_mm, weave.manipulator[:, column] * UM_PER_M, color=colours["manipulator"], label="Manipulator alone")
            axes[column].plot(x_mm, weave.mle[:, column] * UM_PER_M, style, color=colours[MLE], label=f"Fused (MLE){suffix}")
        for pl, values in zip(weave.pl_names, weave.singular_values_m):
            axes[2].plot(x_mm, values, style, color=colours[pl], label=f"{display_name(pl)}{suffix}")
    for column, axis in enumerate("xy"):
        axes[column].set_title(f"({'ab'[column]}) {axis} resolution (Fig. 6 projection)", fontsize="medium")
        axes[column].set_ylabel(f"{axis} resolution [µm]")
    axes[2].axhline(report.problem.singular_value_floor_m, color=FLOOR_COLOUR, linestyle=":", label="Floor (bounds)")
    axes[2].set_title("(c) σ_min of each PL's Jacobian", fontsize="medium")
    axes[2].set_ylabel("smallest singular value σ_min [m/rad]")
    for ax in axes:
        ax.set_ylim(bottom=0.0)  # from zero: resolution gaps read as ratios, sigma_min as the distance from a singularity
        ax.axvline(report.problem.pose.x_m * MM_PER_M, color=CENTRE_COLOUR, linewidth=0.8, zorder=0)
        ax.set_xlabel("reference x [mm]")
        ax.grid(True, linewidth=0.3)
        ax.legend(frameon=False, fontsize="x-small", loc="lower left")
    return figure


def _mm(value: float) -> str:
    return format_fixed(value * MM_PER_M, LENGTH_DECIMALS)


def table_i_rows(report: DesignReport) -> tuple[list[str], list[list[str]]]:
    """Table I analogue: header and rows of l_1.., x_0, y_0 [mm], phi and the tool angle offset [rad] per chain."""
    manipulator, phi = report.problem.manipulator, report.problem.pose.phi_rad
    columns = [("Manipulator", manipulator.links_m, manipulator.base_m, phi, 0.0)]
    designs = [(report.result.optimum, "")] + ([] if report.result.comparison is None else [(report.result.comparison, " (Table I)")])
    columns += [(display_name(pl.name) + suffix, pl.links_m, pl.base_m, pl.phi_rad, pl.tool_angle_offset_rad(phi)) for point, suffix in designs for pl in point.pls]
    rows = [[f"ℓ{j + 1} [mm]"] + [_mm(links[j]) for _, links, *_ in columns] for j in range(len(manipulator.links_m))]
    rows.append(["x0 [mm]"] + [_mm(base[0]) for _, _, base, *_ in columns])
    rows.append(["y0 [mm]"] + [_mm(base[1]) for _, _, base, *_ in columns])
    rows.append(["φ [rad]"] + [format_fixed(angle, ANGLE_DECIMALS) for *_, angle, _ in columns])
    rows.append(["φ − φ_tool [rad]"] + [format_fixed(offset, ANGLE_DECIMALS) for *_, offset in columns])
    return ["η"] + [title for title, *_ in columns], rows


def _resolution_mm(value: float) -> str:
    return format_scientific(value * MM_PER_M, RESOLUTION_DECIMALS)


def _ratio(value: float) -> str:
    return format_fixed(value, RATIO_DECIMALS)


def _centre_and_worst(centre: tuple[float, float], over_weave: np.ndarray, formatter: Callable[[float], str]) -> list[str]:
    """Cells x, y at the centre and the largest x, y over the weave (``over_weave`` shape (n, 2))."""
    return [formatter(value) for value in (*centre, *over_weave.max(axis=0))]


def table_ii_rows(report: DesignReport) -> tuple[list[str], list[list[str]]]:
    """Table II analogue at the centre, with the worst values across the weave; Eq. 27-28 ratios."""
    header = ["Resolution", "x at the centre", "y at the centre", "x, worst over the weave", "y, worst over the weave"]
    manipulator = report.analyses["optimum"].systems[0].covariance
    rows = [["Manipulator alone [mm]", *_centre_and_worst((manipulator.resolution_x_m, manipulator.resolution_y_m), report.weaves["optimum"].manipulator, _resolution_mm)]]
    for key in [k for k in ("optimum", "comparison") if k in report.analyses]:
        analysis, weave, title = report.analyses[key], report.weaves[key], DESIGN_TITLES[key]
        rows.append([f"Fusion, {title} [mm]", *_centre_and_worst((analysis.mle.resolution_x_m, analysis.mle.resolution_y_m), weave.mle, _resolution_mm)])
        rows.append([f"Ratio R, {title} (Eq. 27-28)", *_centre_and_worst((analysis.ratio_x, analysis.ratio_y), weave.ratio, _ratio)])
    return header, rows


def objective_rows(report: DesignReport) -> tuple[list[str], list[list[str]]]:
    """Terms of Eq. 13 and the constraint residuals of every design point."""
    names = [display_name(pl.name) for pl in report.result.optimum.pls]
    header = ["Design", "α", "I1 (Eq. 14)", "I2 (Eq. 15)"] + [f"I{3 + i} ({n})" for i, n in enumerate(names)] + ["I (Eq. 13)"]
    header += ["End-effector error [m]", "Length-sum error [m]"] + [f"σ_min {n} [m/rad]" for n in names]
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


def _offsets_text(report: DesignReport) -> tuple[str, bool]:
    """Every PL's tool angle offset with its bounds, and whether all lie within them."""
    phi, parts, inside = report.problem.pose.phi_rad, [], True
    for pl, spec in zip(report.result.optimum.pls, report.problem.pls):
        offset, (low, high) = pl.tool_angle_offset_rad(phi), spec.tool_angle_offset_range_rad
        parts.append(f"{display_name(pl.name)} {offset:+.3f} rad in [{low:g}, {high:g}]")
        inside = inside and low - OFFSET_TOLERANCE_RAD <= offset <= high + OFFSET_TOLERANCE_RAD
    return ", ".join(parts), inside


def checks(report: DesignReport) -> list[dict[str, Any]]:
    """The properties the design must have: text and status of each."""
    optimum, ratio, weave = report.result.optimum, report.document["ratio"], report.document["weave"]
    floor = report.problem.singular_value_floor_m
    weave_floor = float(report.weaves["optimum"].singular_values_m.min())
    over_weave = report.problem.weave.scope is DesignScope.WEAVE
    residual = max(optimum.ee_error_m, optimum.length_sum_error_m)
    offsets, offsets_inside = _offsets_text(report)
    worst = weave["ratio"]
    items = [
        (f"Constraints met: end-effector error {optimum.ee_error_m:.1e} m, length-sum error {optimum.length_sum_error_m:.1e} m "
         f"(tolerance {EQUALITY_TOLERANCE:g} m)", _status(residual <= EQUALITY_TOLERANCE)),
        (f"Tool angle offsets φ − φ_tool within their bounds: {offsets}", _status(offsets_inside)),
        (f"Fused resolution better than the manipulator alone at the centre: R_x = {ratio['x']:.3f}, R_y = {ratio['y']:.3f}",
         _status(ratio["x"] < 1.0 and ratio["y"] < 1.0)),
        (f"Fused resolution better than the manipulator alone across the weave ({weave['samples']} poses): "
         f"worst R_x = {worst['x_max']:.3f}, R_y = {worst['y_max']:.3f}", _status(worst["x_max"] < 1.0 and worst["y_max"] < 1.0)),
        (f"Smallest singular value of the PLs across the weave: {weave_floor:.4f} m/rad, floor {floor:g} m/rad"
         + ("" if over_weave else " (enforced at the centre only; set weave.optimise = true to enforce it across the weave)"),
         _status(weave_floor >= floor - INEQUALITY_TOLERANCE_M, over_weave)),
    ]
    if report.result.comparison is not None:
        comparison = report.result.comparison.objective
        items.append((f"No worse than Table I under the same function and bounds: I = {optimum.objective:.2f} vs {comparison:.2f}",
                      _status(optimum.objective <= comparison)))
    return [{"text": text, "status": status.value, "label": status.name} for text, status in items]


def _range(values: tuple[float, float], unit: str) -> str:
    return f"[{values[0]:.4g}, {values[1]:.4g}] {unit}"


def settings_rows(report: DesignReport) -> list[tuple[str, str]]:
    """The problem's settings as (name, value) text."""
    problem = report.problem
    weave = problem.weave
    scope = (f"over the weave: the centre and {weave.points_per_side} pose(s) on each side up to ± the amplitude"
             if weave.scope is DesignScope.WEAVE else "at the weaving centre only (the paper's set-up)")
    rows = [
        ("Design pose x, y, φ (Eq. 29 centre)", f"{problem.pose.x_m} m, {problem.pose.y_m} m, {problem.pose.phi_rad} rad"),
        ("Weave amplitude (Eq. 29)", f"{weave.amplitude_m} m along x; {weave.report_points} poses in the report"),
        ("Optimised", scope),
        ("Weights w0, w1, w2 (Eq. 20)", ", ".join(f"{w:g}" for w in problem.weights.joints) + " [1/m]"),
        ("w_α, α_ini (Eq. 20-21)", f"{problem.weights.alpha:g}, {problem.alpha_initial:g}"),
        ("Σ_r (Eq. 24)", str([list(row) for row in problem.reference_covariance])),
        ("n (Eq. 24)", f"{problem.manipulator.weight:g}"),
        ("Encoder resolution, manipulator", _degrees(problem.manipulator.joint_resolutions_rad)),
        ("Bounds: α", _range(problem.alpha_range, "")),
        ("Bounds: σ_min floor of every PL", f"{problem.singular_value_floor_m:g} m/rad"),
        ("Bounds: joint margin from 0 and ±π", f"{problem.joint_margin_rad:g} rad"),
    ]
    for spec in problem.pls:
        rows.append((
            f"{display_name(spec.name)}: L, links, base region, tool angle offset, encoders",
            f"L = {spec.length_sum_m:g} m; links in {_range(spec.link_range_m, 'm')}; x0 in {_range(spec.base_x_range_m, 'm')}, "
            f"y0 in {_range(spec.base_y_range_m, 'm')}; φ − φ_tool in {_range(spec.tool_angle_offset_range_rad, 'rad')}; "
            f"{_degrees(joint_resolutions(spec.resolution_rad, len(problem.manipulator.links_m)))}",
        ))
    return rows


def _degrees(resolutions: np.ndarray) -> str:
    """Encoder resolutions r_j [rad] as text in degrees: one value when the joints share it, else one per joint."""
    values = [f"{v:.2e}" for v in np.rad2deg(resolutions)]
    return f"{values[0]} deg" if len(set(values)) == 1 else f"{', '.join(values)} deg (per joint)"


def _group(value: float) -> str:
    """A whole number with thin-space thousands separators (``20 000``)."""
    return f"{value:,.0f}".replace(",", "\u2009")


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
    magnification = ellipse_magnification(report)
    panels = ", ".join(f"({letter}) {POINT_NAMES[name]}" for letter, name in zip("abcdefgh", report.points))
    figures = [
        {"id": "fig4_design", "title": "Fig. 4 analogue: initial, optimised and Table I PLs",
         "caption": f"{panels}. Manipulator (black) and PLs at the weaving centre, bases as squares, links to scale. At the end-effector: "
                    "the resolution ellipses (Eq. 5, with the encoders' resolution r) of the manipulator alone and of the MLE fusion (Eq. 12), "
                    f"and the reference r² α⁻² Σ_r that Eq. 14 pulls the fusion towards; all three magnified {_group(magnification)}× "
                    "(their true semi-axes are a few µm). Grey bar: the weave's x range (Eq. 29).",
         "svg": svg_element(design_figure(report), "fig4_design")},
        {"id": "weave_resolution", "title": "Resolution across the weaving range (Eq. 29)",
         "caption": "(a, b) x and y resolution, the projections of the resolution ellipses on each axis (Fig. 6), of the manipulator alone "
                    "and of the MLE fusion; (c) the smallest singular value of every PL's position Jacobian, which goes to 0 at a singular posture. "
                    "Solid: the optimised design; dashed: the paper's Table I design; vertical line: the weaving centre.",
         "svg": svg_element(weave_figure(report), "weave_resolution")},
    ]
    return environment().get_template(TEMPLATE).render(
        version=plpipe.__version__,
        start=POINT_NAMES[report.result.start],
        iterations=report.result.iterations,
        message=report.result.message,
        checks=checks(report),
        figures=figures,
        table_i={"header": table_i[0], "rows": table_i[1],
                 "note": "φ − φ_tool: the last link's angle to the tool, fixed while the tool weaves (tool_angle_offset_rad in experiment.fragment.toml)."},
        table_ii={"header": table_ii[0], "rows": table_ii[1],
                  "note": f"Resolution: sqrt(Σ_xx), sqrt(Σ_yy), the projections of the ellipse on x and y (Fig. 6); R = fusion / manipulator alone. "
                          f"Worst over the weave: the largest of the {report.problem.weave.report_points} poses, each cell on its own."},
        objectives={"header": objectives[0], "rows": objectives[1],
                    "note": "σ_min: smallest singular value of the PL's position Jacobian over the design poses. "
                            "The initial design is Eq. 21-23 as given, before the optimiser enforces the constraints."},
        settings=settings_rows(report),
    )
