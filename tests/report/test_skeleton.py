"""Figure skeletons built ahead: the config foresees the layouts the figures use, and the files are the same bits."""

from __future__ import annotations

import filecmp

import pytest
from plpipe.report import skeleton
from plpipe.report.digest import as_digest
from plpipe.report.figure_style import REPORT_STYLE, journal_style
from plpipe.report.html import render_report
from plpipe.report.inputs import bias_columns_by_system
from plpipe.report.layout import FIGURES_DIR
from plpipe.report.skeleton import Layout, figure_for, forecast, prebuild

LABELS = {"pl1": "PL one"}


@pytest.fixture(autouse=True)
def nothing_waiting(monkeypatch):
    """Every test starts and ends with no skeleton waiting in this process."""
    monkeypatch.setattr(skeleton, "_built", {})


def _forecast(digest, labels=None):
    groups = bias_columns_by_system(digest.systems, [c for cs in digest.biases.values() for c in cs])
    return forecast(digest.systems, labels or {}, groups, digest.truth is not None)


@pytest.mark.parametrize("truth", [True, False])
def test_the_forecast_is_every_layout_the_figures_use_but_the_rls_one(make_inputs, tmp_path, monkeypatch, truth):
    digest = as_digest(make_inputs(truth=truth))
    used = []
    original = skeleton.figure_for

    def noting(style, layout):
        used.append(layout)
        return original(style, layout)

    monkeypatch.setattr("plpipe.report.figures.figure_for", noting)
    render_report(digest, tmp_path, parallel=False)
    foreseen = _forecast(digest)
    assert [layout for layout in used if layout != skeleton.rls_layout(layout.rows)] == foreseen  # all but the RLS figure's
    assert len(used) == len(foreseen) + 1 and (len(foreseen) == 5) is truth


def test_labels_are_foreseen_as_the_legends_show_them(make_inputs):
    digest = as_digest(make_inputs())
    layouts = _forecast(digest, LABELS)
    assert layouts[0].legend[0] == skeleton.LASER_LABEL and "PL one" in layouts[0].legend
    assert layouts[2] == skeleton.bias_layout(["Δθ1", "Δθ2", "Δθ3"], len(digest.biases))


def test_figures_drawn_on_skeletons_built_ahead_are_the_same_files(make_inputs, tmp_path):
    digest = as_digest(make_inputs())
    render_report(digest, tmp_path / "fresh", parallel=False)
    assert prebuild(REPORT_STYLE, _forecast(digest), lambda: False) == 5
    render_report(digest, tmp_path / "ahead", parallel=False)
    assert skeleton._built == {key: [] for key in skeleton._built}  # every one taken
    fresh = sorted((tmp_path / "fresh" / FIGURES_DIR).iterdir())
    assert len(fresh) == 12
    for path in fresh:
        assert filecmp.cmp(path, tmp_path / "ahead" / FIGURES_DIR / path.name, shallow=False), path.name


def test_prebuilding_stops_when_told_and_a_layout_without_a_skeleton_gets_a_new_one():
    layouts = [skeleton.y_layout(["a", "mle"]), skeleton.truth_layout(["a", "mle"])]
    answers = iter([False, False, True])  # the first skeleton and its one axis' ticks, then stop
    assert prebuild(REPORT_STYLE, layouts, lambda: next(answers)) == 1
    waiting = skeleton._built[(REPORT_STYLE, layouts[0])][0]
    assert figure_for(REPORT_STYLE, layouts[0]) is waiting
    assert figure_for(REPORT_STYLE, layouts[0]) is not waiting  # taken once only
    figure, axes = figure_for(REPORT_STYLE, layouts[1])
    assert axes.shape == (2, 1)
    assert prebuild(REPORT_STYLE, layouts, lambda: True) == 0


def test_a_skeleton_is_only_taken_for_its_own_style():
    layout = Layout(skeleton.Y_PANEL, ("a",))
    prebuild(REPORT_STYLE, [layout], lambda: False)
    figure, _ = figure_for(journal_style(3.5), layout)
    assert figure.get_figwidth() == pytest.approx(3.5)
    assert len(skeleton._built[(REPORT_STYLE, layout)]) == 1
