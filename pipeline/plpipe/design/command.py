"""Stage ``design``: optimal design of the passive link systems (paper Section III).

``run_design`` loads DESIGN.toml (or takes the paper's set-up), optimises
the PLs, analyses the resolution at the weaving centre (Table II) and
across the weave (Eq. 29), and returns the JSON document of
``plpipe design --json``. With an output folder it also writes::

    design.html                 self-contained report (Fig. 4, Table I, Table II analogues)
    experiment.fragment.toml    [[system]] entries of the designed PLs for experiment.toml
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from plpipe.core.kinematics import Chain
from plpipe.core.resolution import ResolutionAnalysis, resolution_at_pose
from plpipe.design import DesignPoint, DesignResult, WeaveResolution, optimise_design, weave_resolution
from plpipe.design.config import DesignConfig, load_design_config
from plpipe.design.report import DesignReport, render_design_report
from plpipe.errors import PlpipeError
from plpipe.io.atomic import atomic_write_text
from plpipe.io.toml_text import toml_value

REPORT_FILE = "design.html"
FRAGMENT_FILE = "experiment.fragment.toml"
MM_PER_M = 1e3  # [mm/m]


def design_chains(config: DesignConfig, point: DesignPoint) -> list[Chain]:
    """The manipulator then the PLs of a design, tools following the reference pose."""
    problem = config.problem
    pls = [pl.chain(spec.resolution_rad, problem.pose.phi_rad) for pl, spec in zip(point.pls, problem.pls)]
    return [problem.manipulator, *pls]


def _pl_entry(point: DesignPoint, index: int, reference_phi_rad: float) -> dict[str, Any]:
    pl = point.pls[index]
    return {
        "links_m": list(pl.links_m),
        "base_m": list(pl.base_m),
        "theta_rad": list(pl.theta_rad),
        "phi_rad": pl.phi_rad,
        "tool_angle_offset_rad": pl.tool_angle_offset_rad(reference_phi_rad),
    }


def _largest(values: np.ndarray) -> dict[str, float]:
    """``{x_max, y_max}`` of per-pose x and y values, shape (n, 2)."""
    return {"x_max": float(values[:, 0].max()), "y_max": float(values[:, 1].max())}


def weave_entry(weave: WeaveResolution) -> dict[str, Any]:
    """The worst resolution and ratio, and every PL's smallest sigma_min, across the weave (Eq. 29).

    Returns
    -------
    dict
        ``{samples, x_range_m: [low, high], resolution_m: {manipulator: {x_max,
        y_max}, mle: {x_max, y_max}}, ratio: {x_max, y_max}, min_singular_value_m:
        {<pl name>: value}}``; the ratio is the largest of the per-pose ratios [m, 1, m/rad].
    """
    return {
        "samples": int(weave.x_m.size),
        "x_range_m": [float(weave.x_m[0]), float(weave.x_m[-1])],
        "resolution_m": {"manipulator": _largest(weave.manipulator), "mle": _largest(weave.mle)},
        "ratio": _largest(weave.ratio),
        "min_singular_value_m": {name: float(values.min()) for name, values in zip(weave.pl_names, weave.singular_values_m)},
    }


def design_document(result: DesignResult, analysis: ResolutionAnalysis, weave: WeaveResolution, reference_phi_rad: float) -> dict[str, Any]:
    """The JSON document of ``plpipe design --json``.

    Parameters
    ----------
    result : DesignResult
        The optimisation outcome.
    analysis : ResolutionAnalysis
        Section III-C analysis of the optimum at the weaving centre.
    weave : WeaveResolution
        The optimum across the weave.
    reference_phi_rad : float
        Posture angle of the design pose [rad].

    Returns
    -------
    dict
        ``{<pl name>: {links_m, base_m, theta_rad, phi_rad, tool_angle_offset_rad}, ...,
        alpha, objective, objective_initial, objective_table_i, resolution_m:
        {manipulator: {x, y}, mle: {x, y}}, ratio: {x, y}, constraints: {ee_error_m,
        length_sum_m}, weave: ...}`` (``weave`` from :func:`weave_entry`);
        ``objective_table_i`` is None without a comparison design.
    """
    optimum = result.optimum
    manipulator = analysis.systems[0].covariance
    document: dict[str, Any] = {pl.name: _pl_entry(optimum, i, reference_phi_rad) for i, pl in enumerate(optimum.pls)}
    document.update(
        alpha=optimum.alpha,
        objective=optimum.objective,
        objective_initial=result.initial.objective,
        objective_table_i=None if result.comparison is None else result.comparison.objective,
        resolution_m={
            "manipulator": {"x": manipulator.resolution_x_m, "y": manipulator.resolution_y_m},
            "mle": {"x": analysis.mle.resolution_x_m, "y": analysis.mle.resolution_y_m},
        },
        ratio={"x": analysis.ratio_x, "y": analysis.ratio_y},
        constraints={"ee_error_m": optimum.ee_error_m, "length_sum_m": optimum.length_sum_error_m},
        weave=weave_entry(weave),
    )
    return document


def experiment_fragment(config: DesignConfig, point: DesignPoint) -> str:
    """``[[system]]`` entries of the designed PLs, to append after the manipulator's in experiment.toml.

    The geometry, encoders, weight (1, Eq. 7-8), tool angle offset and
    elbow are filled in; the log file, its columns and the homing angles
    depend on the experiment and are left as comments to complete.
    """
    lines = [
        "# PLs designed by `plpipe design`: append after the manipulator's [[system]] in experiment.toml",
        "# and fill in file, columns and home_rad for the experiment.",
    ]
    for chain in design_chains(config, point)[1:]:
        pulses, quadrature, gear = config.encoders[chain.name]
        entry = {
            "name": chain.name,
            "links_m": list(chain.links_m),
            "base_m": list(chain.base_m),
            "base_angle_rad": chain.base_angle_rad,
            "pulses_per_rev": pulses,
            "quadrature": quadrature,
            "gear_ratio": gear,
            "weight": chain.weight,
            "tool_angle_offset_rad": chain.tool_angle_offset_rad,
            "elbow": chain.elbow,
        }
        lines += ["", "[[system]]"] + [f"{key} = {toml_value(value)}" for key, value in entry.items()]
        columns = [f"{chain.name}_{j}" for j in range(1, chain.n_joints + 1)]
        lines += [f"# file = {toml_value(chain.name + '.csv')}", f"# columns = {toml_value(columns)}", f"# home_rad = {toml_value([0.0] * chain.n_joints)}"]
    return "\n".join(lines) + "\n"


def _report(config: DesignConfig, result: DesignResult, analysis: ResolutionAnalysis, weave: WeaveResolution, document: dict[str, Any]) -> DesignReport:
    """Everything the HTML report shows; ``analysis`` and ``weave`` are the optimum's."""
    pose = config.problem.pose
    analyses = {"initial": resolution_at_pose(design_chains(config, result.initial), pose.x_m, pose.y_m, pose.phi_rad), "optimum": analysis}
    weaves = {"optimum": weave}
    if result.comparison is not None:
        chains = design_chains(config, result.comparison)
        analyses["comparison"] = resolution_at_pose(chains, pose.x_m, pose.y_m, pose.phi_rad)
        weaves["comparison"] = weave_resolution(chains, pose, config.problem.weave)
    return DesignReport(problem=config.problem, result=result, analyses=analyses, weaves=weaves, document=document)


def analyse_design(config: DesignConfig, result: DesignResult) -> tuple[ResolutionAnalysis, WeaveResolution]:
    """The optimum's resolution at the weaving centre (Table II) and across the weave (Eq. 29)."""
    pose, chains = config.problem.pose, design_chains(config, result.optimum)
    return resolution_at_pose(chains, pose.x_m, pose.y_m, pose.phi_rad), weave_resolution(chains, pose, config.problem.weave)


def _with_file(error: PlpipeError, path: Path | None) -> PlpipeError:
    """The error naming the config file when it does not name a file yet."""
    if error.file is not None or path is None:
        return error
    return type(error)(error.message, path, error.where)


def run_design(config_path: Path | None, out_dir: Path | None) -> dict[str, Any]:
    """Design the PLs; write the report and the experiment.toml fragment under ``out_dir``.

    Parameters
    ----------
    config_path : Path or None
        DESIGN.toml; None for the paper's set-up.
    out_dir : Path or None
        Folder of ``design.html`` and ``experiment.fragment.toml`` (created
        if missing); None to write nothing.

    Returns
    -------
    dict
        The JSON document (see :func:`design_document`).

    Raises
    ------
    PlpipeError
        Bad config, infeasible set-up or a design that cannot follow the
        weave, naming the config file (when given) and key.
    """
    config = load_design_config(config_path)
    try:
        result = optimise_design(config.problem)
        analysis, weave = analyse_design(config, result)
        document = design_document(result, analysis, weave, config.problem.pose.phi_rad)
        if out_dir is not None:
            page = render_design_report(_report(config, result, analysis, weave, document))  # everything computed before writing
            atomic_write_text(Path(out_dir) / FRAGMENT_FILE, experiment_fragment(config, result.optimum))
            atomic_write_text(Path(out_dir) / REPORT_FILE, page)
    except PlpipeError as error:
        raise _with_file(error, config.path) from error
    return document


def _resolution_rows(label: str, manipulator: dict[str, float], mle: dict[str, float], ratio: dict[str, float], suffix: str) -> list[str]:
    """Rows ``<label>, x`` and ``<label>, y`` of the resolution table, values of the keys ``x<suffix>``, ``y<suffix>``."""
    return [
        f"  {label + ', ' + axis:<24}{manipulator[axis + suffix] * MM_PER_M:>12.2e}{mle[axis + suffix] * MM_PER_M:>12.2e}{ratio[axis + suffix]:>8.3f}"
        for axis in ("x", "y")
    ]


def format_design_summary(result: dict[str, Any]) -> str:
    """Human-readable summary of the JSON document of :func:`run_design`.

    Parameters
    ----------
    result : dict
        The document returned by :func:`run_design`.

    Returns
    -------
    str
        Lines of text: every PL's links, base and angles [mm, rad], alpha and
        the objectives, Table II at the weaving centre and its worst values
        across the weave (resolutions in [mm], 3 significant digits), every
        PL's smallest sigma_min across the weave [m/rad] and the constraint
        residuals [m].
    """
    names = [key for key, value in result.items() if isinstance(value, dict) and "links_m" in value]
    lines = ["designed PLs (links and base in mm, angles in rad; offset = last-link angle minus the tool's):"]
    for name in names:
        pl = result[name]
        links = ", ".join(f"{v * MM_PER_M:.1f}" for v in pl["links_m"])
        base = ", ".join(f"{v * MM_PER_M:.1f}" for v in pl["base_m"])
        theta = ", ".join(f"{v:.3f}" for v in pl["theta_rad"])
        lines.append(f"  {name}: links [{links}]  base ({base})  theta [{theta}]  phi {pl['phi_rad']:.3f}  offset {pl['tool_angle_offset_rad']:+.3f}")
    table_i = result["objective_table_i"]
    lines.append(f"alpha = {result['alpha']:.4f}")
    lines.append(
        f"objective I = {result['objective']:.4f} (initial {result['objective_initial']:.4f}, "
        f"Table I {'n/a' if table_i is None else f'{table_i:.4f}'})"
    )
    resolution, weave = result["resolution_m"], result["weave"]
    lines.append(f"{'resolution [mm]':<26}{'manipulator':>12}{'MLE fusion':>12}{'ratio':>8}")
    lines += _resolution_rows("weaving centre", resolution["manipulator"], resolution["mle"], result["ratio"], "")
    lines += _resolution_rows("worst over the weave", weave["resolution_m"]["manipulator"], weave["resolution_m"]["mle"], weave["ratio"], "_max")
    low, high = (v * MM_PER_M for v in weave["x_range_m"])
    floors = ", ".join(f"{name} {value:.4f}" for name, value in weave["min_singular_value_m"].items())
    lines.append(f"weave: {weave['samples']} poses, x {low:.1f} to {high:.1f} mm; smallest sigma_min [m/rad]: {floors}")
    constraints = result["constraints"]
    lines.append(f"constraints: end-effector error {constraints['ee_error_m']:.2e} m, length-sum error {constraints['length_sum_m']:.2e} m")
    return "\n".join(lines)
