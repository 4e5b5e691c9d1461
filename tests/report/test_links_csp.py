"""Links the reports write are percent-encoded relative URLs; every page carries a Content-Security-Policy."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path
from urllib.parse import urljoin, urlsplit

import pytest
from plpipe.report.pages import CONTENT_SECURITY_POLICY, relative_url
from plpipe.report.index import write_index

from tests.helpers.html_tree import parse

HOSTILE_NAMES = (
    "javascript:alert(document.domain)",
    "a#b",
    "100%",
    "50%2Fx",
    "back\\slash",
    "q?x=1&y=2",
    "space name",
    "ünï-çødé",
    "plain-name",
)
CSP_META = '<meta http-equiv="Content-Security-Policy" content="{{ content_security_policy }}">'


@pytest.mark.parametrize(
    ("segments", "url"),
    [
        (("javascript:alert(document.domain)", "report.html"), "javascript%3Aalert%28document.domain%29/report.html"),
        (("a#b", "report.html"), "a%23b/report.html"),
        (("100%",), "100%25"),
        (("back\\slash", "x"), "back%5Cslash/x"),
        (("a/b",), "a%2Fb"),
        (("q?x=1",), "q%3Fx%3D1"),
        (("plain-name_1.0~",), "plain-name_1.0~"),
    ],
)
def test_relative_url_encodes_every_segment(segments, url):
    assert relative_url(*segments) == url


def summary(root: Path, names: tuple[str, ...]) -> dict:
    """A batch summary with one good experiment per name (its report.html written under root/reports)."""
    check = {"verdict": "passed", "passed": True, "reasons": [], "warnings": [], "suspects": [], "true_range_m": [0.048, 0.049],
             "systems": {"mle": {"mean_y_before_m": 0.0485, "mean_y_after_m": 0.0486, "inside_before": True, "inside_after": True}}}
    results = []
    for name in names:
        report = root / "reports" / name / "report.html"
        report.parent.mkdir(parents=True)
        report.write_text(f"<title>{name}</title>", encoding="utf-8")
        results.append({"experiment": name, "folder": f"raw/{name}", "status": "ok", "error": None, "check": check, "report": str(report)})
    return {"raw_root": "raw", "finished_utc": "2026-12-18T00:00:00+00:00", "seconds": 1.0,
            "experiments": len(results), "failed": 0, "checks_failed": 0, "results": results,
            "verdicts": {"inconsistent": 0, "incomplete": 0, "failed": 0, "passed": len(results)}}


@pytest.fixture
def index(tmp_path) -> Path:
    return write_index(summary(tmp_path, HOSTILE_NAMES), tmp_path / "reports")


def test_index_links_resolve_to_each_report_and_nothing_else(index):
    links = [a.attrs["href"] for a in parse(index.read_text(encoding="utf-8")).find_all("a")]
    assert len(links) == len(HOSTILE_NAMES)
    for name, href in zip(HOSTILE_NAMES, links):
        parts = urlsplit(href)
        assert (parts.scheme, parts.netloc, parts.query, parts.fragment) == ("", "", "", "")  # a plain relative path
        assert urljoin(index.as_uri(), href) == (index.parent / name / "report.html").as_uri()


def test_every_template_sets_the_policy_before_any_style():
    folder = resources.files("plpipe.report").joinpath("templates")
    pages = [entry for entry in folder.iterdir() if entry.name.endswith(".html")]
    assert {p.name for p in pages} >= {"index.html", "report.html", "design.html"}
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert text.count(CSP_META) == 1, page.name
        assert text.index(CSP_META) < text.index("<style"), page.name


@pytest.mark.parametrize("page", ["index", "report"])
def test_rendered_pages_carry_the_policy_and_no_script(page, index, rendered):
    text = index.read_text(encoding="utf-8") if page == "index" else rendered[2]
    tree = parse(text)
    metas = tree.find_all("meta", **{"http-equiv": "Content-Security-Policy"})
    assert [m.attrs["content"] for m in metas] == [CONTENT_SECURITY_POLICY]
    assert not tree.find_all("script") and not re.search(r"\son[a-z]+=", text)
    assert "default-src 'none'" in CONTENT_SECURITY_POLICY and "script-src" not in CONTENT_SECURITY_POLICY


def test_writing_the_index_does_not_import_matplotlib():
    """The batch writes index.html after every run, no-op reruns included: the page code must not pull in the drawing code."""
    import subprocess
    import sys

    code = "import sys, plpipe.report.index; print('matplotlib' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
