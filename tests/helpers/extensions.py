"""Making a compiled extension look as if it had not been built."""

import sys

import plpipe.core


def not_installed(monkeypatch, name: str) -> None:
    """Within the test, importing ``plpipe.core.<name>`` fails as it does when the extension was not built."""
    monkeypatch.setitem(sys.modules, f"plpipe.core.{name}", None)
    monkeypatch.delattr(plpipe.core, name, raising=False)
