"""Issue 17, the input side: whatever the input, exit 0, or exit 2 with one ``error:`` line and the last good outputs kept.

The property tests mutate a valid experiment (TOML values of every type,
CSV cells, headers and lines, Parquet column types) and run it through the
command line in-process; the regression tests pin each case the adversarial
sweep found, and a few run as real subprocesses.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plpipe.cli import main
from plpipe.io.config import load_config
from plpipe.io.parquet import read_metadata

from tests.helpers.builders import TomlText, base_config, to_toml, write_experiment

EXAMPLES = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SUBPROCESS_TIMEOUT_S = 120  # a FIFO that is opened would block until this kills the test


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def invoke(*args: object):
    """The CLI in-process, with every RuntimeWarning recorded (they must not reach stderr)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = CliRunner().invoke(main, [str(a) for a in args])
    result.runtime_warnings = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    return result


def good_run(root: Path, config: dict | None = None) -> tuple[Path, Path]:
    """A valid experiment under ``root`` and its outputs up to check.json (the last good run)."""
    folder = write_experiment(root / "raw" / "exp", config)
    processed = root / "processed"
    result = invoke("check", folder, "--processed", processed)
    assert result.exit_code == 0, result.output
    return folder, processed


def assert_clean(result, before: dict[str, bytes], processed: Path) -> None:
    """Exit 0, or exit 2 with exactly one ``error:`` line and the outputs byte-identical; never a traceback or a warning."""
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.exit_code in (0, 2), result.output
    assert "Traceback" not in result.output and "Warning" not in result.stderr, result.stderr
    assert result.runtime_warnings == []
    if result.exit_code == 2:
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
        assert snapshot(processed) == before


def rerun_after(mutate, config: dict | None = None):
    """Build a good run, apply ``mutate(folder)``, run check again, assert the outcome is clean; return the result."""
    with tempfile.TemporaryDirectory() as tmp:
        folder, processed = good_run(Path(tmp), config)
        before = snapshot(processed)
        mutate(folder)
        result = invoke("check", folder, "--processed", processed)
        assert_clean(result, before, processed)
        return result


# -- TOML values of every type ------------------------------------------------------------------------------------


def toml_float(value: float) -> str:
    return repr(value) if np.isfinite(value) else {"nan": "nan", "inf": "inf", "-inf": "-inf"}[repr(value)]


def toml_literal(value) -> str:
    """Any drawn value as TOML text (invalid TOML for some strings: that too must be one error line)."""
    if isinstance(value, TomlText):
        return str(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return toml_float(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (datetime.date, datetime.time)):
        return value.isoformat()
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {toml_literal(v)}" for k, v in value.items()) + "}"


DELETE = object()
SCALARS = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, -1, 1, 63, 64, 10**30, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([5e-324, 1e-300, 1e-30, 1e12, 1.1e12, 1e300, 1.7976931348623157e308, float("nan"), float("-inf")]),
    st.text(max_size=10),
    st.booleans(),
    st.dates(),
    st.times(),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=4),
    st.integers(min_value=1, max_value=3000).map(lambda depth: TomlText("[" * depth + "]" * depth)),  # deep nesting
    st.dictionaries(st.sampled_from(["a", "file", "lambda"]), SCALARS, max_size=2),
    st.just(DELETE),
)
KEYS = [  # (path in base_config(), ...): every kind of key, present or optional
    ("schema_version",), ("experiment", "description"), ("experiment", "date"),
    *[("system", i, key) for i in (0, 1) for key in (
        "name", "file", "time_column", "columns", "links_m", "base_m", "base_angle_rad", "home_rad", "pulses_per_rev",
        "quadrature", "gear_ratio", "direction", "counter_bits", "weight", "tool_angle_offset_rad", "elbow", "rls_p0", "label",
    )],
    ("system", 0, "links_m", 1), ("system", 1, "home_rad", 0), ("system", 1, "columns", 0),
    ("laser", "file"), ("laser", "time_column"), ("laser", "unit"), ("laser", "sensor", 0, "column"),
    ("laser", "sensor", 1, "y_at_zero_m"), ("laser", "sensor", 0, "sign"),
    ("rls", "lambda"), ("rls", "p0"), ("rls", "mode"), ("rls", "engine"), ("check", "t_start"), ("check", "t_end"),
    ("unknown",),
]


def unshared(value):
    """A copy of nested dicts and lists sharing no list (base_config()'s systems share theirs)."""
    if isinstance(value, dict):
        return {k: unshared(v) for k, v in value.items()}
    return [unshared(v) for v in value] if isinstance(value, list) else value


def set_key(document: dict, path: tuple, value) -> dict:
    """A copy of ``document`` with the value at ``path`` replaced (deleted for DELETE), tables created as needed."""
    document = unshared(document)
    parent = document
    for part in path[:-1]:
        parent = parent.setdefault(part, {}) if isinstance(part, str) else parent[part]
    if value is DELETE:
        if isinstance(parent, dict):
            parent.pop(path[-1], None)
        else:
            del parent[path[-1]]
    else:
        parent[path[-1]] = TomlText(toml_literal(value))
    return document


@EXAMPLES
@given(key=st.sampled_from(KEYS), value=VALUES)
def test_any_toml_value_is_run_or_one_error_line(key, value):
    document = set_key(base_config(), key, value)
    rerun_after(lambda folder: (folder / "experiment.toml").write_text(to_toml(document), encoding="utf-8"))


# -- CSV cells, headers and lines ----------------------------------------------------------------------------------

CELLS = st.one_of(
    st.text(alphabet='0123456789.-+eEinfaINFNA ,"x\t', max_size=8),
    st.sampled_from(["1e300", "1e29", "9007199254740993", "-9007199254740992", "nan", "-inf", "", " 5", "1e308", "0x10", "1e149", "-1e150"]),
)
CSV_EDITS = st.one_of(
    st.tuples(st.just("cell"), st.integers(0, 60), st.integers(0, 5), CELLS),
    st.tuples(st.just("header"), st.just(0), st.integers(0, 5), st.text(max_size=6)),
    st.tuples(st.just("delete"), st.integers(0, 60), st.just(0), st.just("")),
    st.tuples(st.just("duplicate"), st.integers(0, 60), st.just(0), st.just("")),
    st.tuples(st.just("insert"), st.integers(0, 60), st.just(0), CELLS),
    st.tuples(st.just("truncate"), st.integers(0, 2000), st.just(0), st.just("")),
)


def edit_csv(path: Path, edit: tuple) -> None:
    """Apply one edit to a CSV: a cell, a header name, a line deleted, duplicated or inserted, the file truncated."""
    kind, line, column, text = edit
    lines = path.read_text(encoding="utf-8").splitlines()
    if not lines:  # truncated to nothing already
        return
    line = min(line, len(lines) - 1)
    if kind in ("cell", "header"):
        fields = lines[line].split(",")
        fields[min(column, len(fields) - 1)] = text
        lines[line] = ",".join(fields)
    elif kind == "delete":
        del lines[line]
    elif kind == "duplicate":
        lines.insert(line, lines[line])
    elif kind == "insert":
        lines.insert(line, text)
    else:
        path.write_bytes(path.read_bytes()[:line])
        return
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


@EXAMPLES
@given(log=st.sampled_from(["enc.csv", "laser.csv"]), edits=st.lists(CSV_EDITS, min_size=1, max_size=3))
def test_any_csv_edit_is_run_or_one_error_line(log, edits):
    def mutate(folder):
        for edit in edits:
            edit_csv(folder / log, edit)

    rerun_after(mutate)


# -- Parquet column types ------------------------------------------------------------------------------------------

ARROW_TYPES = [
    pa.int8(), pa.int16(), pa.int32(), pa.int64(), pa.uint8(), pa.uint32(), pa.uint64(), pa.float16(), pa.float32(),
    pa.float64(), pa.bool_(), pa.string(), pa.timestamp("ms"), pa.date32(), pa.decimal128(20, 3), pa.null(),
]
EXTREMES = st.sampled_from([None, 0, -1, 2**53, 2**63 - 1, -(2**63), 2**64 - 1, 1e300, float("nan"), float("inf")])


CAST_SOURCES = (np.float64, np.int64, np.int32)  # Arrow casts timestamps from int64 only, dates from int32 only


def _cast(values: np.ndarray, kind: pa.DataType) -> pa.Array | None:
    try:
        return pa.array(values).cast(kind, safe=False)
    except pa.ArrowNotImplementedError:
        return None


def arrow_column(values: np.ndarray, kind: pa.DataType, extreme) -> pa.Array:
    """``values`` as Arrow type ``kind`` (unsafe casts), with row 3 replaced by ``extreme`` where that type holds it."""
    if kind == pa.null():
        return pa.nulls(len(values))
    array = next(cast for cast in (_cast(values.astype(dtype), kind) for dtype in CAST_SOURCES) if cast is not None)
    if extreme is None:
        return array
    items = array.to_pylist()
    try:
        items[3] = extreme
        return pa.array(items, type=kind)
    except (pa.ArrowException, OverflowError, TypeError, ValueError):
        return array


@EXAMPLES
@given(column=st.sampled_from(["t", "m1", "m2", "p1", "p2"]), kind=st.sampled_from(ARROW_TYPES), extreme=EXTREMES, twice=st.booleans())
def test_any_parquet_column_type_is_run_or_one_error_line(column, kind, extreme, twice):
    config = base_config()
    for system in config["system"]:
        system["file"] = "enc.parquet"

    def mutate(folder):
        i = np.arange(50)
        columns = {"t": 0.01 * i, "m1": i, "m2": -2 * i, "p1": 3 * i, "p2": np.full(50, 7)}
        arrays = [arrow_column(v, kind, extreme) if name == column else pa.array(v) for name, v in columns.items()]
        names = list(columns)
        if twice:
            arrays.append(arrays[names.index(column)])
            names.append(column)
        pq.write_table(pa.Table.from_arrays(arrays, names=names), folder / "enc.parquet")
        (folder / "experiment.toml").write_text(to_toml(config), encoding="utf-8")

    rerun_after(mutate)


# -- the cases of the sweep, one by one ----------------------------------------------------------------------------


def with_config(**changes):
    """A mutation writing base_config() with ``changes`` applied (key path joined by '__': system__1__rls_p0)."""
    document = base_config()
    for name, value in changes.items():
        document = set_key(document, tuple(int(p) if p.isdigit() else p for p in name.split("__")), value)
    return lambda folder: (folder / "experiment.toml").write_text(to_toml(document), encoding="utf-8")


def replace_cell(log: str, line: int, column: str, text: str):
    def mutate(folder):
        lines = (folder / log).read_text().splitlines()
        index = lines[0].split(",").index(column)
        fields = lines[line - 1].split(",")
        fields[index] = text
        lines[line - 1] = ",".join(fields)
        (folder / log).write_text("\n".join(lines) + "\n")

    return mutate


def log_replaced_by_directory(folder):
    (folder / "enc.csv").unlink()
    (folder / "enc.csv").mkdir()


def parquet_laser_with_duplicate_column(folder):
    i = np.arange(50)
    table = pa.table([pa.array(0.01 * i), pa.array(np.ones(50)), pa.array(np.full(50, 2.0)), pa.array(np.ones(50))], names=["t", "L1", "L2", "L1"])
    pq.write_table(table, folder / "laser.parquet")
    with_config(laser__file="laser.parquet")(folder)


def uint64_count(folder):
    i = np.arange(50)
    counts = np.arange(50, dtype=np.uint64)
    counts[3] = np.iinfo(np.uint64).max
    pq.write_table(pa.table({"t": 0.01 * i, "m1": counts, "m2": -2 * i, "p1": 3 * i, "p2": np.full(50, 7)}), folder / "enc.parquet")
    with_config(system__0__file="enc.parquet", system__1__file="enc.parquet")(folder)


def deep_toml(folder):
    path = folder / "experiment.toml"
    path.write_text(path.read_text() + "x = " + "[" * 5000 + "]" * 5000 + "\n")


def symlinked_config(folder):
    other = write_experiment(folder.parent / "other")
    (folder / "experiment.toml").unlink()
    (folder / "experiment.toml").symlink_to(other / "experiment.toml")


SWEEP = {  # case -> (mutation, what the error line must say)
    "laser column is its time column": (with_config(laser__sensor__0__column="t"), "experiment.toml:laser.sensor[0].column: the laser's time column 't'"),
    "Parquet duplicate column": (parquet_laser_with_duplicate_column, "laser.parquet:L1: the file has 2 columns of this name"),
    "deeply nested TOML": (deep_toml, "experiment.toml: nested too deeply"),
    "rls_p0 = 5e-324": (with_config(system__1__rls_p0=5e-324), "experiment.toml:system[1].rls_p0: must be at least 1e-30 rad^2, got 5e-324"),
    "log is a directory after a run": (log_replaced_by_directory, "enc.csv: is a directory, not a regular file"),
    "NUL in a file name": (with_config(laser__file="la\0ser.csv"), "experiment.toml:laser.file: the file name contains a NUL character"),
    "5000-character file name": (with_config(laser__file="l" * 5000 + ".csv"), "file name too long for the filesystem"),
    "count 1e300": (replace_cell("enc.csv", 5, "m1", "1e300"), "enc.csv:line 5, column m1: value 1e+300 is out of range"),
    "count 1e29": (replace_cell("enc.csv", 5, "m1", "1e29"), "enc.csv:line 5, column m1: encoder count 1e+29 is outside the exact integer range"),
    "count 2^53 + 1": (replace_cell("enc.csv", 4, "p1", "9007199254740993"), "enc.csv:line 4, column p1: encoder count 9007199254740992.0 is outside"),
    "uint64 2^64 - 1": (uint64_count, "enc.parquet:row 4, column m1: encoder count 1.8446744073709552e+19 is outside the exact integer range"),
    "laser reading 1e308": (replace_cell("laser.csv", 3, "L1", "1e308"), "laser.csv:line 3, column L1: value 1e+308 is out of range"),
    "tool_angle_offset_rad = nan": (with_config(system__1__tool_angle_offset_rad=float("nan")), "experiment.toml:system[1].tool_angle_offset_rad: must be a finite number, got nan"),
    "links_m inf": (with_config(system__0__links_m__1=float("inf")), "experiment.toml:system[0].links_m[1]: must be a finite number, got inf"),
    "home_rad nan": (with_config(system__1__home_rad__0=float("nan")), "experiment.toml:system[1].home_rad[0]: must be a finite number, got nan"),
    "pulses_per_rev inf": (with_config(system__0__pulses_per_rev=float("inf")), "experiment.toml:system[0].pulses_per_rev: must be a finite number, got inf"),
    "gear_ratio nan": (with_config(system__1__gear_ratio=float("nan")), "experiment.toml:system[1].gear_ratio: must be a finite number, got nan"),
    "quadrature -inf": (with_config(system__1__quadrature=float("-inf")), "experiment.toml:system[1].quadrature: must be a finite number, got -inf"),
    "gear_ratio 1e-300": (with_config(system__1__gear_ratio=1e-300), "experiment.toml:system[1].pulses_per_rev: encoder resolution"),
    "lambda = nan": (with_config(rls__lambda=float("nan")), "experiment.toml:rls.lambda: must be a finite number, got nan"),
    "p0 = inf": (with_config(rls__p0=float("inf")), "experiment.toml:rls.p0: must be a finite number, got inf"),
    "weight = nan": (with_config(system__0__weight=float("nan")), "experiment.toml:system[0].weight: must be a finite number, got nan"),
    "y_at_zero_m huge": (with_config(laser__sensor__1__y_at_zero_m=1e300), "experiment.toml:laser.sensor[1].y_at_zero_m: must be at most 1e+12 in magnitude, got 1e+300"),
    "integer of 400 digits": (with_config(check__t_start=10**400), "experiment.toml:check.t_start: must be at most 1e+12 in magnitude, got an integer of 1329 bits"),
    "symlinked experiment.toml": (symlinked_config, "experiment.toml: is a symbolic link"),
}


@pytest.mark.parametrize("case", list(SWEEP))
def test_sweep_case_is_one_error_line_naming_file_and_key(case):
    mutate, expected = SWEEP[case]
    result = rerun_after(mutate)
    assert result.exit_code == 2
    assert expected in result.stderr, result.stderr
    assert "np.float64" not in result.stderr


def test_header_with_blanks_after_commas_reads_like_the_plain_header():
    def spaced(folder):
        path = folder / "enc.csv"
        header, rest = path.read_text().split("\n", 1)
        path.write_text(header.replace(",", ", ") + "\n" + rest)

    with tempfile.TemporaryDirectory() as tmp:
        folder, processed = good_run(Path(tmp))
        plain_table = pq.read_table(processed / "exp" / "ingest.parquet")
        spaced(folder)
        result = invoke("ingest", folder, "--processed", processed)
        assert result.exit_code == 0, result.output
        assert pq.read_table(processed / "exp" / "ingest.parquet").equals(plain_table)


def test_counter_bits_63_runs_without_a_warning():
    result = rerun_after(with_config(system__1__counter_bits=63))
    assert result.exit_code == 0, result.output


def test_63_bit_counter_unwraps_across_its_top():
    from plpipe.core.signals import unwrap_counts

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        counts = unwrap_counts(np.array([2**63 - 2, 2**63 - 1, 0, 1, 2**62], dtype=np.int64), 63)
    np.testing.assert_array_equal(counts, [-2, -1, 0, 1, 2**62])


def test_laser_reading_within_range_runs_without_a_warning():
    result = rerun_after(replace_cell("laser.csv", 3, "L1", "1e150"))
    assert result.exit_code == 0, result.output


def test_config_edited_during_the_run_records_the_bytes_parsed(monkeypatch):
    from plpipe.stages import ingest

    original_sources = ingest._sources

    def edit_then_read(ctx):  # the file changes after it was parsed, while the run goes on
        path = ctx.config.path
        path.write_text(path.read_text().replace('description = "test"', 'description = "edited"'))
        return original_sources(ctx)

    with tempfile.TemporaryDirectory() as tmp:
        folder = write_experiment(Path(tmp) / "exp")
        parsed = (folder / "experiment.toml").read_bytes()
        expected = load_config(folder)
        monkeypatch.setattr(ingest, "_sources", edit_then_read)
        result = invoke("ingest", folder, "--processed", Path(tmp) / "p", "--force")
        assert result.exit_code == 0, result.output
        recorded = read_metadata(Path(tmp) / "p" / "exp" / "ingest.parquet")["provenance"]
    entry = next(e for e in recorded["inputs"] if e["path"] == "experiment.toml")
    assert entry == {"path": "experiment.toml", "sha256": hashlib.sha256(parsed).hexdigest(), "bytes": len(parsed)}
    assert recorded["config_hash"] == expected.config_hash


def test_error_of_the_core_names_the_experiment_folder(monkeypatch):
    from plpipe.errors import NumericalError
    from plpipe.stages import fuse

    def fails(ctx):
        raise NumericalError("covariance is not finite", where="sample 7")

    with tempfile.TemporaryDirectory() as tmp:
        folder, processed = good_run(Path(tmp))
        monkeypatch.setattr(fuse, "run", fails)
        result = invoke("fuse", folder, "--processed", processed, "--force")
    assert result.exit_code == 2
    assert result.stderr == f"error: {folder.resolve()}:sample 7: covariance is not finite\n"


# -- real processes: a FIFO would block one forever ----------------------------------------------------------------


def plpipe(*args: object) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "plpipe", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S, env=dict(os.environ))


@pytest.mark.slow
@pytest.mark.parametrize("after_a_run", [False, True], ids=["first run", "after a run"])
def test_fifo_log_is_refused_before_it_is_opened(tmp_path, after_a_run):
    folder = write_experiment(tmp_path / "exp")
    if after_a_run:  # the input hasher then sees a changed file and would hash it
        assert plpipe("check", folder, "--processed", tmp_path / "p").returncode == 0
    before = snapshot(tmp_path / "p") if after_a_run else {}
    (folder / "laser.csv").unlink()
    os.mkfifo(folder / "laser.csv")
    done = plpipe("check", folder, "--processed", tmp_path / "p")
    assert done.returncode == 2
    assert done.stderr == f"error: {folder.resolve() / 'laser.csv'}: is a named pipe (FIFO), not a regular file\n"
    assert (snapshot(tmp_path / "p") if after_a_run else {}) == before


def test_fifo_experiment_toml_is_refused(tmp_path):
    folder = write_experiment(tmp_path / "exp")
    (folder / "experiment.toml").unlink()
    os.mkfifo(folder / "experiment.toml")
    done = plpipe("ingest", folder, "--processed", tmp_path / "p")
    assert done.returncode == 2 and done.stderr.endswith("experiment.toml: is a named pipe (FIFO), not a regular file\n")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("edit", "value", "expected"),
    [
        ("system__1__counter_bits", 63, None),
        ("laser__sensor__0__y_at_zero_m", float("nan"), "laser.sensor[0].y_at_zero_m: must be a finite number, got nan"),
        ("system__0__links_m__0", float("inf"), "system[0].links_m[0]: must be a finite number, got inf"),
    ],
)
def test_real_process_prints_no_numpy_warning(tmp_path, edit, value, expected):
    folder = write_experiment(tmp_path / "exp")
    with_config(**{edit: value})(folder)
    done = plpipe("check", folder, "--processed", tmp_path / "p")
    assert "Warning" not in done.stderr and "Traceback" not in done.stderr
    if expected is None:
        assert done.returncode == 0, done.stderr
    else:
        assert done.returncode == 2 and done.stderr.count("\n") == 1 and expected in done.stderr


@pytest.mark.parametrize("value", [5e-324, 1e-320])
def test_a_subnormal_pulse_count_is_one_error_line_without_a_warning(value):
    """Found by the mutation test above: 2 pi / 5e-324 overflows; the config check must say so alone."""
    document = set_key(base_config(), ("system", 0, "pulses_per_rev"), value)
    rerun_after(lambda folder: (folder / "experiment.toml").write_text(to_toml(document), encoding="utf-8"))
