"""One drawing into SVG and PDF: the SVG is savefig's byte for byte, the PDF savefig's within half a point."""

from __future__ import annotations

import io
import re
from collections.abc import Callable

import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from plpipe.report.figure_files import save_figure
from plpipe.report.pair_renderer import save_svg_and_pdf

SETTINGS = {"svg.fonttype": "none", "svg.hashsalt": "test", "pdf.compression": 0}  # uncompressed: PDFs compared token by token
PDF_POSITION_TOL_PT = 0.5  # [pt] text placed from the SVG renderer's metrics: hundredths of a point, 0.4 for a math label
PDF_TOKEN = re.compile(rb"-?\d+\.\d*|-?\.\d+|-?\d+|[^\s\d.-]+|[.-]")
STREAM = re.compile(rb"stream\n(.*?)\nendstream", re.DOTALL)  # what is drawn (page, glyphs, images); not lengths or offsets


def _plain() -> Figure:
    figure = Figure(figsize=(6.0, 3.0), dpi=100)
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    t = np.linspace(0.0, 10.0, 400)
    ax.plot(t, np.sin(t), label="sine", lw=0.8)
    ax.fill_between(t, np.sin(t) - 0.1, np.sin(t) + 0.1, alpha=0.3, label="band")
    ax.plot(t[::40], np.cos(t[::40]), "o", ms=3, label="markers")
    ax.set(xlabel="time $t$ [s]", ylabel="y [mm]", title="plain artists")
    ax.legend(loc="upper right")
    return figure


def _mixed() -> Figure:
    figure = Figure(figsize=(6.0, 4.0), dpi=100)
    FigureCanvasAgg(figure)
    left, right = figure.subplots(1, 2)
    rng = np.random.default_rng(0)
    left.scatter(rng.normal(size=50), rng.normal(size=50), s=np.linspace(5, 40, 50), c=np.linspace(0, 1, 50))
    left.plot(rng.normal(size=2000).cumsum(), rasterized=True)  # drawn by Agg inside both vector files
    left.text(0.5, 0.5, "rotated", rotation=30, transform=left.transAxes)
    left.annotate("peak", (0.2, 0.8), xytext=(0.6, 0.9), xycoords="axes fraction", arrowprops={"arrowstyle": "->"})
    right.imshow(rng.random((8, 8)))
    right.bar([1, 2, 3], [3, 1, 2], hatch="//")
    right.set_title(r"$\sigma_x^2 = \int f\,dt$")
    return figure


BUILDERS: list[Callable[[], Figure]] = [_plain, _mixed]


def _savefig(figure: Figure, fmt: str) -> bytes:
    buffer = io.BytesIO()
    with matplotlib.rc_context(SETTINGS):
        figure.savefig(buffer, format=fmt, metadata={"Date": None} if fmt == "svg" else {"CreationDate": None})
    return buffer.getvalue()


def _paired(figure: Figure) -> tuple[bytes, bytes]:
    svg, pdf = io.StringIO(), io.BytesIO()
    with matplotlib.rc_context(SETTINGS):
        save_svg_and_pdf(figure, svg, pdf)
    return svg.getvalue().encode("utf-8"), pdf.getvalue()


def _tokens(pdf: bytes) -> list[bytes]:
    return [token for stream in STREAM.findall(pdf) for token in PDF_TOKEN.findall(stream)]


def _number(token: bytes) -> float | None:
    try:
        return float(token)
    except ValueError:
        return None


def assert_same_pdf_layout(ours: bytes, reference: bytes) -> None:
    """In every stream, every operator, name and string the same, in the same order; every number within PDF_POSITION_TOL_PT."""
    mine, theirs = _tokens(ours), _tokens(reference)
    assert len(mine) == len(theirs) > 1000
    for a, b in zip(mine, theirs):
        x, y = _number(a), _number(b)
        if x is None or y is None:
            assert a == b
        else:
            assert x == pytest.approx(y, abs=PDF_POSITION_TOL_PT)


@pytest.mark.parametrize("build", BUILDERS, ids=lambda b: b.__name__.strip("_"))
def test_svg_is_savefigs_byte_for_byte(build):
    assert _paired(build())[0] == _savefig(build(), "svg")


@pytest.mark.parametrize("build", BUILDERS, ids=lambda b: b.__name__.strip("_"))
def test_pdf_has_savefigs_content_and_layout_within_tolerance(build):
    assert_same_pdf_layout(_paired(build())[1], _savefig(build(), "pdf"))


def test_the_layout_check_sees_a_moved_label():
    moved = _plain()
    moved.axes[0].set_xlabel("time $t$ [s]", labelpad=3.0)
    with pytest.raises(AssertionError):
        assert_same_pdf_layout(_paired(moved)[1], _savefig(_plain(), "pdf"))


def test_rasterised_artists_are_images_in_both_files():
    svg, pdf = _paired(_mixed())
    assert svg.count(b"<image ") == 2  # the rasterised line and imshow
    assert pdf.count(b"/Subtype /Image") == _savefig(_mixed(), "pdf").count(b"/Subtype /Image") >= 2


def test_figure_dpi_is_restored_and_a_drawing_error_surfaces(monkeypatch):
    figure = _plain()
    save_svg_and_pdf(figure, io.StringIO(), io.BytesIO())
    assert figure.dpi == 100
    monkeypatch.setattr(figure.axes[0], "draw", lambda renderer: (_ for _ in ()).throw(RuntimeError("broken artist")))
    with pytest.raises(RuntimeError, match="broken artist"):
        save_svg_and_pdf(figure, io.StringIO(), io.BytesIO())
    assert figure.dpi == 100


def test_save_figure_writes_the_paired_files(tmp_path):
    saved = save_figure(_plain(), "plain", tmp_path)
    reference = io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "plpipe"}):
        _plain().savefig(reference, format="svg", metadata={"Date": None})
    assert saved.svg_path.read_bytes() == reference.getvalue()
    assert saved.pdf_path.read_bytes().startswith(b"%PDF-") and saved.pdf_path.read_bytes().rstrip().endswith(b"%%EOF")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.pdf", "plain.svg"]  # no temporary file left
