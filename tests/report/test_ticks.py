"""Plain-text log-axis labels: same ticks and numbers as matplotlib's mathtext labels."""

from __future__ import annotations

import io

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.ticker import LogFormatterSciNotation
from plpipe.report.ticks import PlainLogFormatter, plain_label, plain_log_labels


@pytest.mark.parametrize(
    ("mathtext", "plain"),
    [
        (r"$\mathdefault{10^{-2}}$", "10⁻²"),
        (r"$\mathdefault{10^{0}}$", "10⁰"),
        (r"$\mathdefault{10^{16}}$", "10¹⁶"),
        (r"$\mathdefault{-10^{3}}$", "-10³"),
        (r"$\mathdefault{2\times10^{-3}}$", "2×10⁻³"),
        (r"$\mathdefault{0.5}$", "0.5"),
        ("", ""),
        ("1.5", "1.5"),
    ],
)
def test_plain_label(mathtext, plain):
    assert plain_label(mathtext) == plain


@pytest.mark.parametrize("limits", [(1e-3, 1e7), (0.2, 30.0), (2.0, 7.0)])
def test_same_ticks_labelled_as_matplotlib(limits):
    """Major and minor labels are matplotlib's own (empty where it leaves a tick unlabelled), as plain text."""
    figure = Figure()
    ax = figure.subplots()
    ax.semilogy([1, 2], limits)
    ax.set_ylim(*limits)
    reference = {which: [t.get_text() for t in ax.yaxis.get_ticklabels(which=which)] for which in ("major", "minor")}
    assert isinstance(ax.yaxis.get_major_formatter(), LogFormatterSciNotation)
    plain_log_labels(ax.yaxis)
    assert isinstance(ax.yaxis.get_major_formatter(), PlainLogFormatter)
    for which, texts in reference.items():
        labels = [t.get_text() for t in ax.yaxis.get_ticklabels(which=which)]
        assert labels == [plain_label(text) for text in texts]
        assert not any("$" in label for label in labels)
    assert any(reference["major"])


def test_svg_of_a_log_axis_holds_no_mathtext():
    figure = Figure()
    ax = figure.subplots()
    ax.semilogy(np.arange(1, 5), [1e-2, 1.0, 1e2, 1e4])
    plain_log_labels(ax.yaxis)
    buffer = io.StringIO()
    figure.savefig(buffer, format="svg")
    assert "mathdefault" not in buffer.getvalue() and "10⁻²" in buffer.getvalue()
