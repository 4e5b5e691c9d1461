"""The ``plpipe design`` HTML report (plpipe.design.report)."""

from __future__ import annotations

import dataclasses
import re
from html.parser import HTMLParser

import numpy as np
import pytest
from plpipe.design import DesignScope
from plpipe.design import command as stage
from plpipe.design import optimise_design
from plpipe.design import report as report_design
from plpipe.design.config import load_design_config
from plpipe.design.setup import reference_resolution
from plpipe.design.report import (
    DesignReport,
    checks,
    design_figure,
    ellipse_magnification,
    render_design_report,
    table_i_rows,
    table_ii_rows,
    weave_figure,
)

ELLIPSE_TOL = 1e-9  # [m] plotted outline vs closed form


def build_report(config) -> DesignReport:
    """The report of a config, as run_design assembles it."""
    result = optimise_design(config.problem)
    analysis, weave = stage.analyse_design(config, result)
    document = stage.design_document(result, analysis, weave, config.problem.pose.phi_rad)
    return stage._report(config, result, analysis, weave, document)


@pytest.fixture(scope="module")
def paper_report():
    return build_report(load_design_config(None))


@pytest.fixture(scope="module")
def paper_html(paper_report):
    return render_design_report(paper_report)


class References(HTMLParser):
    """Every tag name and every src/href value of a page."""

    def __init__(self):
        super().__init__()
        self.tags, self.links = set(), []

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        self.links += [value for name, value in attrs if name in ("src", "href", "xlink:href")]


def test_page_is_self_contained(paper_html):
    parser = References()
    parser.feed(paper_html)
    assert "script" not in parser.tags and "link" not in parser.tags and "img" not in parser.tags
    assert all(link.startswith("#") for link in parser.links)  # only references inside the page
    assert "<style>" in paper_html and paper_html.count("<svg") == 2
    ids = re.findall(r'\bid="([^"]+)"', paper_html)
    assert len(ids) == len(set(ids))  # the two figures' ids do not clash


def test_page_has_every_section(paper_html):
    for section in ("checks", "fig4_design", "weave_resolution", "table-i", "table-ii", "objective", "settings"):
        assert f'id="{section}"' in paper_html


def test_table_i_analogue_lists_both_designs(paper_report):
    header, rows = table_i_rows(paper_report)
    assert header == ["η", "Manipulator", "pl1", "pl2", "pl1 (Table I)", "pl2 (Table I)"]  # names as written
    assert [row[0] for row in rows] == ["ℓ1 [mm]", "ℓ2 [mm]", "ℓ3 [mm]", "x0 [mm]", "y0 [mm]", "φ [rad]", "φ − φ_tool [rad]"]
    assert [row[1] for row in rows] == ["335.0", "439.5", "250.0", "0.0", "0.0", "-1.571", "0.000"]  # Table I, manipulator column
    assert [row[4] for row in rows] == ["246.0", "681.0", "223.0", "8.0", "-25.0", "-1.751", "-0.180"]  # Table I, PL1
    assert [row[5] for row in rows] == ["538.0", "364.0", "248.0", "32.0", "0.0", "-1.563", "0.008"]  # Table I, PL2
    optimum = paper_report.result.optimum.pls[0]
    assert rows[0][2] == f"{optimum.links_m[0] * 1e3:.1f}" and rows[-2][2] == f"{optimum.phi_rad:.3f}"
    assert rows[-1][2] == f"{optimum.phi_rad + 1.571:.3f}"


def test_table_ii_analogue_values(paper_report):
    header, rows = table_ii_rows(paper_report)
    assert header == ["Resolution", "x at the centre", "y at the centre", "x, worst over the weave", "y, worst over the weave"]
    table = {row[0]: row[1:] for row in rows}
    assert list(table) == ["Manipulator alone [mm]", "Fusion, designed [mm]", "Ratio R, designed (Eq. 27-28)", "Fusion, Table I [mm]", "Ratio R, Table I (Eq. 27-28)"]
    assert table["Manipulator alone [mm]"][:2] == ["6.01e-03", "9.80e-03"]  # Table II, manipulator (Eq. 25's 0.389 gives 9.80)
    assert table["Fusion, Table I [mm]"][:2] == ["3.22e-03", "5.66e-03"]  # Table I geometry, Table II fusion column
    document = paper_report.document
    assert table["Ratio R, designed (Eq. 27-28)"][:2] == [f"{document['ratio']['x']:.3f}", f"{document['ratio']['y']:.3f}"]
    weave = document["weave"]
    for row, values in (("Manipulator alone [mm]", weave["resolution_m"]["manipulator"]), ("Fusion, designed [mm]", weave["resolution_m"]["mle"])):
        assert table[row][2:] == [f"{values[k] * 1e3:.2e}" for k in ("x_max", "y_max")]
    assert table["Ratio R, designed (Eq. 27-28)"][2:] == [f"{weave['ratio'][k]:.3f}" for k in ("x_max", "y_max")]


def test_default_design_passes_every_check(paper_report):
    # constraints, tool angle offsets, fusion better at the centre and over the weave, floor across the weave, no worse than Table I
    assert [item["status"] for item in checks(paper_report)] == ["pass"] * 6


def test_centre_scope_warns_of_the_floor_across_the_weave():
    # optimised at the centre only, with the tool angle offset free: the design follows the weave but a PL's
    # sigma_min dips below the floor it keeps at the centre, which that scope does not enforce
    config = load_design_config(None)
    problem = config.problem
    pls = tuple(dataclasses.replace(spec, tool_angle_offset_range_rad=(-np.pi, np.pi)) for spec in problem.pls)
    centre = dataclasses.replace(problem, weave=dataclasses.replace(problem.weave, scope=DesignScope.CENTRE), pls=pls)
    report = build_report(dataclasses.replace(config, problem=centre))
    assert report.weaves["optimum"].singular_values_m.min() < problem.singular_value_floor_m - 1e-6
    assert [item["status"] for item in checks(report)] == ["pass", "pass", "pass", "pass", "warn", "pass"]


def test_reference_ellipse_is_a_circle_of_radius_r_over_alpha_magnified(paper_report):
    # Sigma_r = I: the reference ellipse r^2 alpha^-2 Sigma_r is a circle of radius r / alpha, drawn x magnification
    figure = design_figure(paper_report)
    magnification = ellipse_magnification(paper_report)
    pose, r0 = paper_report.problem.pose, reference_resolution(paper_report.problem.manipulator)
    assert paper_report.points == ["initial", "optimum", "comparison"] and len(figure.axes) == 3
    for ax, name in zip(figure.axes, paper_report.points):
        line = next(line for line in ax.get_lines() if line.get_label().startswith("Reference"))
        radius = np.hypot(line.get_xdata() - pose.x_m, line.get_ydata() - pose.y_m)
        np.testing.assert_allclose(radius, magnification * r0 / paper_report.point(name).alpha, rtol=0, atol=ELLIPSE_TOL)


def test_fused_ellipse_projects_to_the_resolution(paper_report):
    # the fused outline spans +- magnification sqrt(Sigma_xx) along x (Fig. 6)
    figure = design_figure(paper_report)
    magnification = ellipse_magnification(paper_report)
    line = next(line for line in figure.axes[1].get_lines() if line.get_label().startswith("Fused"))
    half_width = 0.5 * (np.max(line.get_xdata()) - np.min(line.get_xdata()))
    assert half_width == pytest.approx(magnification * paper_report.document["resolution_m"]["mle"]["x"], rel=2e-3)  # 73 outline points


def test_design_panels_share_their_axes_and_state_the_magnification(paper_report, paper_html):
    # a common scale: links and ellipses compare across the panels
    axes = design_figure(paper_report).axes
    assert all(axes[0].get_shared_x_axes().joined(axes[0], ax) and axes[0].get_shared_y_axes().joined(axes[0], ax) for ax in axes[1:])
    magnification = ellipse_magnification(paper_report)
    assert magnification == 2e4  # largest semi-axis 0.65 m/rad x r = 1.0e-5 m; 0.3 of the 1.0245 m manipulator allows 3.0e4
    assert "magnified 20\u2009000×" in paper_html


def test_weave_figure_plots_the_weave_analysis(paper_report):
    # resolution panels in um against x in mm, sigma_min in m/rad, for the optimum (solid) and Table I (dashed)
    axes = weave_figure(paper_report).axes
    weave = paper_report.weaves["optimum"]
    fused = next(line for line in axes[1].get_lines() if line.get_label() == "Fused (MLE), designed")
    np.testing.assert_allclose(fused.get_xdata(), weave.x_m * 1e3, rtol=1e-15)
    np.testing.assert_allclose(fused.get_ydata(), weave.mle[:, 1] * 1e6, rtol=1e-15)
    table_i = next(line for line in axes[2].get_lines() if line.get_label() == "pl2, Table I")
    assert table_i.get_linestyle() == "--"
    np.testing.assert_allclose(table_i.get_ydata(), paper_report.weaves["comparison"].singular_values_m[1], rtol=1e-15)
    assert [ax.get_ylim()[0] for ax in axes] == [0.0, 0.0, 0.0]


def renamed(report, old, new):
    """The same report with one PL's name replaced everywhere (no new optimisation)."""
    def points(point):
        return dataclasses.replace(point, pls=tuple(dataclasses.replace(pl, name=new) if pl.name == old else pl for pl in point.pls))

    result = report.result
    result = dataclasses.replace(result, initial=points(result.initial), optimum=points(result.optimum), comparison=points(result.comparison))
    pls = tuple(dataclasses.replace(spec, name=new) if spec.name == old else spec for spec in report.problem.pls)
    weaves = {key: dataclasses.replace(weave, pl_names=tuple(new if name == old else name for name in weave.pl_names)) for key, weave in report.weaves.items()}
    return dataclasses.replace(report, problem=dataclasses.replace(report.problem, pls=pls), result=result, weaves=weaves)


def test_untrusted_names_are_escaped(paper_report):
    html = render_design_report(renamed(paper_report, "pl1", "<script>alert(1)</script>"))
    assert "<script" not in html and "&lt;script&gt;" in html


def test_report_module_draws_without_pyplot():
    assert "matplotlib.pyplot" not in report_design.__dict__ and not hasattr(report_design, "plt")


def test_settings_show_one_resolution_or_one_per_joint(paper_report):
    rows = dict(report_design.settings_rows(paper_report))
    assert rows["Encoder resolution, manipulator"] == "9.00e-04 deg"  # the paper's encoders on every joint
    manipulator = dataclasses.replace(paper_report.problem.manipulator, resolution_rad=tuple(np.radians([9.0e-4, 4.5e-4, 9.0e-4])))
    problem = dataclasses.replace(paper_report.problem, manipulator=manipulator)
    rows = dict(report_design.settings_rows(dataclasses.replace(paper_report, problem=problem)))
    assert rows["Encoder resolution, manipulator"] == "9.00e-04, 4.50e-04, 9.00e-04 deg (per joint)"
