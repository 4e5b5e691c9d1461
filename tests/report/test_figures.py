"""Report figures: paper colours, decimated series, dashed means, ellipse scale, SVG/PDF files."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.lines import Line2D
from plpipe.report import figures
from plpipe.report.decimate import DISPLAY_BUCKETS, BandBuilder, BlockCursor, BucketGrid, EnvelopeBuilder
from plpipe.report.digest import ArraySource
from plpipe.report.figure_files import inline_svg, save_figure
from plpipe.report.path_view import POSES_PER_PATH, ReferenceX, streamed_path_view

MM_TOL = 1e-9  # [mm]


def envelope(t, y):
    """The display envelope of a whole series."""
    grid = BucketGrid(t[0], t[-1], t.size, DISPLAY_BUCKETS)
    builder = EnvelopeBuilder(grid)
    builder.add(BlockCursor(grid).block(t), y)
    return builder.result()


def band(t, lower, upper):
    grid = BucketGrid(t[0], t[-1], t.size, DISPLAY_BUCKETS)
    builder = BandBuilder(grid)
    builder.add(BlockCursor(grid).block(t), lower, upper)
    return builder.result()


def path_view(t, paths, covariances):
    """The path figure's view of whole columns, the first path the reference."""
    columns = {"t": t}
    for name, (x, y) in paths.items():
        columns.update({f"{name}_x": x, f"{name}_y": y})
        columns.update(dict(zip((f"{name}_sxx", f"{name}_sxy", f"{name}_syy"), covariances[name])))
    x = next(iter(paths.values()))[0]
    reference = ReferenceX(float(np.mean(x)), float(np.min(x)), float(np.max(x)))
    grid = BucketGrid(t[0], t[-1], t.size, DISPLAY_BUCKETS)
    return streamed_path_view(ArraySource(columns, t.size), list(paths), reference, grid, POSES_PER_PATH)


def data_lines(ax) -> list[Line2D]:
    """Lines that carry samples (not the horizontal mean or zero lines)."""
    return [line for line in ax.get_lines() if line.get_linestyle() == "-" and len(line.get_xdata()) > 2]


@pytest.fixture
def weaving():
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 10.0, 100_000)
    y = {"manipulator": 0.050 + rng.normal(0, 5e-6, t.size), "pl1": 0.0484 + rng.normal(0, 5e-6, t.size),
         "pl2": np.full(t.size, 0.04861), "mle": np.full(t.size, 0.04903)}
    y["pl1"][54_321] = 0.047  # a spike the envelope must keep
    lo, hi = np.full(t.size, 0.04835), np.full(t.size, 0.04895)
    means = {name: float(np.mean(values)) for name, values in y.items()}
    return (t[0], t[-1]), {name: envelope(t, v) for name, v in y.items()}, band(t, lo, hi), means


def test_y_over_time_uses_paper_colours_envelopes_and_dashed_means(weaving):
    span, y, laser, means = weaving
    figure = figures.y_over_time(span, y, laser, means, (0.04835, 0.04895), (1.0, 9.0), "before")
    ax = figure.axes[0]
    lines = {line.get_label(): line for line in data_lines(ax)}
    assert list(lines) == ["manipulator", "pl1", "pl2", "MLE"]  # names as written, no capitalisation
    for label, colour in [("manipulator", "black"), ("pl1", "tab:red"), ("pl2", "tab:blue"), ("MLE", "tab:purple")]:
        assert to_rgba(lines[label].get_color()) == to_rgba(colour)
        assert len(lines[label].get_xdata()) <= 2 * figures.DISPLAY_BUCKETS
    assert np.min(lines["pl1"].get_ydata()) == pytest.approx(47.0, abs=MM_TOL)  # the spike survived
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    levels = sorted(line.get_ydata()[0] for line in dashed)
    expected = sorted([v * 1e3 for v in means.values()] + [48.35, 48.95])
    np.testing.assert_allclose(levels, expected, atol=MM_TOL)
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 1 and to_rgba(bands[0].get_facecolor()[0], 1.0) == to_rgba("tab:green")


def test_bias_convergence_has_one_panel_per_system_in_mrad():
    t = np.linspace(0.0, 1.0, 50)
    biases = {"manipulator": {"Δθ1": envelope(t, 1e-3 * t), "Δθ2": envelope(t, -2e-3 * t)},
              "pl1": {"Δθ1": envelope(t, 5e-4 * t)}}
    figure = figures.bias_convergence(biases, labels={"pl1": "PL 1 (left)"})
    assert [ax.get_title() for ax in figure.axes] == ["manipulator", "PL 1 (left)"]
    np.testing.assert_allclose(figure.axes[0].get_lines()[1].get_ydata(), -2.0 * t, atol=1e-12)


def test_path_ellipses_are_magnified_by_the_reported_scale():
    t = np.linspace(0.0, 1.0, 401)
    x = 0.444 + 0.020 * np.sin(2 * np.pi * t)  # 40 mm wide
    paths = {"manipulator": (x, np.full(t.size, 0.050)), "mle": (x, np.full(t.size, 0.048))}  # 2 mm apart
    sxx, syy = (6e-6) ** 2, (1e-5) ** 2  # largest semi-axis 10 um
    cov = {name: (np.full(t.size, sxx), np.zeros(t.size), np.full(t.size, syy)) for name in paths}
    sigma = {name: np.array([[sxx, 0.0], [0.0, syy]]) for name in paths}
    figure, scale = figures.path_with_ellipses(path_view(t, paths, cov), sigma)
    assert scale == 20.0  # 0.1 * 2 mm / 10 um = 20, a nice value
    ax_path, ax_mean = figure.axes[:2]
    outlines = [line for line in ax_path.get_lines() if len(line.get_xdata()) == 73]
    assert len(outlines) == 2 * POSES_PER_PATH
    first = outlines[0]
    centre_x = 0.5 * (np.max(first.get_xdata()) + np.min(first.get_xdata()))
    assert np.max(first.get_ydata()) - 50.0 == pytest.approx(scale * 1e-2, rel=2e-3)  # 20 x 10 um in mm
    assert np.max(first.get_xdata()) - centre_x == pytest.approx(scale * 6e-3, rel=2e-3)
    true_size = ax_mean.get_lines()[0]
    assert np.max(true_size.get_ydata()) == pytest.approx(10.0, rel=2e-3)  # [um], unmagnified


def test_a_long_weave_is_drawn_over_two_periods_with_ellipses_spread_along_x():
    rate, seconds = 250.0, 20.0
    t = np.arange(int(rate * seconds)) / rate
    x = 0.444 + 0.020 * np.sin(2 * np.pi * t)  # Eq. 29: 20 periods; evenly spaced times all fall at x = 444 mm
    y = 0.050 + 0.002 * np.sin(2 * np.pi * 0.35 * t)
    paths = {"manipulator": (x, y), "mle": (x, y - 1e-3)}
    cov = {name: (np.full(t.size, 4e-11), np.zeros(t.size), np.full(t.size, 1e-10)) for name in paths}
    figure, _ = figures.path_with_ellipses(path_view(t, paths, cov), {})
    ax_path = figure.axes[0]
    path_line = next(line for line in ax_path.get_lines() if line.get_label() == "manipulator")
    assert len(path_line.get_xdata()) == pytest.approx(2 * rate, abs=2)  # two periods of 1 s
    outlines = [line for line in ax_path.get_lines() if len(line.get_xdata()) == 73][:POSES_PER_PATH]
    centres = sorted(0.5 * (np.max(o.get_xdata()) + np.min(o.get_xdata())) for o in outlines)
    np.testing.assert_allclose(centres, np.linspace(428.0, 460.0, 5), atol=0.2)  # [mm] inset 10 % of 40 mm


def test_truth_errors_figure_has_before_and_after_panels():
    t = np.linspace(0.0, 1.0, 20)
    true_y = 0.048 + 1e-3 * np.sin(t)
    before = {"manipulator": envelope(t, np.full(t.size, 1.3e-3)), "mle": envelope(t, np.full(t.size, 3e-4))}
    after = {"manipulator": envelope(t, np.full(t.size, 1e-6)), "mle": envelope(t, np.zeros(t.size))}
    figure = figures.truth_errors(before, after)
    top, bottom = figure.axes[:2]
    assert (top.get_title(), bottom.get_title()) == ("before bias removal", "after bias removal")
    np.testing.assert_allclose(data_lines(top)[0].get_ydata(), 1300.0, atol=1e-9)  # [um]
    np.testing.assert_allclose(data_lines(bottom)[0].get_ydata(), 1.0, atol=1e-9)


def test_saved_figures_are_deterministic_svg_and_pdf(tmp_path, weaving):
    span, y, laser, means = weaving
    saved = [
        save_figure(figures.y_over_time(span, y, laser, means, (0.0483, 0.0490), (0.0, 10.0), "x"), "fig", tmp_path / d)
        for d in ("a", "b")
    ]
    assert saved[0].svg_path.read_bytes() == saved[1].svg_path.read_bytes()
    assert saved[0].pdf_path.read_bytes()[:5] == b"%PDF-" and b"%%EOF" in saved[0].pdf_path.read_bytes()[-32:]
    assert saved[0].svg_element.startswith("<svg") and "<metadata" not in saved[0].svg_element
    assert not list(tmp_path.glob("*/.*.tmp"))  # atomic writes leave no temporary behind


def test_inline_svg_drops_the_prolog_and_metadata_and_prefixes_ids():
    document = (
        '<?xml version="1.0"?>\n<!DOCTYPE svg>\n<svg a="1">\n <metadata>\n  <rdf:RDF/>\n </metadata>\n'
        ' <g id="figure_1" clip-path="url(#p1)"><use xlink:href="#m2" grid="x"/></g>\n</svg>\n'
    )
    assert inline_svg(document, "f9") == (
        '<svg a="1">\n <g id="f9-figure_1" clip-path="url(#f9-p1)"><use xlink:href="#f9-m2" grid="x"/></g>\n</svg>\n'
    )


def test_bias_convergence_marks_where_each_estimate_settled():
    t = np.linspace(0.0, 2.0, 201)
    settling = 1e-3 * (1 - np.exp(-5 * t))
    biases = {"pl1": {"Δθ1": envelope(t, settling), "Δθ2": envelope(t, np.full(t.size, -2e-4))}}
    figure = figures.bias_convergence(biases, settled={"pl1": {"Δθ1": (t[120], settling[120])}})
    dots = [line for line in figure.axes[0].get_lines() if line.get_marker() == "o"]
    assert len(dots) == 1  # Δθ2 has no settling sample: no dot
    assert dots[0].get_xdata()[0] == t[120]
    assert dots[0].get_ydata()[0] == pytest.approx(1.0 * (1 - np.exp(-5 * t[120])), rel=1e-12)  # [mrad]
