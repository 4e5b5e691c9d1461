"""benchmarks.peak: the peak resident set of the measured process, however it leaves."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from benchmarks.peak import PEAK_FILE_ENV

ROOT = Path(__file__).resolve().parents[1]
LEAVES = {
    "returns": "import numpy as np; a = np.ones(50_000_000)",
    "os._exit": "import os, numpy as np; a = np.ones(50_000_000); os._exit(3)",
    "a forked child leaves last": (
        "import os, time, numpy as np\n"
        "a = np.ones(50_000_000)\n"
        "if os.fork() == 0:\n"
        "    time.sleep(0.5)\n"
        "    os._exit(0)\n"  # after its parent: it must not write the parent's peak file
        "b = np.ones(50_000_000)\n"
        "os._exit(3)\n"
    ),
}


@pytest.mark.parametrize("how", list(LEAVES))
def test_the_peak_is_the_measured_processs_own(tmp_path, how):
    (tmp_path / "leaver.py").write_text(LEAVES[how])
    peak = tmp_path / "peak.json"
    done = subprocess.run([sys.executable, "-m", "benchmarks.peak", "leaver"], cwd=ROOT, timeout=60,
                          env={"PYTHONPATH": f"{tmp_path}:{ROOT}", PEAK_FILE_ENV: str(peak), "PATH": "/usr/bin:/bin"})
    assert done.returncode == (0 if how == "returns" else 3)
    time.sleep(1.0 if how == "a forked child leaves last" else 0.0)
    expected_mb = 400 * (2 if how == "a forked child leaves last" else 1)  # 50M float64 = 400 MB each
    assert json.loads(peak.read_text())["self_mb"] > 0.95 * expected_mb


def test_what_earlier_steps_left_to_write_back_is_flushed_before_the_clock_starts(monkeypatch):
    """run_measured syncs first, untimed: the baseline does not fsync, and its writeback must not land in the next process's time."""
    from benchmarks import measure

    calls = []
    clock = measure.time.perf_counter
    monkeypatch.setattr(measure.os, "sync", lambda: calls.append("sync"))
    monkeypatch.setattr(measure.time, "perf_counter", lambda: calls.append("clock") or clock())
    measured = measure.run_measured(measure.python_command("-c", "pass"))
    assert measured.returncode == 0 and calls[:2] == ["sync", "clock"]
