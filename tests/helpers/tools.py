"""External programs some tests need (Chromium, pdflatex, pdffonts): missing ones fail on CI, skip elsewhere."""

from __future__ import annotations

import os
import shutil

import pytest


def required_tool(name: str, install: str) -> str:
    """Path of program ``name``; without it ``pytest.fail`` when ``CI`` is set, else ``pytest.skip``.

    ``install`` says how to get it (``apt-get install -y poppler-utils``).
    """
    found = shutil.which(name)
    if found is None:
        reason = f"{name} not found ({install})"
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    return found
