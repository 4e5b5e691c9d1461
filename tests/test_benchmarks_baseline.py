"""The benchmark baseline computes the same numbers as plpipe; the suite's helpers are right.

A small simulated experiment (2 s at 1 kHz, the paper's three chains) is run
through plpipe up to the check stage, in CSV and in Parquet; the baseline
of benchmarks/ must reproduce every quantity within the tolerances of
benchmarks.compare, and the comparison must notice a wrong number.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.kinematics import forward_kinematics, pose_and_jacobian, position_jacobian
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions
from plpipe.io.logs import read_columns
from plpipe.runner.pipeline import run_experiment
from plpipe.simulate.writer import simulate_experiment

from benchmarks import data
from benchmarks.baseline import read_setup, run_baseline, unwrap_counter
from benchmarks.compare import TOLERANCES, compare_with_plpipe
from benchmarks.measure import peak_command, python_command, run_measured
from benchmarks.targets import loglog_slope

DURATION_S = 2.0  # [s] at 1 kHz: 2000 samples
FORMATS = ("csv", "parquet")
UNKNOWNS = 9  # three chains of three joints
CHILD_BLOCK_MB = 150  # [MB] allocated by a measured child
PARENT_BLOCK_MB = 400  # [MB] held by the test process meanwhile
INTERPRETER_MB = 60  # [MB] a Python interpreter with the benchmarks package, at most


@pytest.fixture(scope="module")
def experiments(tmp_path_factory):
    """Experiment folder and plpipe's processed folder, per format."""
    root = tmp_path_factory.mktemp("bench")
    csv_folder = simulate_experiment(root / "raw" / "sim-csv", seed=5, duration_s=DURATION_S, rate_hz=data.RATE_HZ)
    folders = {"csv": csv_folder, "parquet": data.parquet_experiment(csv_folder, root / "raw" / "sim-parquet")}
    options = RunOptions(processed_root=root / "processed", reports_root=root / "reports")
    for folder in folders.values():
        run_experiment(folder, options, until="check")
    return {fmt: (folder, root / "processed" / folder.name) for fmt, folder in folders.items()}


@pytest.mark.parametrize("fmt", FORMATS)
def test_baseline_reproduces_plpipe(experiments, fmt):
    folder, processed = experiments[fmt]
    run = run_baseline(folder)
    agreements = compare_with_plpipe(run, folder, processed)
    assert [a.quantity for a in agreements] == list(TOLERANCES)  # every quantity, the means after included
    assert [a.quantity for a in agreements if not a.ok] == []
    counts = {a.quantity: a.values for a in agreements}
    samples = run.samples
    assert samples == pd.read_parquet(processed / "ingest.parquet", columns=["t"]).shape[0]
    assert counts["biases"] == samples * UNKNOWNS
    assert counts["positions"] == samples * 6  # x and y of three chains
    assert counts["means after"] == 4  # three chains and the MLE


def test_parquet_and_csv_baselines_agree(experiments):
    csv_run, parquet_run = (run_baseline(experiments[fmt][0]) for fmt in FORMATS)
    np.testing.assert_array_equal(csv_run.logs.t, parquet_run.logs.t)
    np.testing.assert_array_equal(csv_run.bias, parquet_run.bias)
    assert csv_run.means == parquet_run.means


def test_subsampled_rls_is_compared_on_its_samples(experiments):
    folder, processed = experiments["csv"]
    run = run_baseline(folder, rls_samples=500)
    agreements = {a.quantity: a for a in compare_with_plpipe(run, folder, processed)}
    assert run.bias.shape == (500, UNKNOWNS)
    assert not run.rls_complete and "500" in run.rls_note
    assert agreements["biases"].values == 500 * UNKNOWNS and agreements["biases"].ok
    assert agreements["corrected positions"].values == 500 * 8 and agreements["corrected positions"].ok
    assert "means after" not in agreements  # they need the whole log


PERTURBATIONS = {
    "joint angles": lambda run: run.logs.theta["pl2"].__setitem__((7, 1), run.logs.theta["pl2"][7, 1] + 1e-9),
    "positions": lambda run: run.poses["pl1"].xy.__setitem__((5, 1), run.poses["pl1"].xy[5, 1] + 1e-9),
    "covariances": lambda run: run.poses["manipulator"].covariance.__setitem__((3, 0, 1), run.poses["manipulator"].covariance[3, 0, 1] * 1.01),
    "mle position": lambda run: run.fused.xy.__setitem__((11, 0), run.fused.xy[11, 0] - 1e-9),
    "biases": lambda run: run.bias.__setitem__((1500, 4), run.bias[1500, 4] + 1e-7),
    "corrected positions": lambda run: run.corrected["mle"].__setitem__((9, 1), np.nan),
}


@pytest.mark.parametrize("quantity", sorted(PERTURBATIONS))
def test_comparison_catches_one_wrong_number(experiments, quantity):
    folder, processed = experiments["csv"]
    run = run_baseline(folder)
    PERTURBATIONS[quantity](run)
    failed = [a.quantity for a in compare_with_plpipe(run, folder, processed) if not a.ok]
    assert failed == [quantity]


def test_driver_reports_rss_and_agreement(experiments):
    folder, processed = experiments["parquet"]
    measured = run_measured(python_command("-m", "benchmarks.driver", "baseline", str(folder), str(processed)))
    report = measured.json_line()
    assert report["agreement"]["ok"] and report["samples"] == run_baseline(folder).samples
    assert set(report["seconds"]) == {"read", "positions", "fuse", "rls", "correct", "means"}
    assert measured.peak_rss_mb is None  # the driver reports its own peak, taken before the comparison
    assert report["peak_rss_mb"] > INTERPRETER_MB  # numpy, pandas and the logs


def test_parquet_copy_holds_the_same_logs(experiments):
    csv_folder, parquet_folder = experiments["csv"][0], experiments["parquet"][0]
    systems = load_config(parquet_folder).systems
    assert {s.file.name for s in systems} == {"encoders.parquet", "pl.parquet"}
    for log in data.LOGS:
        converted = pd.read_parquet((parquet_folder / log).with_suffix(".parquet"))
        pd.testing.assert_frame_equal(converted, pd.read_csv(csv_folder / log), check_exact=True)
    assert read_setup(parquet_folder).laser_file.name == "laser.parquet"


def test_join_logs_drops_the_overlap(tmp_path):
    first, second = tmp_path / "a.csv", tmp_path / "b.csv"
    first.write_text("t,c\n0.1,1\n0.2,2\n0.3,3\n")
    second.write_text("t,c\n0.25,9\n0.3,9\n0.35,4\n0.4,5\n")
    data.join_logs([first, second], tmp_path / "joined.csv")
    assert (tmp_path / "joined.csv").read_text() == "t,c\n0.1,1\n0.2,2\n0.3,3\n0.35,4\n0.4,5\n"


@given(st.integers(min_value=1, max_value=10**9))
@settings(max_examples=60, deadline=None)
def test_size_label_round_trips(samples):
    assert data.parse_size(data.size_label(samples)) == samples


@pytest.mark.parametrize("text", ["", "k", "0", "0k", "1.5M", "-3", "10 k", "1G", "M1"])
def test_parse_size_refuses(text):
    with pytest.raises(ValueError):
        data.parse_size(text)


@given(st.lists(st.integers(min_value=-(2**15) + 1, max_value=2**15 - 1), min_size=1, max_size=60), st.integers(-(2**15), 2**15 - 1))
@settings(max_examples=80, deadline=None)
def test_unwrap_counter_recovers_absolute_counts(steps, start):
    absolute = start + np.concatenate([[0], np.cumsum(steps)])  # the first value is a signed 16-bit number
    logged = absolute & 0xFFFF  # a 16-bit counter logs the low bits
    np.testing.assert_array_equal(unwrap_counter(logged, 16), absolute)


@given(st.floats(0.2, 2.5), st.floats(1e-6, 1e3), st.lists(st.integers(10, 10**8), min_size=2, max_size=5, unique=True))
@settings(max_examples=60, deadline=None)
def test_loglog_slope_of_a_power_law(exponent, scale, sizes):
    assert loglog_slope(sizes, [scale * n**exponent for n in sizes]) == pytest.approx(exponent, rel=1e-9)


def test_peak_is_the_child_own_not_the_parent(tmp_path, monkeypatch):
    # exec folds the parent's resident set into the child's ru_maxrss; the reported peak must not
    (tmp_path / "allocate.py").write_text(f"import sys\nblock = b'x' * {CHILD_BLOCK_MB} * 10**6\nsys.exit(3)\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    parent_block = b"y" * (PARENT_BLOCK_MB * 10**6)
    measured = run_measured(peak_command("allocate"))
    assert len(parent_block) and measured.returncode == 3
    assert CHILD_BLOCK_MB <= measured.peak_rss_mb <= CHILD_BLOCK_MB + INTERPRETER_MB


@given(st.integers(1, 4), st.integers(1, 40), st.floats(-1.0, 1.0), st.integers(0, 2**32 - 1))
@settings(max_examples=40, deadline=None)
def test_pose_and_jacobian_is_fk_and_jacobian(joints, samples, base_angle, seed):
    # the shared-trigonometry kinematics added for speed gives exactly the two separate results
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.pi, np.pi, (samples, joints))
    links = rng.uniform(0.1, 1.0, joints)
    x, y, phi, jacobian = pose_and_jacobian(theta, links, (0.2, -0.3), base_angle)
    for combined, separate in zip((x, y, phi), forward_kinematics(theta, links, (0.2, -0.3), base_angle)):
        np.testing.assert_array_equal(combined, separate)
    np.testing.assert_array_equal(jacobian, position_jacobian(theta, links, base_angle))


@given(st.lists(st.tuples(st.floats(-1e9, 1e9), st.integers(-(2**40), 2**40)), min_size=1, max_size=30), st.booleans())
@settings(max_examples=40, deadline=None)
def test_fast_csv_reader_reads_what_pandas_reads(tmp_path_factory, rows, extra_text_column):
    # read_columns' pyarrow shortcut (added for speed) must give the correctly rounded value of every cell
    # (Python's float(); pandas' default C parser can be 1 ulp off on 17-digit numbers)
    path = tmp_path_factory.mktemp("csv") / "log.csv"
    frame = pd.DataFrame(rows, columns=["t", "count"])
    if extra_text_column:
        frame["note"] = "x"  # a column nobody asks for
    frame.to_csv(path, index=False, float_format="%.17g")
    values = read_columns(path, ["t", "count"])
    text = pd.read_csv(path, usecols=["t", "count"], dtype=str)
    for name in ("t", "count"):
        assert values[name].dtype == np.float64
        np.testing.assert_array_equal(values[name], [float(cell) for cell in text[name]])


def test_kinematics_core_benchmark_reports_its_target():
    from benchmarks import bench_kinematics
    from benchmarks.targets import kinematics_target

    result = bench_kinematics.run(samples=2000, repeats=1)
    assert result["samples"] == 2000 and result["seconds"] > 0 and result["target_s"] == 1.0
    (target,) = kinematics_target(result)
    assert target.met == (result["seconds"] < 1.0) and target.goal == "< 1 s"
    assert kinematics_target(None) == []


def test_fastest_keeps_the_quickest_and_records_all():
    from benchmarks.suite import _fastest

    times = iter([3.0, 1.5, 2.0])
    best = _fastest(lambda: {"seconds": next(times), "peak_rss_mb": 1.0}, 3, lambda m: m["seconds"])
    assert best == {"seconds": 1.5, "peak_rss_mb": 1.0, "all_seconds": [3.0, 1.5, 2.0]}


@pytest.mark.parametrize(("argv", "repeats"), [([], 3), (["--quick"], 1), (["--repeats", "5"], 5), (["--quick", "--repeats", "2"], 2)])
def test_repeats_option(argv, repeats):
    from benchmarks.__main__ import options_from

    assert options_from(argv).repeats == repeats


def test_repeats_must_be_positive():
    from benchmarks.__main__ import options_from

    with pytest.raises(SystemExit):
        options_from(["--repeats", "0"])
