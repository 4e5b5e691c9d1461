"""Wall time and peak resident set of a command run as a separate process.

The wall time is measured here, from start to exit. The peak resident set
is reported by the process itself (see :mod:`benchmarks.peak`: the kernel's
``wait4`` figure would include this process's own resident set): a command
run through ``python -m benchmarks.peak`` writes it to a file named in its
environment, and the drivers of :mod:`benchmarks.driver` print it in their
JSON line.
"""

from __future__ import annotations

import compileall
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from benchmarks.peak import PEAK_FILE_ENV

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIR = REPO_ROOT / "pipeline" / "plpipe"


def compile_bytecode(package_dir: Path = PACKAGE_DIR) -> None:
    """Write the bytecode (.pyc) of every module of the package, afresh.

    pip does this when it installs a wheel, so a user's ``plpipe`` loads
    bytecode. The checkout is an editable install: a module edited since its
    last .pyc, or run under PYTHONDONTWRITEBYTECODE (set on this project's
    machine), would be compiled again in every timed process, and the
    start-up would measure the compiler. The suite calls this first.
    Forced: compileall's own test of freshness compares the modification
    second only, and misses an edit within the second its .pyc was written
    (which the import system, comparing the size too, does not miss).
    """
    if not compileall.compile_dir(str(package_dir), quiet=1, force=True):
        raise RuntimeError(f"could not compile the modules under {package_dir}")


@dataclass(frozen=True)
class Measurement:
    """One measured process.

    Attributes
    ----------
    command : tuple of str
        What ran.
    seconds : float
        Wall time from start to exit [s].
    peak_rss_mb : float or None
        Peak resident set of the process, or of its largest child if larger
        [MB, 10^6 bytes]; None when the command did not report it.
    returncode : int
        Exit status (negative: killed by that signal).
    stdout, stderr : str
        Its output.
    """

    command: tuple[str, ...]
    seconds: float
    peak_rss_mb: float | None
    returncode: int
    stdout: str
    stderr: str

    def json_line(self) -> dict:
        """The last line of stdout parsed as JSON (the drivers' report)."""
        lines = self.stdout.strip().splitlines()
        if self.returncode != 0 or not lines:
            raise RuntimeError(f"{' '.join(self.command)} failed ({self.returncode}):\n{self.stderr[-4000:]}")
        return json.loads(lines[-1])


def environment(peak_file: Path | None = None, extra: dict[str, str] | None = None) -> dict[str, str]:
    """The current environment with the repository on PYTHONPATH, where to write the peak (if given), and ``extra``."""
    env = {**os.environ, **(extra or {})}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    if peak_file is not None:
        env[PEAK_FILE_ENV] = str(peak_file)
    return env


def _reported_peak(peak_file: Path) -> float | None:
    if not peak_file.is_file() or not peak_file.read_text():
        return None
    peak = json.loads(peak_file.read_text())
    return max(peak["self_mb"], peak["children_mb"])


def run_measured(command: list[str], cwd: Path | None = None, extra_env: dict[str, str] | None = None) -> Measurement:
    """Run ``command`` to completion; measure its wall time and read its reported peak RSS.

    Parameters
    ----------
    command : list of str
        Program and arguments.
    cwd : Path, optional
        Working directory (default: the repository root).
    extra_env : dict, optional
        Variables added to its environment.

    Returns
    -------
    Measurement
    """
    with tempfile.TemporaryDirectory(prefix="plpipe-bench-") as scratch:
        peak_file = Path(scratch) / "peak.json"
        with open(Path(scratch) / "out", "w+b") as out, open(Path(scratch) / "err", "w+b") as err:
            os.sync()  # untimed: what earlier steps left to write back (the baseline does not fsync) is not this one's
            start = time.perf_counter()
            completed = subprocess.run(command, stdout=out, stderr=err, cwd=cwd or REPO_ROOT, env=environment(peak_file, extra_env))
            seconds = time.perf_counter() - start
            out.seek(0)
            err.seek(0)
            return Measurement(
                tuple(command), seconds, _reported_peak(peak_file), completed.returncode,
                out.read().decode(errors="replace"), err.read().decode(errors="replace"),
            )


def python_command(*arguments: str) -> list[str]:
    """This interpreter with the given arguments."""
    return [sys.executable, *arguments]


def peak_command(module: str, *arguments: str) -> list[str]:
    """``python -m MODULE ARGS`` run through :mod:`benchmarks.peak`, so that it reports its peak RSS."""
    return python_command("-m", "benchmarks.peak", module, *arguments)
