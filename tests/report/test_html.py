"""The self-contained HTML report: no external reference, escaped metadata, paper tables, figure files."""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import pandas as pd
import pytest
from plpipe.errors import InputError
from plpipe.report import html as html_module
from plpipe.report.layout import FIGURE_NAMES
from plpipe.report.html import page_html, render_report

from tests.helpers.html_tree import parse
from tests.helpers.report_fixtures import UNTRUSTED

URL_ATTRIBUTES = {"src", "href", "xlink:href", "srcset", "action", "formaction", "poster", "data", "background",
                  "cite", "longdesc", "manifest", "ping", "rdf:resource"}
FORBIDDEN_ELEMENTS = {"script", "link", "iframe", "object", "embed", "base", "frame", "audio", "video", "source"}
TABLE_III_MD = (
    "| experiment | system | mean_y_before_mm | mean_y_after_mm | true_lo_mm | true_hi_mm "
    "| inside_before | inside_after |\n"
    "| :--- | :--- | ---: | ---: | ---: | ---: | :---: | :---: |\n"
    "| demo-weaving | manipulator | 50.00 | 48.70 | 48.35 | 48.95 | no | yes |\n"
    "| demo-weaving | pl1 | 48.40 | 48.70 | 48.35 | 48.95 | yes | yes |\n"
    "| demo-weaving | pl2 | 48.61 | 48.70 | 48.35 | 48.95 | yes | yes |\n"
    "| demo-weaving | mle | 49.03 | 48.70 | 48.35 | 48.95 | no | yes |\n"
)
TABLE_II_TEX = (  # the paper's layout: directions as rows, systems as columns
    "% plpipe: Table II, end-effector resolution at the mean pose (demo-weaving).\n"
    "% Needs \\usepackage{booktabs} in the preamble.\n"
    "\\begin{tabular}{lrrrr}\n\\toprule\n"
    "Resolution & manipulator & pl1 & pl2 & MLE \\\\\n\\midrule\n"
    "$x$ direction [mm] & $6.01 \\times 10^{-3}$ & $4.10 \\times 10^{-3}$ & $4.60 \\times 10^{-3}$ & $3.43 \\times 10^{-3}$ \\\\\n"
    "$y$ direction [mm] & $9.83 \\times 10^{-3}$ & $7.20 \\times 10^{-3}$ & $8.10 \\times 10^{-3}$ & $5.66 \\times 10^{-3}$ \\\\\n"
    "\\midrule\n$R_x$ & 1.000 & 0.682 & 0.765 & 0.571 \\\\\n$R_y$ & 1.000 & 0.732 & 0.824 & 0.576 \\\\\n"
    "\\bottomrule\n\\end{tabular}\n"
)


def test_no_external_reference_nor_script(rendered):
    _, _, html = rendered
    tree = parse(html)
    for element in tree.iter():
        assert element.tag not in FORBIDDEN_ELEMENTS, f"<{element.tag}> in the page"
        for name, value in element.attrs.items():
            assert not name.startswith("on"), f"event handler {name} on <{element.tag}>"
            if name in URL_ATTRIBUTES:
                assert value.startswith(("#", "data:")), f"{name}={value!r} on <{element.tag}>"
            elif value and "://" in value:
                assert name.startswith("xmlns"), f"{name}={value!r} on <{element.tag}>"
    for url in re.findall(r"url\(\s*['\"]?([^)'\"]*)", html):
        assert url.startswith(("#", "data:")), url
    assert "@import" not in html


def test_untrusted_metadata_is_escaped(rendered):
    _, _, html = rendered
    assert UNTRUSTED not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert parse(html).by_id("experiment-description").text() == f"weaving {UNTRUSTED} & co"


@pytest.mark.parametrize(
    "hostile",
    ['"><img src=x onerror=alert(1)>', "{{ 7 * 7 }} {% raw %}", "</title><script>x()</script>", "a & b < c > d ' \""],
)
def test_any_metadata_text_comes_back_verbatim(make_inputs, hostile):
    inputs = make_inputs(samples=60, metadata={"id": hostile, "description": hostile, "date": hostile})
    tree = parse(page_html(inputs, [], None))
    for element_id in ("experiment-id", "experiment-description", "experiment-date"):
        assert tree.by_id(element_id).text() == " ".join(hostile.split())
    assert not tree.find_all("script") and not tree.find_all("img")
    assert all(not name.startswith("on") for e in tree.iter() for name in e.attrs)


def test_verdict_comes_first_and_says_passed(rendered):
    _, _, html = rendered
    tree = parse(html)
    verdict = tree.by_id("verdict")
    assert verdict.attrs["class"] == "verdict passed" and verdict.attrs["data-passed"] == "true"
    assert "PASSED" in verdict.text() and "48.35 – 48.95 mm" in verdict.text()
    assert "manipulator, MLE outside" in verdict.text()  # before removal, as Table III
    sections = [e.attrs["id"] for e in tree.find_all("section")]
    assert sections[0] == "verdict"
    assert html.index('id="provenance"') > html.index('id="rls"') > html.index('id="figures"')


def test_table_iii_prints_the_paper_numbers(rendered):
    _, _, html = rendered
    rows = parse(html).by_id("table-iii").rows()
    body = {row[0]: row[1:] for row in rows[2:]}
    assert body["manipulator"][:2] == ["50.00", "outside"] and body["manipulator"][4:6] == ["48.70", "inside"]
    assert body["pl1"][:2] == ["48.40", "inside"] and body["pl2"][:2] == ["48.61", "inside"]
    assert body["MLE"][:2] == ["49.03", "outside"] and body["MLE"][4] == "48.70"
    assert body["manipulator"][2:4] == ["25.0", "1.050"]  # share inside [%], RMS outside [mm]
    assert body["True value range"] == ["48.35 ~ 48.95", "48.35 ~ 48.95"]
    assert list(body) == ["manipulator", "pl1", "pl2", "MLE", "True value range"]


def test_table_ii_prints_three_significant_digits_and_ratios(rendered):
    _, _, html = rendered
    table = parse(html).by_id("table-ii")
    rows = {row[0]: row[1:] for row in table.rows()[1:]}
    assert rows["manipulator"] == ["6.01 × 10 -3", "9.83 × 10 -3", "1.000", "1.000"]
    assert rows["MLE"] == ["3.43 × 10 -3", "5.66 × 10 -3", "0.571", "0.576"]  # Table II, Eq. 27-28
    assert "x = 444.00 mm, y = 48.70 mm" in table.text()


def test_every_figure_is_inline_svg_and_on_disk_as_svg_and_pdf(rendered):
    _, out_dir, html = rendered
    tree = parse(html)
    shown = tree.by_id("figures").find_all("figure")
    assert [f.attrs["id"] for f in shown] == [f"fig-{name}" for name in FIGURE_NAMES]
    for figure, name in zip(shown, FIGURE_NAMES):
        assert len(figure.find_all("svg")) == 1 and figure.find_all("figcaption")
        svg = out_dir / "figures" / f"{name}.svg"
        pdf = out_dir / "figures" / f"{name}.pdf"
        assert ET.parse(svg).getroot().tag == "{http://www.w3.org/2000/svg}svg"
        assert pdf.read_bytes().startswith(b"%PDF-")
    caption = tree.by_id("fig-xy_path_ellipses").find_all("figcaption")[0].text()
    assert re.search(r"magnified \d+ times", caption)


def test_ids_are_unique_across_inline_figures(rendered):
    _, _, html = rendered
    ids = Counter(e.attrs["id"] for e in parse(html).iter() if e.attrs.get("id"))
    assert [i for i, n in ids.items() if n > 1] == []


def test_table_files_hold_the_exact_paper_tables(rendered):
    _, out_dir, _ = rendered
    tables = out_dir / "tables"
    assert (tables / "table3_means.md").read_text(encoding="utf-8") == TABLE_III_MD
    tex = (tables / "table2_resolution.tex").read_text(encoding="utf-8")
    assert tex == TABLE_II_TEX
    csv = pd.read_csv(tables / "table3_means.csv", float_precision="round_trip")
    assert csv["mean_y_before_mm"].tolist() == [0.05 * 1e3, 0.0484 * 1e3, 0.04861 * 1e3, 0.04903 * 1e3]
    truth = pd.read_csv(tables / "truth_errors.csv", float_precision="round_trip").set_index("system")
    assert truth.loc["manipulator", "mean_ey_before_um"] == pytest.approx(1300.0, abs=1.0)
    assert truth.loc["mle", "rms_after_um"] == pytest.approx(5.0 * 2**0.5, rel=0.1)  # 5 um noise in x and y


def test_truth_section_shows_the_errors(rendered):
    _, _, html = rendered
    rows = {row[0]: row[1:] for row in parse(html).by_id("truth").rows()[2:]}
    assert list(rows) == ["manipulator", "pl1", "pl2", "MLE"]
    assert rows["manipulator"][1] == "1300.0" and rows["pl1"][1] == "-300.0"  # mean e_y before [um]


def test_provenance_is_at_the_bottom_with_full_precision_lambda(rendered):
    _, _, html = rendered
    provenance = parse(html).by_id("provenance")
    entries = {row[0]: row[1] for row in provenance.rows() if len(row) == 2}
    assert entries["lambda"] == "0.999999" and entries["config_hash"] == "c0ffee" * 4
    assert entries["mode"] == "joint" and entries["plpipe_version"] == "0.1.0"
    assert ["raw/demo/log.csv", "ab" * 32, "123456"] in provenance.rows()


def test_rls_diagnostics_are_a_table_per_unknown_with_warnings_as_sentences(rendered):
    inputs, _, html = rendered
    tree = parse(html)
    assert "Weak excitation along pl1_bias3 & pl2_bias3." in tree.by_id("rls-warnings").text()
    rows = tree.by_id("rls-unknowns").rows()
    assert rows[0] == ["Unknown", "Final bias [mrad]", "Settled after [s]", "Prior variance [rad 2 ]",
                       "Final variance [rad 2 ]"]
    seconds = format(inputs.positions["t"][400] - inputs.positions["t"][0], ".2f")
    final = format(inputs.bias["manipulator_bias1"][-1] * 1e3, ".4f")  # [mrad]: 1e-4 rad settling to 99.3 %
    assert final == "0.0993" and rows[1] == ["manipulator Δθ1", final, seconds, "0.15", "n/a"]  # no final variance
    assert rows[9] == ["pl2 Δθ3", "0.0000", "0.00", "1e-10", "n/a"]
    section = tree.by_id("rls").text()
    assert "Weak excitation along pl1_bias3 & pl2_bias3." in tree.by_id("rls-warning-list").text()
    assert "trace_theta" not in section and "settled_after" not in section  # no dump of snake_case keys


@pytest.mark.parametrize(
    ("diagnostics", "expected"),
    [
        ({}, "The RLS stage reported no diagnostics."),
        ({"windup": True, "warnings": "one <b>plain</b> string"}, "Wind-up flagged by the RLS stage"),
        ({"odd": [[1, 2], None, {"a": None}], "labels": "x"}, "The RLS stage reported no diagnostics."),
        ({"forgetting_factor": 0.5, "warnings": []}, "The bias stage raised no warning."),
    ],
)
def test_any_diagnostics_render(make_inputs, diagnostics, expected):
    html = page_html(make_inputs(samples=60, diagnostics=diagnostics), [], None)
    assert expected in parse(html).text()
    assert "<b>" not in html


def test_failed_check_names_the_estimates_outside(make_inputs):
    html = page_html(make_inputs(samples=60, passed=False), [], None)
    verdict = parse(html).by_id("verdict")
    assert verdict.attrs["class"] == "verdict failed" and "FAILED" in verdict.text()
    assert "After bias removal, pl1 lies outside the true range" in verdict.text()
    assert "the mean y of pl1, 48.300 mm, lies outside" in verdict.text()  # the reasons of check.json
    assert verdict.attrs["data-verdict"] == "failed"


def test_inconsistent_check_shows_its_reasons_and_pairwise_table(make_inputs):
    inputs = make_inputs(samples=60)
    check = {**inputs.check, "verdict": "inconsistent", "passed": False, "reasons": ["pl2 and pl1 disagree by 5.6 mm."],
             "warnings": ["RLS: weakly excited", "coverage: pl.csv has 1 gap(s)"]}
    check["consistency"] = {**check["consistency"], "suspects": ["pl2"]}
    html = page_html(dataclasses.replace(inputs, check=check), [], None)
    verdict = parse(html).by_id("verdict")
    assert verdict.attrs["class"] == "verdict failed" and verdict.attrs["data-verdict"] == "inconsistent"
    assert "INCONSISTENT" in verdict.text() and "pl2 and pl1 disagree by 5.6 mm." in verdict.text()
    assert "suspect by leave-one-out: pl2" in verdict.text()
    assert "coverage: pl.csv has 1 gap(s)" in verdict.text() and "weakly excited" not in verdict.text()  # RLS: its own section
    table = parse(html).by_id("consistency")
    assert table.text().count("manipulator") == 2 and "0.041" in table.text()  # hypot(0.010, 0.040) mm


def test_outputs_of_an_earlier_run_with_truth_are_removed(make_inputs, tmp_path):
    for stale in ("figures/truth_errors.svg", "figures/truth_errors.pdf", "tables/truth_errors.md"):
        (tmp_path / stale).parent.mkdir(exist_ok=True)
        (tmp_path / stale).write_text("from an earlier run with truth", encoding="utf-8")
    (tmp_path / "figures" / "my_notes.svg").write_text("not ours", encoding="utf-8")
    inputs = make_inputs(samples=60, truth=False)
    html = render_report(dataclasses.replace(inputs, check={**inputs.check, "resolution": None}), tmp_path).read_text(
        encoding="utf-8"
    )
    assert not list(tmp_path.glob("*/truth_errors.*"))
    assert 'id="truth"' not in html and 'id="fig-truth_errors"' not in html
    assert "no resolution analysis" in parse(html).by_id("table-ii").text()
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(
        [f"{n}.{s}" for n in FIGURE_NAMES[:-1] for s in ("pdf", "svg")] + ["my_notes.svg"]
    )


def test_two_million_samples_give_a_bounded_page(make_inputs, tmp_path):
    inputs = make_inputs(samples=2_000_000, systems=("manipulator", "pl1"))
    report = render_report(inputs, tmp_path)
    assert report.stat().st_size < 2_500_000  # bytes: the envelopes, not the samples
    for name in FIGURE_NAMES:
        assert (tmp_path / "figures" / f"{name}.svg").stat().st_size < 1_000_000
    assert "min/max envelope of 1000 time buckets" in report.read_text(encoding="utf-8")


@pytest.mark.parametrize("truth", [True, False])
def test_the_worker_process_changes_no_byte(make_inputs, tmp_path, truth):
    """Half the figures drawn in a forked worker or all here: the same files, byte for byte."""
    inputs = make_inputs(samples=3000, truth=truth)
    files = {}
    for parallel in (True, False):
        out_dir = tmp_path / str(parallel)
        render_report(inputs, out_dir, parallel=parallel)
        files[parallel] = {p.relative_to(out_dir): p.read_bytes() for p in sorted(out_dir.rglob("*")) if p.is_file()}
    assert list(files[True]) == list(files[False])
    assert len(files[True]) == 1 + 2 * (len(FIGURE_NAMES) - (not truth)) + 3 * (2 + truth)
    assert files[True] == files[False]


def test_a_failed_report_leaves_no_worker_behind(make_inputs, tmp_path, monkeypatch):
    def failing_tables(*args):
        raise InputError("cannot write tables", where="tables")

    monkeypatch.setattr(html_module, "write_tables", failing_tables)
    with pytest.raises(InputError, match="cannot write tables"):
        render_report(make_inputs(samples=3000), tmp_path)
    with pytest.raises(ChildProcessError):  # no child process at all, not even a zombie
        os.waitpid(-1, os.WNOHANG)


AHEAD = """
import sys
from pathlib import Path
from plpipe.report import html, skeleton
from plpipe.report.digest import as_digest
from plpipe.report.figure_style import REPORT_STYLE
from plpipe.report.inputs import bias_columns_by_system
from tests.helpers.report_fixtures import build_inputs
digest = as_digest(build_inputs(samples=3000))
if sys.argv[2] == "ahead":
    groups = bias_columns_by_system(digest.systems, [c for cs in digest.biases.values() for c in cs])
    layouts = skeleton.forecast(digest.systems, {}, groups, digest.truth is not None)
    assert skeleton.prebuild(REPORT_STYLE, layouts, lambda: False) == len(layouts) == 5
html.render_report(digest, Path(sys.argv[1]), parallel=False)
"""


def test_skeletons_built_ahead_change_no_byte_of_the_first_report(tmp_path):
    """The drawing child builds them (plpipe.report.drawer): each report drawn as the first of a fresh process, with and without."""
    root = Path(__file__).resolve().parents[2]
    files = {}
    for how in ("plain", "ahead"):
        out_dir = tmp_path / how
        subprocess.run([sys.executable, "-c", AHEAD, str(out_dir), how], cwd=root, check=True, timeout=120)
        files[how] = {p.relative_to(out_dir): p.read_bytes() for p in sorted(out_dir.rglob("*")) if p.is_file()}
    assert len(files["plain"]) == 1 + 2 * len(FIGURE_NAMES) + 3 * 3
    assert files["plain"] == files["ahead"]
