"""`plpipe export --figures`: the report's figures at journal widths, TrueType fonts only, exact sizes."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from click.testing import CliRunner
from matplotlib.image import imread
from plpipe.cli import main
from plpipe.errors import InputError
from plpipe.report.figure_style import DOUBLE_COLUMN_IN, JOURNAL_DPI, POINTS_PER_INCH, SINGLE_COLUMN_IN
from plpipe.report.journal import FigureFormat, export_figures, parse_width

from tests.helpers.report_fixtures import build_inputs
from tests.helpers.tools import required_tool

FIGURES = ("fig9_y_before", "fig10_y_after", "bias_convergence", "rls_diagnostics", "xy_path_ellipses", "truth_errors")
MEDIA_BOX = re.compile(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)\s*\]")
SVG_WIDTH = re.compile(r'<svg[^>]*\swidth="([\d.]+)pt"')
WIDTH_TOL_PT = 0.01  # [pt] the page size is written with two decimals


@pytest.fixture(scope="module")
def inputs():
    return build_inputs(samples=400)


def pdffonts(path: Path) -> list[list[str]]:
    """Rows of ``pdffonts`` (name, type...) for one PDF."""
    result = subprocess.run(["pdffonts", str(path)], capture_output=True, text=True, check=True, timeout=60)
    return [line.split() for line in result.stdout.splitlines()[2:] if line.strip()]


@pytest.mark.parametrize(("text", "width_in"), [("single", SINGLE_COLUMN_IN), ("double", DOUBLE_COLUMN_IN), ("4.25", 4.25)])
def test_widths_by_name_or_in_inches(text, width_in):
    style = parse_width(text)
    assert style.width_in == width_in and style.font_pt == 8.0


@pytest.mark.parametrize("text", ["triple", "0.5", "-3", "nan", "100"])
def test_a_bad_width_is_an_input_error_on_the_option(text):
    with pytest.raises(InputError) as caught:
        parse_width(text)
    assert caught.value.where == "--width"


def test_pdf_figures_have_the_width_asked_and_no_type3_font(inputs, tmp_path):
    required_tool("pdffonts", "apt-get install -y poppler-utils")
    style = parse_width("single")  # the double width is checked on the SVG
    written = export_figures(inputs, tmp_path, style, FigureFormat.PDF)
    assert [p.stem for p in written] == list(FIGURES)
    for path in written:
        box = MEDIA_BOX.search(path.read_bytes())
        assert box and float(box.group(1)) == pytest.approx(style.width_in * POINTS_PER_INCH, abs=WIDTH_TOL_PT)
        fonts = pdffonts(path)
        assert fonts, f"{path.name} embeds no font at all"
        assert all("Type" not in row or "3" not in row for row in fonts), fonts  # no "Type 3" column pair
        assert all("TrueType" in " ".join(row) for row in fonts), fonts


def test_the_report_style_would_leave_type3_fonts(inputs, tmp_path):
    """The check above can fail: matplotlib's default PDF fonts are Type 3."""
    required_tool("pdffonts", "apt-get install -y poppler-utils")
    from plpipe.report.assemble import figure_builders
    from plpipe.report.digest import digest_of_inputs

    spec = figure_builders(digest_of_inputs(inputs))[0]()
    path = tmp_path / "report-style.pdf"
    spec.figure.savefig(path, format="pdf")
    assert any(row[1:3] == ["Type", "3"] for row in pdffonts(path))


def test_svg_and_png_have_the_width_asked(inputs, tmp_path):
    style = parse_width("double")
    svg = export_figures(inputs, tmp_path / "svg", style, FigureFormat.SVG)[0]
    width = SVG_WIDTH.search(svg.read_text(encoding="utf-8"))
    assert width and float(width.group(1)) == pytest.approx(DOUBLE_COLUMN_IN * POINTS_PER_INCH, abs=WIDTH_TOL_PT)
    assert "<text" not in svg.read_text(encoding="utf-8")  # type drawn as outlines: no font needed to view it
    png = export_figures(inputs, tmp_path / "png", parse_width("single"), FigureFormat.PNG)[0]
    assert imread(png).shape[1] == round(SINGLE_COLUMN_IN * JOURNAL_DPI)  # [px] 3.5 in at 300 dpi


def test_cli_exports_every_experiment_of_a_processed_root(tmp_path, demo_processed):
    result = CliRunner().invoke(main, ["export", str(demo_processed.parent), "--figures", str(tmp_path / "out"),
                                       "--width", "3.5", "--format", "png"])
    assert result.exit_code == 0, result.output
    names = sorted(p.stem for p in (tmp_path / "out" / demo_processed.name).iterdir())
    assert names == sorted(FIGURES[:-1])  # a processed folder holds no truth
    assert imread(tmp_path / "out" / demo_processed.name / "fig9_y_before.png").shape[1] == 1050


@pytest.mark.parametrize(
    ("arguments", "message"),
    [([], "either --table or --figures"), (["--table", "means", "--figures", "x"], "either --table or --figures"),
     (["--figures", "x", "--format", "latex"], "figures are pdf, svg or png"),
     (["--table", "means", "--format", "png"], "a table is csv, latex or markdown"),
     (["--figures", "x", "--width", "huge"], "--width"),
     (["--figures", "x", "--layout", "long"], "--layout has no effect with --figures"),
     (["--figures", "x", "-o", "t.tex", "--decimals", "3"], "--decimals, --output have no effect with --figures"),
     (["--table", "means", "--width", "double"], "--width has no effect with --table")],
)
def test_cli_refuses_mixed_or_bad_options_with_status_2(tmp_path, demo_processed, arguments, message):
    result = CliRunner().invoke(main, ["export", str(demo_processed), *arguments])
    assert result.exit_code == 2 and message in result.output


def test_journal_figures_set_every_text_in_8_pt(inputs):
    import matplotlib
    from matplotlib.text import Text
    from plpipe.report.assemble import figure_builders
    from plpipe.report.digest import digest_of_inputs

    style = parse_width("single")
    with matplotlib.rc_context(style.rc()):
        for build in figure_builders(digest_of_inputs(inputs), style):
            figure = build().figure
            figure.canvas.draw()
            sizes = {t.get_fontsize() for t in figure.findobj(Text) if t.get_text() and t.get_visible()}
            assert sizes == {8.0}, (figure, sizes)
            assert figure.get_size_inches()[0] == SINGLE_COLUMN_IN
