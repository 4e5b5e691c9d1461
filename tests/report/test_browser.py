"""The report in a real browser: headless Chromium takes a screenshot and dumps the DOM.

Chromium comes from Debian's ``chromium`` package (``.ci/run`` installs it).
Without it the test fails when ``CI`` is set and is skipped otherwise.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from markupsafe import escape
from matplotlib.image import imread
from plpipe.report.html import render_report
from plpipe.report.pages import CONTENT_SECURITY_POLICY
from plpipe.report.layout import FIGURE_NAMES

from tests.helpers.html_tree import parse
from tests.helpers.tools import required_tool

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")
WINDOW = "--window-size=1400,3000"
TIMEOUT_S = 120  # a cold start on a busy machine
PASS_GREEN = (0x1B, 0x7F, 0x3B)  # --pass in report.css: the PASSED badge


def chromium() -> Path:
    """The browser, or fail (CI) / skip (elsewhere) with the reason."""
    return CHROMIUM if CHROMIUM.is_file() else Path(required_tool("chromium", "apt-get install -y chromium"))


def run_chromium(browser: Path, profile: Path, *arguments: str) -> subprocess.CompletedProcess:
    command = [str(browser), *FLAGS, f"--user-data-dir={profile}", *arguments]
    result = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    return result


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> tuple[Path, Path]:
    """(browser, report.html) of the fixture experiment."""
    from tests.helpers.report_fixtures import build_inputs

    browser = chromium()
    report = render_report(build_inputs(), tmp_path_factory.mktemp("browser-report"))
    return browser, report


def test_screenshot_shows_a_styled_page_with_figures(page, tmp_path):
    browser, report = page
    shot = tmp_path / "report.png"
    run_chromium(browser, tmp_path / "profile", f"--screenshot={shot}", WINDOW, report.as_uri())
    assert shot.stat().st_size > 50_000  # bytes: a blank page compresses to a few kB
    pixels = np.round(imread(shot)[..., :3] * 255).astype(np.uint32)
    assert pixels.shape[:2] == (3000, 1400)
    packed = (pixels[..., 0] << 16) | (pixels[..., 1] << 8) | pixels[..., 2]  # one integer per RGB colour
    colours, counts = np.unique(packed, return_counts=True)
    assert len(colours) > 50  # text, tables, plot lines, bands
    assert counts.max() < 0.8 * counts.sum()  # no single colour fills the page
    assert (PASS_GREEN[0] << 16 | PASS_GREEN[1] << 8 | PASS_GREEN[2]) in colours  # the verdict badge, styled by the CSS


def test_dom_holds_the_verdict_table_iii_and_inline_figures(page, tmp_path):
    browser, report = page
    dom = run_chromium(browser, tmp_path / "profile", "--dump-dom", report.as_uri()).stdout
    tree = parse(dom)
    verdict = tree.by_id("verdict")
    assert verdict.attrs["class"] == "verdict passed" and "PASSED" in verdict.text()
    rows = {row[0]: row[1:] for row in tree.by_id("table-iii").rows()[2:]}
    assert [rows[name][0] for name in ("manipulator", "pl1", "pl2", "MLE")] == ["50.00", "48.40", "48.61", "49.03"]
    assert rows["True value range"] == ["48.35 ~ 48.95", "48.35 ~ 48.95"]
    for name in FIGURE_NAMES:
        figure = tree.by_id(f"fig-{name}")
        inline_images = [i for i in figure.find_all("img") if i.attrs.get("src", "").startswith("data:")]
        assert figure.find_all("svg") or inline_images
    assert not tree.find_all("script")


@pytest.mark.parametrize(("ci", "outcome"), [("1", pytest.fail.Exception), (None, pytest.skip.Exception)])
def test_missing_chromium_fails_on_ci_and_skips_elsewhere(monkeypatch, tmp_path, ci, outcome):
    monkeypatch.setattr(f"{__name__}.CHROMIUM", tmp_path / "no-chromium")
    monkeypatch.setattr(shutil, "which", lambda name: None)
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    with pytest.raises(outcome, match="chromium not found"):
        chromium()


HARNESS = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>harness</title></head><body><pre id="out"></pre>
<iframe id="index" src="{index}"></iframe><iframe id="target"></iframe><iframe id="injected" src="{injected}"></iframe>
<script>
const index = document.getElementById("index"), target = document.getElementById("target"), seen = [];
function visit(links, i) {{
  if (i === links.length) {{
    const injected = document.getElementById("injected").contentDocument.title;
    document.getElementById("out").textContent = JSON.stringify({{seen: seen, injected: injected}});
    return;
  }}
  target.onload = () => {{ seen.push([links[i].protocol, links[i].href, target.contentDocument.title]); visit(links, i + 1); }};
  target.src = links[i].href;
}}
window.onload = () => visit(Array.from(index.contentDocument.querySelectorAll("a")), 0);
</script></body></html>
"""


def test_index_links_open_their_reports_and_the_policy_blocks_script(tmp_path):
    """Chromium follows every index link (hostile folder names) to its report; a script added to the index does not run."""
    from plpipe.report.index import write_index

    from tests.report.test_links_csp import HOSTILE_NAMES, summary

    browser = chromium()
    index = write_index(summary(tmp_path, HOSTILE_NAMES), tmp_path / "reports")
    injected = index.with_name("injected.html")
    script = '<script>document.title = "script ran";</script>'
    injected.write_text(index.read_text(encoding="utf-8").replace("<main>", f"<main>{script}"), encoding="utf-8")
    harness = tmp_path / "harness.html"
    harness.write_text(HARNESS.format(index=index.as_uri(), injected=injected.as_uri()), encoding="utf-8")
    flags = ("--allow-file-access-from-files", "--virtual-time-budget=20000", "--dump-dom")
    dom = run_chromium(browser, tmp_path / "profile", *flags, harness.as_uri()).stdout
    out = parse(dom).by_id("out").children
    assert out, dom[-2000:]
    result = json.loads(out[0])
    assert [title for _, _, title in result["seen"]] == list(HOSTILE_NAMES)  # each link opened its own report
    for name, (protocol, href, _) in zip(HOSTILE_NAMES, result["seen"]):
        assert protocol == "file:" and href == (index.parent / name / "report.html").as_uri(), name
    assert script in injected.read_text(encoding="utf-8") and result["injected"].startswith("plpipe batch")  # blocked by the policy


PROBE = (  # appended to a copy of the page: the test's own script writes the page's width into the DOM
    "<script>document.documentElement.setAttribute('data-scroll-width', "
    "String(document.scrollingElement.scrollWidth));</script>"
)
POLICY_META = f'<meta http-equiv="Content-Security-Policy" content="{escape(CONTENT_SECURITY_POLICY)}">\n'


def probed_copy(page: str) -> str:
    """The page with the probe, and without its Content-Security-Policy (which would block the probe)."""
    assert POLICY_META in page
    return page.replace(POLICY_META, "").replace("</body>", PROBE + "</body>")
NARROW_PX = 700  # a laptop's half screen (headless Chromium will not open a window much narrower than 500 px)


@pytest.mark.parametrize("width", [NARROW_PX, 1400])
def test_no_horizontal_overflow_at_narrow_widths(page, tmp_path, width):
    browser, report = page
    probed = tmp_path / "probed.html"
    probed.write_text(probed_copy(report.read_text(encoding="utf-8")), encoding="utf-8")
    dom = run_chromium(browser, tmp_path / "profile", f"--window-size={width},2000", "--dump-dom",
                       probed.as_uri()).stdout
    scroll_width = parse(dom).find_all("html")[0].attrs["data-scroll-width"]
    assert int(scroll_width) <= width


def test_the_overflow_probe_sees_a_page_that_is_too_wide(page, tmp_path):
    """The check above can fail: a fixed 2000 px element makes the page scroll sideways."""
    browser, _ = page
    wide = tmp_path / "wide.html"
    wide.write_text(f"<!DOCTYPE html><html><body><div style='width:2000px'>x</div>{PROBE}</body></html>",
                    encoding="utf-8")
    dom = run_chromium(browser, tmp_path / "profile", f"--window-size={NARROW_PX},800", "--dump-dom",
                       wide.as_uri()).stdout
    assert int(parse(dom).find_all("html")[0].attrs["data-scroll-width"]) > NARROW_PX
