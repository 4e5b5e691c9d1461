"""The RLS options of the command line: parsed once into their enums, --lambda checked by the rule of [rls] lambda,
and the one warning about the numpy kernel."""

import json
import shutil

import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from plpipe import cli
from plpipe.core.rls_settings import RlsEngine, RlsKernel, RlsMode
from plpipe.simulate.writer import simulate_experiment

from tests.helpers.rls_kernels import forced_kernel


@pytest.mark.parametrize(("args", "expected"), [
    ([], (None, None, None)),
    (["--lambda", "0.9999", "--mode", "offline", "--engine", "filterpy"], (0.9999, RlsMode.OFFLINE, RlsEngine.FILTERPY)),
    (["--lambda", "1", "--mode", "ONLINE", "--engine", "Fast"], (1.0, RlsMode.ONLINE, RlsEngine.FAST)),
])
def test_overrides_arrive_as_enums(tmp_path, monkeypatch, args, expected):
    seen = []

    def run_one(folder, options, until=None):
        seen.append(options)
        raise SystemExit(0)

    monkeypatch.setattr(cli, "run_one", run_one)
    result = CliRunner().invoke(cli.main, ["bias", str(tmp_path), *args])
    assert result.exit_code == 0, result.output
    (options,) = seen
    assert (options.forgetting_factor, options.mode, options.engine) == expected
    assert type(options.mode) is type(expected[1]) and type(options.engine) is type(expected[2])


NUMPY_WARNING = "warning: RLS: the fast engine runs its numpy kernel (PLPIPE_RLS_KERNEL=numpy): slower, the same numbers"
BAD_LAMBDAS = [
    (["--lambda", "1.5"], "1.5 is greater than the maximum of 1"),
    (["--lambda", "0"], "0.0 is less than or equal to the minimum of 0"),
    (["--lambda", "nan"], "nan is not a finite number"),
    (["--lambda", "-inf"], "-inf is less than or equal to the minimum of 0"),
]
BAD_CHOICES = [
    (["--mode", "causal"], "'causal' is not one of 'online', 'offline'"),
    (["--engine", "numba"], "'numba' is not one of 'fast', 'filterpy'"),
]
BAD = [(command, *case) for command in ("run", "bias") for case in BAD_LAMBDAS + BAD_CHOICES]
BAD += [("batch", *case) for case in BAD_LAMBDAS]  # batch takes --lambda only


@pytest.mark.parametrize(("command", "args", "words"), BAD)
def test_bad_overrides_are_usage_errors(tmp_path, command, args, words):
    result = CliRunner().invoke(cli.main, [command, str(tmp_path), *args])
    assert result.exit_code == 2
    assert words in result.output


@pytest.mark.parametrize(("kernel", "warnings"), [(RlsKernel.NUMPY, 1), (RlsKernel.COMPILED, 0)])
def test_the_numpy_kernel_is_warned_about_once(capsys, kernel, warnings):
    cli.warn_fallback_kernel.cache_clear()
    with forced_kernel(kernel):
        cli.warn_fallback_kernel()
        cli.warn_fallback_kernel()
    cli.warn_fallback_kernel.cache_clear()
    lines = capsys.readouterr().err.splitlines()
    assert lines == [NUMPY_WARNING] * warnings


@pytest.mark.slow
def test_batch_warns_once_for_all_its_experiments(tmp_path):
    simulated = simulate_experiment(tmp_path / "sim", seed=2, duration_s=2.0, rate_hz=100.0)
    for name in ("a", "b"):
        shutil.copytree(simulated, tmp_path / "raw" / name)
    args = ["batch", str(tmp_path / "raw"), "--jobs", "1", "--processed", str(tmp_path / "p"), "--reports", str(tmp_path / "r")]
    cli.warn_fallback_kernel.cache_clear()
    with forced_kernel(RlsKernel.NUMPY):
        first = CliRunner().invoke(cli.main, args)
        cli.warn_fallback_kernel.cache_clear()
        again = CliRunner().invoke(cli.main, args)  # nothing to do: no RLS runs, no warning
    cli.warn_fallback_kernel.cache_clear()
    assert first.exit_code == 0 and again.exit_code == 0, first.output + again.output
    assert first.stderr.splitlines().count(NUMPY_WARNING) == 1 and NUMPY_WARNING not in again.stderr
    for name in ("a", "b"):
        meta = json.loads(pq.read_metadata(tmp_path / "p" / name / "bias.parquet").metadata[b"plpipe"])
        assert meta["rls"]["kernel"] == "numpy"
