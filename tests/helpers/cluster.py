"""A real Dask scheduler and workers as subprocesses on 127.0.0.1 (random free ports), for the batch tests.

Each process logs to a file (a pipe nobody reads would fill and block it);
the scheduler's address and each worker's registration are read from there.
Workers run without a nanny, one thread each, so the process that holds an
experiment's lock is the worker itself and can be killed like a crashed one.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

START_TIMEOUT_S = 60.0  # [s] a loaded machine may take long to import distributed
POLL_S = 0.02  # [s]
STOP_TIMEOUT_S = 5.0  # [s]
ADDRESS = re.compile(r"Scheduler at:\s+(tcp://127\.0\.0\.1:\d+)")


def dask_command() -> list[str]:
    """The ``dask`` command of this interpreter's environment."""
    script = Path(sys.executable).with_name("dask")
    return [str(script)] if script.exists() else [shutil.which("dask") or "dask"]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on (just now)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait_for(log: Path, pattern: re.Pattern[str], proc: subprocess.Popen) -> re.Match[str]:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        found = pattern.search(log.read_text(errors="replace")) if log.exists() else None
        if found:
            return found
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    raise RuntimeError(f"{log.name}: no {pattern.pattern!r} within {START_TIMEOUT_S} s:\n{log.read_text(errors='replace')[-2000:]}")


@dataclass
class SubprocessCluster:
    """A scheduler and its workers, each a process of the test; :meth:`stop` ends them."""

    logs: Path
    env: dict[str, str]
    scheduler: subprocess.Popen | None = None
    address: str = ""
    workers: list[subprocess.Popen] = field(default_factory=list)

    def _spawn(self, name: str, *args: str) -> tuple[subprocess.Popen, Path]:
        log = self.logs / f"{name}.log"
        with open(log, "w") as handle:
            proc = subprocess.Popen([*dask_command(), *args], stdout=handle, stderr=subprocess.STDOUT, cwd=self.logs, env=self.env)
        return proc, log

    def start_scheduler(self) -> None:
        self.scheduler, log = self._spawn("scheduler", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard")
        self.address = _wait_for(log, ADDRESS, self.scheduler).group(1)

    def add_worker(self, wait: bool = True) -> subprocess.Popen:
        """Start one more worker; wait until the scheduler has it unless told not to."""
        name = f"worker-{len(self.workers)}"
        worker, log = self._spawn(name, "worker", self.address, "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--name", name)
        self.workers.append(worker)
        if wait:
            _wait_for(log, re.compile(r"Registered to:"), worker)
        return worker

    def holder_of_a_lock(self, under: Path, timeout_s: float, lock: Path | None = None) -> tuple[subprocess.Popen, Path] | None:
        """The first live worker found holding an experiment lock (``.lock``) below ``under`` (or ``lock``), and that lock."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for worker in self.workers:
                held = _open_locks(worker.pid, under) if worker.poll() is None else []
                found = next((h for h in held if lock is None or h == lock), None)
                if found is not None:
                    return worker, found
            time.sleep(POLL_S)
        return None

    def stop(self) -> None:
        """End the workers, then the scheduler (killed if they do not leave within a few seconds)."""
        for group in (self.workers, [self.scheduler] if self.scheduler is not None else []):
            for proc in group:
                if proc.poll() is None:
                    proc.terminate()
            for proc in group:
                try:
                    proc.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


def _open_locks(pid: int, under: Path) -> list[Path]:
    """The ``.lock`` files below ``under`` that process ``pid`` has open."""
    fds = Path(f"/proc/{pid}/fd")
    try:
        targets = [os.readlink(fds / fd) for fd in os.listdir(fds)]
    except OSError:  # the process is gone, or one descriptor closed meanwhile
        return []
    return [Path(t) for t in targets if t.endswith("/.lock") and t.startswith(f"{under}/")]


def start_cluster(logs: Path, workers: int, allowed_failures: int) -> SubprocessCluster:
    """A scheduler that gives a task up after ``allowed_failures`` + 1 dead workers, and ``workers`` workers."""
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": str(allowed_failures)}
    cluster = SubprocessCluster(logs, env)
    try:
        cluster.start_scheduler()
        for _ in range(workers):
            cluster.add_worker()
    except BaseException:
        cluster.stop()
        raise
    return cluster
