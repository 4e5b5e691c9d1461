"""One drawing of a figure into both its SVG and its PDF file.

``savefig`` draws the whole figure once per format: every axis recomputes
its ticks, every label its layout, every line its transformed path. A
report saves six figures as SVG and PDF, and the drawing, not the writing,
is most of its time. :func:`save_svg_and_pdf` walks the figure's artists
once with a :class:`PairRenderer` that measures and decides with matplotlib's
SVG renderer and hands every drawing call to the SVG and to the PDF renderer
(each wrapped, as ``savefig`` wraps it, in matplotlib's mixed-mode renderer,
so rasterised artists work in both). The SVG is byte for byte what
``savefig(format="svg")`` writes; the PDF is laid out from the SVG
renderer's text metrics, which differ from the PDF renderer's own by
hundredths of a point (0.4 pt for the height of a label with mathtext), so
the two files show one layout. savefig's options are not offered (the
report uses none: no tight bounding box, no colour overrides).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import IO, Any

from matplotlib.backends.backend_mixed import MixedModeRenderer
from matplotlib.backends.backend_pdf import PdfFile, RendererPdf
from matplotlib.backends.backend_svg import RendererSVG
from matplotlib.figure import Figure

POINTS_PER_INCH = 72.0  # [pt/in] the unit of both vector formats; the figure is drawn at this dpi
DRAWN_BY_BOTH = (  # renderer calls passed on unchanged to the SVG, then to the PDF renderer
    "open_group", "close_group", "draw_path", "draw_markers", "draw_path_collection", "draw_quad_mesh",
    "draw_gouraud_triangles", "draw_image", "start_rasterizing", "stop_rasterizing", "start_filter", "stop_filter",
)


def _to_both(name: str) -> Callable[..., None]:
    """A renderer method that makes the same call on the SVG renderer, then on the PDF one."""
    def method(self: PairRenderer, *args: Any, **kwargs: Any) -> None:
        getattr(self._svg, name)(*args, **kwargs)
        getattr(self._pdf, name)(*args, **kwargs)

    method.__name__ = name
    return method


class PairRenderer:
    """A renderer that draws into two: the SVG one (first, and asked every question) and the PDF one.

    Parameters
    ----------
    svg, pdf : MixedModeRenderer
        The two renderers, over a canvas of the same size in points.

    Notes
    -----
    Artists ask the renderer for text extents, the canvas size, the
    resolution and its options before they draw: those answers come from the
    SVG renderer (:meth:`__getattr__`). Text is the one call whose
    coordinates depend on the renderer: SVG counts y from the top (its
    ``flipy()`` is True), PDF from the bottom, so the PDF's y is flipped back.
    A graphics context is the PDF renderer's (it holds the state the PDF
    writer compares with; the SVG renderer reads only the common part).
    """

    def __init__(self, svg: MixedModeRenderer, pdf: MixedModeRenderer) -> None:
        self._svg, self._pdf = svg, pdf

    def __getattr__(self, name: str) -> Any:
        return getattr(self._svg, name)

    def new_gc(self) -> Any:
        return self._pdf.new_gc()

    def _pdf_y(self, y: float) -> float:
        """The PDF renderer's y of a point the SVG renderer places at ``y`` (the same while both rasterise)."""
        if self._svg.flipy() == self._pdf.flipy():
            return y
        return self._svg.get_canvas_width_height()[1] - y

    def draw_text(self, gc: Any, x: float, y: float, s: str, prop: Any, angle: float, ismath: Any = False,
                  mtext: Any = None) -> None:
        self._svg.draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)
        self._pdf.draw_text(gc, x, self._pdf_y(y), s, prop, angle, ismath=ismath, mtext=mtext)

    def draw_tex(self, gc: Any, x: float, y: float, s: str, prop: Any, angle: float, *, mtext: Any = None) -> None:
        self._svg.draw_tex(gc, x, y, s, prop, angle, mtext=mtext)
        self._pdf.draw_tex(gc, x, self._pdf_y(y), s, prop, angle, mtext=mtext)


for _name in DRAWN_BY_BOTH:
    setattr(PairRenderer, _name, _to_both(_name))


def save_svg_and_pdf(figure: Figure, svg_stream: IO[str], pdf_target: Any) -> None:
    """Draw ``figure`` once, writing its SVG text to ``svg_stream`` and its PDF to ``pdf_target``.

    Parameters
    ----------
    figure : Figure
        The figure; its dpi is the resolution of rasterised artists, as
        in ``savefig`` (the drawing itself is at 72 dpi, and the figure's dpi
        is restored afterwards).
    svg_stream : text stream
        Receives the SVG document.
    pdf_target : path or binary stream
        Where the PDF goes.

    Both are written under the matplotlib settings in force (``svg.fonttype``,
    ``svg.hashsalt``, ``pdf.compression``...), with no creation date, so
    unchanged data give unchanged files.
    """
    raster_dpi = figure.dpi
    width_in, height_in = figure.get_size_inches()
    figure.dpi = POINTS_PER_INCH  # both backends draw in points, as savefig has them
    pdf_file = PdfFile(pdf_target, metadata={"CreationDate": None})
    try:
        pdf_file.newPage(width_in, height_in)
        svg = MixedModeRenderer(
            figure, width_in, height_in, raster_dpi,
            RendererSVG(width_in * POINTS_PER_INCH, height_in * POINTS_PER_INCH, svg_stream, image_dpi=raster_dpi,
                        metadata={"Date": None}),
        )
        pdf = MixedModeRenderer(figure, width_in, height_in, raster_dpi, RendererPdf(pdf_file, raster_dpi, height_in, width_in))
        figure.draw(PairRenderer(svg, pdf))
        svg.finalize()
        pdf.finalize()
        pdf_file.finalize()
    finally:
        pdf_file.close()
        figure.dpi = raster_dpi
