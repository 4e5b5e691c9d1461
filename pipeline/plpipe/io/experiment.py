"""What every stage is given: the validated config and the run options."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from plpipe.core.rls_settings import RlsEngine, RlsMode
from plpipe.errors import ConfigError
from plpipe.io.config import ExperimentConfig, RlsConfig

DEFAULT_PROCESSED = Path("processed")
DEFAULT_REPORTS = Path("reports")


@dataclass(frozen=True)
class RunOptions:
    """Options given on the command line (or by the batch runner).

    Attributes
    ----------
    processed_root, reports_root : Path
        Roots of the outputs; each experiment gets a folder there (see
        :func:`output_subpath`).
    raw_root : Path, optional
        The root of the lab's raw tree: outputs mirror the experiment
        folder's path below it (``raw/2026-01/run1`` ->
        ``processed/2026-01/run1``). None: named after the folder alone.
    forgetting_factor : float, optional
        Overrides ``[rls] lambda``; already checked (``io.config.check_forgetting_factor``).
    mode : RlsMode, optional
        Overrides ``[rls] mode``.
    engine : RlsEngine, optional
        Overrides ``[rls] engine``.
    force : bool
        Rerun stages even when their inputs are unchanged.
    dry_run : bool
        Only say which stages would run, and why.
    rehash : bool
        Verify every input and output by content, not by size and
        modification time (a file replaced with its old size and mtime).
    report_worker : bool
        Draw half of the report's figures in a forked worker process. That
        pays only while a core is idle (``plpipe run``); a batch whose
        processes already fill the cores turns it off. The files are the
        same either way.
    """

    processed_root: Path = DEFAULT_PROCESSED
    reports_root: Path = DEFAULT_REPORTS
    raw_root: Path | None = None
    forgetting_factor: float | None = None
    mode: RlsMode | None = None
    engine: RlsEngine | None = None
    force: bool = False
    dry_run: bool = False
    rehash: bool = False
    report_worker: bool = True


def output_subpath(folder: str | Path, raw_root: str | Path | None) -> Path:
    """Where an experiment's outputs go below the processed and reports roots.

    The folder's path relative to ``raw_root`` (``2026-01/run1``), so that
    folders of equal names in different branches of a lab's tree stay
    apart; the folder's name alone when no root is given or the folder is
    the root itself.

    Raises
    ------
    ConfigError
        The folder is not inside ``raw_root``.
    """
    folder = Path(folder).resolve()
    if raw_root is None:
        return Path(folder.name)
    root = Path(raw_root).resolve()
    if not folder.is_relative_to(root):
        raise ConfigError(f"the experiment folder is not inside the raw root {root}", folder, "--raw-root")
    return Path(folder.name) if folder == root else folder.relative_to(root)


@dataclass(frozen=True)
class StageContext:
    """One experiment being processed."""

    config: ExperimentConfig
    options: RunOptions

    @property
    def label(self) -> str:
        """The experiment's name in outputs: its path below the raw root (``2026-01/run1``), or its folder's name."""
        return output_subpath(self.config.folder, self.options.raw_root).as_posix()

    @property
    def processed(self) -> Path:
        """``processed/<label>/``."""
        return Path(self.options.processed_root).absolute() / self.label

    @property
    def reports(self) -> Path:
        """``reports/<label>/``."""
        return Path(self.options.reports_root).absolute() / self.label

    @property
    def rls(self) -> RlsConfig:
        """The RLS settings with the command-line overrides applied."""
        overrides = {
            "forgetting_factor": self.options.forgetting_factor,
            "mode": self.options.mode,
            "engine": self.options.engine,
        }
        return replace(self.config.rls, **{k: v for k, v in overrides.items() if v is not None})

    def geometry_params(self) -> list[dict[str, Any]]:
        """Every system's geometry and encoder resolution (what positions depend on)."""
        return [
            {
                "name": s.name, "links_m": s.links_m, "base_m": s.base_m, "base_angle_rad": s.base_angle_rad,
                "resolution_rad": s.resolution_rad, "weight": s.weight,
                "tool_angle_offset_rad": s.tool_angle_offset_rad, "elbow": s.elbow,
            }
            for s in self.config.systems
        ]

    def rls_params(self) -> dict[str, Any]:
        """The RLS settings in force and every system's prior variance."""
        return {**asdict(self.rls), "rls_p0": [s.rls_p0 for s in self.config.systems]}
