"""The ``plpipe design`` HTML report (plpipe.report.design)."""

from __future__ import annotations

import dataclasses
import re
from html.parser import HTMLParser

import numpy as np
import pytest

from plpipe.core.design import DesignScope, optimise_design
from plpipe.core.resolution import resolution_at_pose
from plpipe.io.design_config import load_design_config
from plpipe.report import design as report_design
from plpipe.report.design import DesignReport, checks, design_figure, ellipse_scale, render_design_report, table_i_rows, table_ii_rows
from plpipe.stages import design as stage

ELLIPSE_TOL = 1e-9  # [m] plotted outline vs closed form


def build_report(config) -> DesignReport:
    """The report of a config, as run_design assembles it."""
    result = optimise_design(config.problem)
    pose = config.problem.pose
    analysis = resolution_at_pose(stage.design_chains(config, result.optimum), pose.x_m, pose.y_m, pose.phi_rad)
    return stage._report(config, result, analysis, stage.design_document(result, analysis))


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
    assert header == ["eta", "Manipulator", "PL1", "PL2", "PL1 (Table I)", "PL2 (Table I)"]
    assert rows[0][1] == "335.0" and rows[1][1] == "439.5" and rows[2][1] == "250.0"  # Table I, manipulator column
    assert [row[4] for row in rows] == ["246.0", "681.0", "223.0", "8.0", "-25.0", "-1.751"]  # Table I, PL1
    assert [row[5] for row in rows] == ["538.0", "364.0", "248.0", "32.0", "0.0", "-1.563"]  # Table I, PL2
    optimum = paper_report.result.optimum.pls[0]
    assert rows[0][2] == f"{optimum.links_m[0] * 1e3:.1f}" and rows[-1][2] == f"{optimum.phi_rad:.3f}"


def test_table_ii_analogue_values(paper_report):
    header, rows = table_ii_rows(paper_report)
    assert header[:4] == ["Resolution", "Manipulator [mm]", "Fusion, designed [mm]", "Ratio, designed"]
    x_row, y_row = rows
    assert x_row[1] == "6.01e-03" and y_row[1] == "9.80e-03"  # Table II, manipulator (Eq. 25's 0.389 gives 9.80)
    table_i = header.index("Fusion, Table I [mm]")
    assert x_row[table_i] == "3.22e-03" and y_row[table_i] == "5.66e-03"  # Table I geometry, Table II fusion column
    document = paper_report.document
    assert x_row[3] == f"{document['ratio']['x']:.3f}" and y_row[3] == f"{document['ratio']['y']:.3f}"


def test_checks_of_the_paper_design(paper_report):
    statuses = [item["status"] for item in checks(paper_report)]
    # constraints, fusion better, floor across the weave (centre scope: only a warning), no worse than Table I
    assert statuses[0] == "pass" and statuses[1] == "pass" and statuses[3] == "pass"
    weave_floor = paper_report.weaves["optimum"].singular_values_m.min()
    assert statuses[2] == ("pass" if weave_floor >= paper_report.problem.singular_value_floor_m - 1e-6 else "warn")


def test_weave_scope_passes_every_check():
    config = load_design_config(None)
    problem = config.problem
    weave = dataclasses.replace(problem.weave, scope=DesignScope.WEAVE)
    report = build_report(dataclasses.replace(config, problem=dataclasses.replace(problem, weave=weave)))
    assert [item["status"] for item in checks(report)] == ["pass"] * 4


def test_reference_ellipse_is_a_circle_of_radius_scale_over_alpha(paper_report):
    # Sigma_r = I: the reference ellipse alpha^-2 Sigma_r is a circle of radius 1 / alpha, drawn x scale
    figure = design_figure(paper_report)
    scale = ellipse_scale(paper_report)
    pose = paper_report.problem.pose
    for ax, name in zip(figure.axes, ("initial", "optimum")):
        line = next(line for line in ax.get_lines() if line.get_label() == "Reference")
        radius = np.hypot(line.get_xdata() - pose.x_m, line.get_ydata() - pose.y_m)
        np.testing.assert_allclose(radius, scale / paper_report.point(name).alpha, rtol=0, atol=ELLIPSE_TOL)


def test_fused_ellipse_projects_to_the_resolution(paper_report):
    # the fused outline spans +- scale sqrt(Sigma_xx) / r along x (Fig. 6)
    figure = design_figure(paper_report)
    scale = ellipse_scale(paper_report)
    line = next(line for line in figure.axes[1].get_lines() if line.get_label() == "Fused (MLE)")
    resolution = paper_report.document["resolution_m"]["mle"]["x"] / paper_report.problem.manipulator.resolution_rad
    half_width = 0.5 * (np.max(line.get_xdata()) - np.min(line.get_xdata()))
    assert half_width == pytest.approx(scale * resolution, rel=2e-3)  # 73 outline points


def renamed(report, old, new):
    """The same report with one PL's name replaced everywhere (no new optimisation)."""
    def points(point):
        return dataclasses.replace(point, pls=tuple(dataclasses.replace(pl, name=new) if pl.name == old else pl for pl in point.pls))

    result = report.result
    result = dataclasses.replace(result, initial=points(result.initial), optimum=points(result.optimum), comparison=points(result.comparison))
    pls = tuple(dataclasses.replace(spec, name=new) if spec.name == old else spec for spec in report.problem.pls)
    return dataclasses.replace(report, problem=dataclasses.replace(report.problem, pls=pls), result=result)


def test_untrusted_names_are_escaped(paper_report):
    html = render_design_report(renamed(paper_report, "pl1", "<script>alert(1)</script>"))
    assert "<script" not in html and "&lt;script&gt;" in html


def test_report_module_draws_without_pyplot():
    assert "matplotlib.pyplot" not in report_design.__dict__ and not hasattr(report_design, "plt")
