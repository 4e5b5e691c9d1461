"""Save a figure once as SVG then PDF (atomically) and keep the SVG for inlining in HTML."""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path

import matplotlib
from matplotlib.figure import Figure

from plpipe.io.atomic import atomic_path, atomic_write_bytes

SVG_METADATA = re.compile(r"<metadata>.*?</metadata>\s*", re.DOTALL)  # RDF block naming external vocabularies


@dataclass(frozen=True)
class SavedFigure:
    """Files of one figure and its SVG element for the page.

    Attributes
    ----------
    name : str
        File stem (``fig9_y_before``).
    svg_element : str
        The ``<svg>...</svg>`` element, without XML prolog or metadata.
    svg_path, pdf_path : Path
        The written files.
    """

    name: str
    svg_element: str
    svg_path: Path
    pdf_path: Path


def inline_svg(svg_text: str) -> str:
    """The ``<svg>`` element of an SVG document, its metadata block removed."""
    return SVG_METADATA.sub("", svg_text[svg_text.index("<svg") :])


def save_figure(figure: Figure, name: str, figures_dir: Path) -> SavedFigure:
    """Write ``figures_dir/<name>.svg`` then ``.pdf``.

    Text stays text in the SVG (smaller, selectable); the SVG ids are salted
    with ``name`` so several figures can share one HTML page. No creation
    date is embedded, so unchanged data give unchanged files.
    """
    figures_dir = Path(figures_dir)
    buffer = io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": name}):
        figure.savefig(buffer, format="svg", metadata={"Date": None})
    svg_path = figures_dir / f"{name}.svg"
    pdf_path = figures_dir / f"{name}.pdf"
    atomic_write_bytes(svg_path, buffer.getvalue())
    with atomic_path(pdf_path) as tmp:
        figure.savefig(tmp, format="pdf", metadata={"CreationDate": None})
    return SavedFigure(name, inline_svg(buffer.getvalue().decode("utf-8")), svg_path, pdf_path)
