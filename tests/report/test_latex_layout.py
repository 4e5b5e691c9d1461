"""Table III and Table II in the paper's LaTeX layout: exact text, column groups, and pdflatex compiles them.

pdflatex comes from Debian's texlive-latex-base and texlive-latex-recommended (``.ci/run`` installs
them); without it the compile test fails when ``CI`` is set and is skipped otherwise.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.errors import InputError
from plpipe.report.export import TableKind, export_table
from plpipe.report.formatting import TableFormat
from plpipe.report.latex_layout import Layout, means_latex
from plpipe.report.tables import means_table

from tests.helpers.report_fixtures import check_dict
from tests.helpers.tools import required_tool

TABLE_III = (  # the paper's Table III with its own numbers (fixture check of the paper's values)
    "% plpipe: Table III, mean y before and after bias removal (exp-a).\n"
    "% Needs \\usepackage{booktabs} in the preamble.\n"
    "\\begin{tabular}{lrr}\n"
    "\\toprule\n"
    " & Before removal [mm] & After removal [mm] \\\\\n"
    "\\midrule\n"
    "manipulator & 50.00 & 48.70 \\\\\n"
    "pl1 & 48.40 & 48.70 \\\\\n"
    "pl2 & 48.61 & 48.70 \\\\\n"
    "MLE & 49.03 & 48.70 \\\\\n"
    "\\midrule\n"
    "True value range & 48.35 $\\sim$ 48.95 & 48.35 $\\sim$ 48.95 \\\\\n"
    "\\bottomrule\n"
    "\\end{tabular}\n"
)
DOCUMENT = "\\documentclass{{article}}\n\\usepackage{{booktabs}}\n\\begin{{document}}\n{body}\n\\end{{document}}\n"


def test_table_iii_reads_as_the_paper():
    assert export_table([check_dict("exp-a", 10, (0.0, 1.0))], TableKind.MEANS, TableFormat.LATEX) == TABLE_III


def test_several_experiments_become_column_groups_and_a_missing_system_a_dash():
    second = check_dict("run_2", 10, (0.0, 1.0), passed=False)
    del second["systems"]["pl2"]
    text = means_latex(means_table([check_dict("exp-a", 10, (0.0, 1.0)), second]), 2, {"pl1": "PL 1"})
    lines = text.splitlines()
    assert lines[2] == "\\begin{tabular}{lrrrr}"
    assert lines[4] == " & \\multicolumn{2}{c}{exp-a} & \\multicolumn{2}{c}{run\\_2} \\\\"
    assert lines[5] == "\\cmidrule(lr){2-3} \\cmidrule(lr){4-5}"
    assert "PL 1 & 48.40 & 48.70 & 48.40 & 48.30 \\\\" in lines
    assert "pl2 & 48.61 & 48.70 & -- & -- \\\\" in lines
    assert lines[-3].startswith("True value range & 48.35 $\\sim$ 48.95 & 48.35 $\\sim$ 48.95 & 48.35")


def test_table_ii_has_directions_as_rows_and_the_ratios():
    text = export_table([check_dict("exp-a", 10, (0.0, 1.0))], TableKind.RESOLUTION, TableFormat.LATEX)
    assert "Resolution & manipulator & pl1 & pl2 & MLE \\\\\n" in text
    assert "$x$ direction [mm] & $6.01 \\times 10^{-3}$ & $4.10 \\times 10^{-3}$" in text
    assert text.endswith("$R_x$ & 1.000 & 0.682 & 0.765 & 0.571 \\\\\n$R_y$ & 1.000 & 0.732 & 0.824 & 0.576 \\\\\n"
                         "\\bottomrule\n\\end{tabular}\n")  # Eq. 27-28: 0.571 and 0.576


@pytest.mark.parametrize("fmt", [TableFormat.CSV, TableFormat.MARKDOWN])
def test_the_paper_layout_is_latex_only(fmt):
    with pytest.raises(InputError, match="LaTeX only") as caught:
        export_table([check_dict("e", 10, (0.0, 1.0))], TableKind.MEANS, fmt, layout=Layout.PAPER)
    assert caught.value.where == "--layout"


def pdflatex() -> str:
    return required_tool("pdflatex", "apt-get install -y texlive-latex-base texlive-latex-recommended")


def compile_latex(body: str, folder: Path) -> subprocess.CompletedProcess:
    (folder / "table.tex").write_text(DOCUMENT.format(body=body), encoding="utf-8")
    command = [pdflatex(), "-interaction=nonstopmode", "-halt-on-error", "-no-shell-escape", "table.tex"]
    return subprocess.run(command, cwd=folder, capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize("kind", ["means", "resolution"])
@pytest.mark.parametrize("layout", ["paper", "long"])
def test_exported_latex_compiles_with_pdflatex(demo_processed, tmp_path, kind, layout):
    pdflatex()
    exported = CliRunner().invoke(main, ["export", str(demo_processed.parent), str(demo_processed), "--table", kind,
                                         "--format", "latex", "--layout", layout])
    assert exported.exit_code == 0, exported.output
    result = compile_latex(exported.output, tmp_path)
    assert result.returncode == 0, result.stdout[-3000:]
    assert (tmp_path / "table.pdf").read_bytes().startswith(b"%PDF-")


def test_the_compile_check_can_fail(tmp_path):
    """Without booktabs the rules are undefined: pdflatex must say so."""
    pdflatex()
    body = export_table([check_dict("e", 10, (0.0, 1.0))], TableKind.MEANS, TableFormat.LATEX)
    (tmp_path / "table.tex").write_text(DOCUMENT.replace("\\usepackage{{booktabs}}\n", "").format(body=body),
                                        encoding="utf-8")
    command = [pdflatex(), "-interaction=nonstopmode", "-halt-on-error", "table.tex"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode != 0 and "Undefined control sequence" in result.stdout
