"""The verdict on simulated experiments: a wrong chain is inconsistent and named, a cut log incomplete, reruns repeat it."""

import json
import shutil

import pytest
from click.testing import CliRunner
from plpipe.cli import main
from plpipe.io.schemas import validate
from plpipe.simulate.writer import simulate_experiment

from tests.helpers.builders import base_config, write_experiment

DURATION_S, RATE_HZ = 8.0, 100.0  # [s], [Hz]: short enough for the suite, long enough for the biases to settle


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("verdict") / "clean", seed=0, duration_s=DURATION_S, rate_hz=RATE_HZ)


def edit_config(folder, old, new):
    path = folder / "experiment.toml"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def flip_last_joint_of_pl2(folder):
    edit_config(folder, "direction = [1, 1, -1]", "direction = [1, 1, 1]")  # PL2 counts its last joint downwards


def swap_counts_of_pl1(folder):
    edit_config(folder, '["pl1_1", "pl1_2", "pl1_3"]', '["pl1_1", "pl1_3", "pl1_2"]')


def keep_a_quarter_of_the_pl_log(folder):
    lines = (folder / "pl.csv").read_text().splitlines()
    (folder / "pl.csv").write_text("\n".join(lines[: 1 + (len(lines) - 1) // 4]) + "\n")


def variant(clean, tmp_path, breakage=None):
    folder = tmp_path / (breakage.__name__ if breakage else "same-data")
    shutil.copytree(clean, folder)
    if breakage:
        breakage(folder)
    return folder


def plpipe(tmp_path, command, *args):
    reports = ["--reports", str(tmp_path / "r")] if command == "run" else []  # check takes only the options it uses
    return CliRunner().invoke(main, [command, *args, "--processed", str(tmp_path / "p"), *reports])


@pytest.fixture(scope="module")
def broken_runs(clean, tmp_path_factory):
    """``plpipe run --strict`` once on each broken copy (the report is the slow part): breakage -> (root, folder, result)."""
    runs = {}
    for breakage in (flip_last_joint_of_pl2, swap_counts_of_pl1):
        root = tmp_path_factory.mktemp(breakage.__name__)
        folder = variant(clean, root, breakage)
        runs[breakage] = root, folder, plpipe(root, "run", str(folder), "--strict")
    return runs


def check_json(tmp_path, folder):
    return json.loads((tmp_path / "p" / folder.name / "check.json").read_text())


def test_the_clean_experiment_passes_with_every_pair_consistent(clean, tmp_path):
    folder = variant(clean, tmp_path)
    result = plpipe(tmp_path, "check", str(folder), "--strict")
    assert result.exit_code == 0, result.output
    document = check_json(tmp_path, folder)
    validate(document, "check", folder / "check.json")
    assert document["verdict"] == "passed" and document["passed"] is True and document["reasons"] == []
    consistency = document["consistency"]
    assert [(p["a"], p["b"]) for p in consistency["pairs"]] == [("manipulator", "pl1"), ("manipulator", "pl2"), ("pl1", "pl2")]
    assert all(p["consistent"] for p in consistency["pairs"]) and consistency["suspects"] == []
    assert all(max(p["rms_x_m"], p["rms_y_m"]) < 0.2 * consistency["max_disagreement_m"] for p in consistency["pairs"])
    assert document["coverage"]["share_used"] > 0.99 and document["coverage"]["laser_share_of_window"] == 1.0
    assert [log["file"] for log in document["coverage"]["logs"]] == ["encoders.csv", "pl.csv", "laser.csv"]


@pytest.mark.parametrize(("breakage", "suspect"), [(flip_last_joint_of_pl2, "pl2"), (swap_counts_of_pl1, "pl1")])
def test_a_wrong_chain_is_inconsistent_and_named_by_leave_one_out(broken_runs, breakage, suspect):
    tmp_path, folder, strict = broken_runs[breakage]
    assert strict.exit_code == 1, strict.output
    assert strict.stdout.startswith(f"{folder.name}: INCONSISTENT")
    document = check_json(tmp_path, folder)
    validate(document, "check", folder / "check.json")
    assert document["verdict"] == "inconsistent" and document["passed"] is False
    assert document["consistency"]["suspects"] == [suspect]
    assert any(f"the suspect is {suspect}" in reason for reason in document["reasons"])
    bad = [p for p in document["consistency"]["pairs"] if not p["consistent"]]
    assert bad and all(suspect in (p["a"], p["b"]) for p in bad)
    assert all(max(p["rms_x_m"], p["rms_y_m"]) > 3 * document["consistency"]["max_disagreement_m"] for p in bad)
    assert plpipe(tmp_path, "run", str(folder)).exit_code == 0  # reported, an error only with --strict


def test_a_pl_log_cut_to_a_quarter_is_incomplete(clean, tmp_path):
    folder = variant(clean, tmp_path, keep_a_quarter_of_the_pl_log)
    result = plpipe(tmp_path, "check", str(folder))
    assert result.exit_code == 0, result.output
    document = check_json(tmp_path, folder)
    coverage = document["coverage"]
    assert document["verdict"] == "incomplete" and document["passed"] is False
    assert 0.2 < coverage["share_used"] < 0.3
    pl = next(log for log in coverage["logs"] if log["file"] == "pl.csv")
    assert pl["share_of_reference"] == pytest.approx(0.25, abs=0.01)
    share = f"{100 * coverage['share_used']:.1f}%"
    assert any(f"keeps {share} of the longest log's span" in reason for reason in document["reasons"])
    assert result.stdout.startswith(f"{folder.name}: INCOMPLETE") and share in result.stdout
    assert plpipe(tmp_path, "check", str(folder), "--strict").exit_code == 1


def test_check_prints_the_verdict_line_and_table_iii(clean, tmp_path):
    folder = variant(clean, tmp_path)
    result = plpipe(tmp_path, "check", str(folder), "--strict")
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert lines[0].startswith(f"{folder.name}: PASSED (true range ")
    assert [line.split()[0] for line in lines[2:6]] == ["manipulator", "pl1", "pl2", "mle"]
    assert all(line.split()[2] == "in" or line.split()[2] == "out" for line in lines[2:6])


def test_a_cached_rerun_prints_the_same_warnings_and_verdict(broken_runs):
    tmp_path, folder, first = broken_runs[flip_last_joint_of_pl2]
    check_file = tmp_path / "p" / folder.name / "check.json"
    written = check_file.stat().st_mtime_ns
    second = plpipe(tmp_path, "run", str(folder), "--strict")
    assert second.exit_code == first.exit_code == 1
    assert check_file.stat().st_mtime_ns == written  # nothing ran again
    warnings = [line for line in first.stderr.splitlines() if line.startswith(f"warning: {folder.name}: ")]
    assert warnings and warnings == [line for line in second.stderr.splitlines() if line.startswith("warning: ")]
    assert [w.split(": ", 2)[2] for w in warnings] == check_json(tmp_path, folder)["warnings"]
    assert first.stdout.splitlines()[0] == second.stdout.splitlines()[0] and "INCONSISTENT" in first.stdout


@pytest.mark.parametrize(("tolerance_m", "verdict"), [(None, "inconsistent"), (0.01, "failed")])
def test_two_chains_name_no_suspect_and_the_tolerance_is_read_from_the_config(tmp_path, tolerance_m, verdict):
    config = base_config()  # two chains whose counts describe different motions: 4.7 mm apart, means 50 mm below the lasers
    if tolerance_m is not None:
        config["check"] = {"max_disagreement_m": tolerance_m}
    folder = write_experiment(tmp_path / "two", config)
    assert plpipe(tmp_path, "check", str(folder)).exit_code == 0
    document = check_json(tmp_path, folder)
    assert document["verdict"] == verdict and document["consistency"]["suspects"] == []
    assert document["consistency"]["max_disagreement_m"] == (tolerance_m or 1e-3)
    two_chains = [r for r in document["reasons"] if "only two chains" in r]
    assert len(two_chains) == (verdict == "inconsistent")
    assert document["reasons"][-1].startswith("After bias removal the mean y of mle")  # every reason, failed ones last
