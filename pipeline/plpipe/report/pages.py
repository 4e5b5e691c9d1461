"""The Jinja2 templates of every page plpipe writes (the report and the index), without any drawing code.

Kept apart from :mod:`plpipe.report.html` so that writing the batch index
does not import matplotlib.
"""

from __future__ import annotations

import functools
from urllib.parse import quote

import jinja2

# what a page may load or run: nothing but its own inline CSS and data: images (no script, no request)
CONTENT_SECURITY_POLICY = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'"


@functools.cache
def environment() -> jinja2.Environment:
    """Jinja2 environment of the report templates, autoescaping everything (one per process: it keeps them compiled).

    Every page gets the global ``content_security_policy`` for its meta tag.
    """
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("plpipe.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.globals["content_security_policy"] = CONTENT_SECURITY_POLICY
    return env


def relative_url(*segments: str) -> str:
    """A relative URL of path segments, each percent-encoded.

    No character of a name (``:``, ``/``, ``#``, ``%``, ``?``, ``\\``) can then
    make a scheme (``javascript:``), a query, a fragment or another folder:
    ``relative_url("a:b#c", "report.html") == "a%3Ab%23c/report.html"``.
    """
    return "/".join(quote(segment, safe="") for segment in segments)
