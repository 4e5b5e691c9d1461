"""Start-up of the ``plpipe`` command: from a fresh process's start to its first stage (issue 16).

``python -m benchmarks.startup ARGS...`` runs ``plpipe ARGS...`` (e.g. ``run EXP
--force``) in this process with every stage's ``run`` replaced, as the stage
modules are imported, by a stop: at the first stage called it prints one
JSON line (the system-wide monotonic clock at that moment, the stage, how
many modules are imported and which of HEAVY) and exits. The parent
(:func:`measure_startup`) takes the monotonic clock before it starts the
process, so the start-up is the interpreter's start, every import, the
configuration and the cache decisions: all the user waits for before the
first stage begins. Best of ``repeats`` fresh processes.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

STAGE_PACKAGE = "plpipe.stages."
HEAVY = ("numpy", "pyarrow", "pandas", "scipy", "matplotlib", "jinja2", "jsonschema", "filterpy")
REPEATS = 5


def _stop(stage: str) -> Callable[..., None]:
    """A stage's ``run`` that reports the moment it is called and ends the process."""

    def run(*_: Any, **__: Any) -> None:
        report = {"first_stage_monotonic_s": time.monotonic(), "stage": stage, "modules": len(sys.modules), "heavy": [m for m in HEAVY if m in sys.modules]}
        print(json.dumps(report), flush=True)
        os._exit(0)  # no cleanup: the stage never runs

    return run


class _StageStops(importlib.abc.MetaPathFinder):
    """Finds the stage modules as usual and replaces their ``run`` once each is executed."""

    def find_spec(self, name: str, path: Any, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if not name.startswith(STAGE_PACKAGE):
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path, target)
        if spec is None or spec.loader is None:
            return spec
        execute = spec.loader.exec_module

        def exec_module(module: Any) -> None:
            execute(module)
            if callable(getattr(module, "run", None)):
                module.run = _stop(name.removeprefix(STAGE_PACKAGE))

        spec.loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def measure_startup(arguments: list[str], environment: dict[str, str], repeats: int = REPEATS) -> dict[str, Any]:
    """Start-up of ``plpipe ARGUMENTS`` in fresh processes, best of ``repeats`` (module docstring).

    Returns
    -------
    dict
        ``seconds`` (the best) [s], ``all_seconds``, and the first stage,
        module count and heavy modules of the best process.
    """
    import subprocess  # here, not at the top: the measured process imports this module too

    taken = []
    for _ in range(repeats):
        start = time.monotonic()
        completed = subprocess.run([sys.executable, "-m", "benchmarks.startup", *arguments], capture_output=True, text=True, env=environment)
        lines = completed.stdout.strip().splitlines()
        if completed.returncode != 0 or not lines:
            raise RuntimeError(f"plpipe {' '.join(arguments)} did not reach a stage ({completed.returncode}):\n{completed.stderr[-4000:]}")
        report = json.loads(lines[-1])
        stamp = report.pop("first_stage_monotonic_s")
        taken.append({**report, "seconds": stamp - start})
    best = min(taken, key=lambda r: r["seconds"])
    return {**best, "all_seconds": [r["seconds"] for r in taken], "command": ["plpipe", *arguments]}


def main() -> None:
    """Run the plpipe command line with the stage stops installed."""
    sys.meta_path.insert(0, _StageStops())
    from plpipe.cli import main as plpipe

    plpipe(sys.argv[1:], prog_name="plpipe")


if __name__ == "__main__":
    main()
