"""Session-wide test settings; shared builders live in the package tests.helpers."""

import os
import shutil
import tempfile

from hypothesis import settings

# The memo of validated documents (plpipe.io.validated) of this session, in a folder of its own: tests (and the
# commands they start) never read or write the user's cache. A test of the memo sets its own folder.
_CACHE = tempfile.mkdtemp(prefix="plpipe-test-cache-")
os.environ.setdefault("PLPIPE_CACHE_DIR", _CACHE)


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_CACHE, ignore_errors=True)


# CI replays the same examples every run (a failure there is reproducible); locally hypothesis explores.
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")
