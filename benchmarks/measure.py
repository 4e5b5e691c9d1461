"""Wall time and peak resident set of a command run as a separate process.

The peak comes from ``os.wait4``: the kernel's high-water mark of the
child's resident set, and of any of its own children it waited for (a
process pool's workers), whichever is largest.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
BYTES_PER_KIB = 1024  # ru_maxrss is in KiB on Linux
BYTES_PER_MB = 1e6


@dataclass(frozen=True)
class Measurement:
    """One measured process.

    Attributes
    ----------
    command : tuple of str
        What ran.
    seconds : float
        Wall time from start to exit [s].
    peak_rss_mb : float
        Peak resident set [MB, 10^6 bytes].
    returncode : int
        Exit status (negative: killed by that signal).
    stdout, stderr : str
        Its output.
    """

    command: tuple[str, ...]
    seconds: float
    peak_rss_mb: float
    returncode: int
    stdout: str
    stderr: str

    def json_line(self) -> dict:
        """The last line of stdout parsed as JSON (the drivers' report)."""
        lines = self.stdout.strip().splitlines()
        if self.returncode != 0 or not lines:
            raise RuntimeError(f"{' '.join(self.command)} failed ({self.returncode}):\n{self.stderr[-4000:]}")
        return json.loads(lines[-1])


def maxrss_mb(usage: resource.struct_rusage) -> float:
    """``ru_maxrss`` of a rusage as MB."""
    return usage.ru_maxrss * BYTES_PER_KIB / BYTES_PER_MB


def environment() -> dict[str, str]:
    """The current environment with the repository on PYTHONPATH (so ``-m benchmarks....`` imports)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def run_measured(command: list[str], cwd: Path | None = None) -> Measurement:
    """Run ``command`` to completion; measure its wall time and peak RSS.

    Parameters
    ----------
    command : list of str
        Program and arguments.
    cwd : Path, optional
        Working directory (default: the repository root).

    Returns
    -------
    Measurement
    """
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        process = subprocess.Popen(command, stdout=out, stderr=err, cwd=cwd or REPO_ROOT, env=environment())
        _, status, usage = os.wait4(process.pid, 0)
        seconds = time.perf_counter() - start
        process.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
        out.seek(0)
        err.seek(0)
        return Measurement(
            tuple(command), seconds, maxrss_mb(usage), process.returncode, out.read().decode(errors="replace"), err.read().decode(errors="replace")
        )


def python_command(*arguments: str) -> list[str]:
    """This interpreter with the given arguments."""
    return [sys.executable, *arguments]
