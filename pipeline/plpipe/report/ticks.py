"""Tick labels of logarithmic axes as plain text.

matplotlib labels a log axis in mathtext (``$\\mathdefault{10^{-2}}$``),
and parsing mathtext costs about 0.1 s per figure and format. The same
labels written with Unicode superscripts (``10⁻²``, ``2×10⁻³``) are plain
text: they render alike in SVG and PDF and stay selectable.
"""

from __future__ import annotations

import re

from matplotlib.axis import Axis
from matplotlib.ticker import LogFormatterSciNotation

LOG_BASE = 10
SUPERSCRIPTS = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
MATHTEXT_LABEL = re.compile(r"\$\\mathdefault\{(.*)\}\$")  # the whole label, as matplotlib's log formatters write it
EXPONENT = re.compile(r"\^\{(-?\d+)\}")


def plain_label(label: str) -> str:
    """A log-axis mathtext label as plain text: ``$\\mathdefault{2\\times10^{-3}}$`` -> ``2×10⁻³``.

    Anything that is not such a label (an empty label, plain text) is returned unchanged.
    """
    match = MATHTEXT_LABEL.fullmatch(label)
    if match is None:
        return label
    body = match.group(1).replace(r"\times", "×")
    return EXPONENT.sub(lambda exponent: exponent.group(1).translate(SUPERSCRIPTS), body)


class PlainLogFormatter(LogFormatterSciNotation):
    """matplotlib's log-axis labels (same ticks labelled, same numbers), as plain text."""

    def __call__(self, x: float, pos: int | None = None) -> str:
        return plain_label(super().__call__(x, pos))


def plain_log_labels(axis: Axis) -> None:
    """Label a base-10 log axis in plain text, major and minor ticks as matplotlib's defaults do."""
    axis.set_major_formatter(PlainLogFormatter(LOG_BASE))
    axis.set_minor_formatter(PlainLogFormatter(LOG_BASE, labelOnlyBase=False))
