"""What every stage is given: the validated config and the run options."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from plpipe.core.rls_settings import RlsEngine, RlsMode
from plpipe.io.config import ExperimentConfig, RlsConfig

DEFAULT_PROCESSED = Path("processed")
DEFAULT_REPORTS = Path("reports")


@dataclass(frozen=True)
class RunOptions:
    """Options given on the command line (or by the batch runner).

    Attributes
    ----------
    processed_root, reports_root : Path
        Roots of the outputs; each experiment gets a folder named after it.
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
    """

    processed_root: Path = DEFAULT_PROCESSED
    reports_root: Path = DEFAULT_REPORTS
    forgetting_factor: float | None = None
    mode: RlsMode | None = None
    engine: RlsEngine | None = None
    force: bool = False
    dry_run: bool = False
    rehash: bool = False


@dataclass(frozen=True)
class StageContext:
    """One experiment being processed."""

    config: ExperimentConfig
    options: RunOptions

    @property
    def processed(self) -> Path:
        """``processed/<experiment>/``."""
        return Path(self.options.processed_root).absolute() / self.config.name

    @property
    def reports(self) -> Path:
        """``reports/<experiment>/``."""
        return Path(self.options.reports_root).absolute() / self.config.name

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
