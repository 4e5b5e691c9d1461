"""Fixtures of the report tests (data builders in report_fixtures.py)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from plpipe.report.html import render_report
from plpipe.report.inputs import ReportInputs

from tests.helpers.report_fixtures import build_inputs


@pytest.fixture
def make_inputs() -> Callable[..., ReportInputs]:
    """The builder :func:`build_inputs`."""
    return build_inputs


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[ReportInputs, Path, str]:
    """One rendered fixture report shared by a test module: (inputs, out_dir, html text)."""
    inputs = build_inputs()
    out_dir = tmp_path_factory.mktemp("report")
    report = render_report(inputs, out_dir)
    return inputs, out_dir, report.read_text(encoding="utf-8")
