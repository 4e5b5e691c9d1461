"""Session-wide test settings; shared builders live in the package tests.helpers."""

import os

from hypothesis import settings

# CI replays the same examples every run (a failure there is reproducible); locally hypothesis explores.
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")
