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


DEMO = Path(__file__).resolve().parents[2] / "raw" / "demo-weaving"


@pytest.fixture(scope="session")
def demo_processed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``processed/demo-weaving`` of the shipped demo, run once per session (about 3 s)."""
    from click.testing import CliRunner
    from plpipe.cli import main

    root = tmp_path_factory.mktemp("demo-run")
    result = CliRunner().invoke(main, ["run", str(DEMO), "--processed", str(root / "processed"),
                                       "--reports", str(root / "reports")])
    assert result.exit_code == 0, result.output
    return root / "processed" / DEMO.name
