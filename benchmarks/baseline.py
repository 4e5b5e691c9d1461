"""The baseline: what a competent user writes without plpipe (issue 7).

pandas reads the raw logs; numpy unwraps the counters, turns counts into
angles, interpolates the passive link systems (PL) and the lasers onto the
manipulator's timeline, and computes forward kinematics, the Jacobian and
the resolution covariance (Eq. 1-5) and the MLE (Eq. 11-12, ``np.linalg.inv``
on stacks of 2x2 matrices); filterpy's KalmanFilter, one sample at a time,
estimates the joint-angle biases (Eq. 32-34: F = I, Q = 0, R = I,
alpha = 1/sqrt(lambda), P0 = diag(p0)); the corrected angles (Eq. 35) go
through the same kinematics and fusion again, and the Table III means close
the computation.

Nothing here imports plpipe: the settings come from experiment.toml read
with tomllib, the way a user's script would read them.

The filterpy loop costs tens of microseconds per sample, so on long logs it
is run on the first ``rls_samples`` samples only and its time is
extrapolated linearly (its cost per sample does not depend on n); the
remaining samples are corrected with the last estimate, which keeps the
work of the correction phase identical.
"""

from __future__ import annotations

import math
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from filterpy.kalman import KalmanFilter

CONFIG_NAME = "experiment.toml"
TWO_PI = 2.0 * np.pi  # [rad] per revolution
M_PER_MM = 1e-3  # [m/mm]
DEFAULT_LAMBDA = 1.0 - 1e-6  # forgetting factor (Eq. 36)
DEFAULT_P0 = 0.15  # [rad^2] prior variance of every joint bias (Eq. 36)
PHASES = ("read", "positions", "fuse", "rls", "correct", "means")  # in order


@dataclass(frozen=True)
class ChainLog:
    """One link system as experiment.toml describes it.

    Attributes
    ----------
    name : str
        System name.
    file : Path
        Its log (CSV or Parquet).
    time_column : str
        Column of the sample times [s].
    columns : tuple of str, length k
        Count columns, base joint first.
    links_m : ndarray, shape (k,)
        Link lengths [m].
    base_m : ndarray, shape (2,)
        Base position [m].
    base_angle_rad : float
        Base frame angle [rad].
    home_rad : ndarray, shape (k,)
        Joint angles at count 0 [rad].
    direction : ndarray, shape (k,)
        Counting sense of each joint (+1 or -1).
    resolution_rad : float
        Encoder resolution [rad/count].
    counter_bits : int
        Width of the hardware counter (0: absolute counts).
    weight : float
        Weight n of the MLE (Eq. 6) [1].
    p0 : float
        Prior variance of each of its joint biases [rad^2].
    """

    name: str
    file: Path
    time_column: str
    columns: tuple[str, ...]
    links_m: np.ndarray
    base_m: np.ndarray
    base_angle_rad: float
    home_rad: np.ndarray
    direction: np.ndarray
    resolution_rad: float
    counter_bits: int
    weight: float
    p0: float


@dataclass(frozen=True)
class Setup:
    """Everything the baseline reads from experiment.toml.

    Attributes
    ----------
    chains : tuple of ChainLog
        The reference (manipulator) first.
    laser_file : Path
        The laser log.
    laser_time_column : str
        Its time column [s].
    laser_columns : tuple of str
        One reading column per sensor.
    laser_y_at_zero_m : ndarray, shape (s,)
        y at which each sensor reads zero [m].
    laser_sign : ndarray, shape (s,)
        +1 or -1 per sensor.
    laser_m_per_unit : float
        Metres per logged unit [m].
    forgetting_factor : float
        lambda (Eq. 34) [1].
    t_start, t_end : float or None
        Window of the Table III means [s].
    """

    chains: tuple[ChainLog, ...]
    laser_file: Path
    laser_time_column: str
    laser_columns: tuple[str, ...]
    laser_y_at_zero_m: np.ndarray
    laser_sign: np.ndarray
    laser_m_per_unit: float
    forgetting_factor: float
    t_start: float | None
    t_end: float | None


def _chain(entry: dict[str, Any], folder: Path, p0: float) -> ChainLog:
    k = len(entry["links_m"])
    counts_per_rev = entry["pulses_per_rev"] * entry.get("quadrature", 4) * entry.get("gear_ratio", 1)
    return ChainLog(
        name=entry["name"],
        file=folder / entry["file"],
        time_column=entry.get("time_column", "t"),
        columns=tuple(entry["columns"]),
        links_m=np.asarray(entry["links_m"], dtype=float),
        base_m=np.asarray(entry.get("base_m", (0.0, 0.0)), dtype=float),
        base_angle_rad=float(entry.get("base_angle_rad", 0.0)),
        home_rad=np.asarray(entry["home_rad"], dtype=float),
        direction=np.asarray(entry.get("direction", [1] * k), dtype=float),
        resolution_rad=TWO_PI / counts_per_rev,  # r = 2 pi / (pulses x quadrature x gear)  (Section IV-A)
        counter_bits=int(entry.get("counter_bits", 0)),
        weight=float(entry.get("weight", 1.0)),
        p0=float(entry.get("rls_p0", p0)),
    )


def read_setup(folder: str | Path) -> Setup:
    """Read experiment.toml of an experiment folder.

    Parameters
    ----------
    folder : str or Path
        The experiment folder.

    Returns
    -------
    Setup
    """
    folder = Path(folder)
    document = tomllib.loads((folder / CONFIG_NAME).read_text(encoding="utf-8"))
    rls = document.get("rls", {})
    laser = document["laser"]
    sensors = laser["sensor"]
    check = document.get("check", {})
    return Setup(
        chains=tuple(_chain(entry, folder, float(rls.get("p0", DEFAULT_P0))) for entry in document["system"]),
        laser_file=folder / laser["file"],
        laser_time_column=laser.get("time_column", "t"),
        laser_columns=tuple(s["column"] for s in sensors),
        laser_y_at_zero_m=np.asarray([s["y_at_zero_m"] for s in sensors], dtype=float),
        laser_sign=np.asarray([s.get("sign", 1) for s in sensors], dtype=float),
        laser_m_per_unit=M_PER_MM if laser.get("unit", "mm") == "mm" else 1.0,
        forgetting_factor=float(rls.get("lambda", DEFAULT_LAMBDA)),
        t_start=check.get("t_start"),
        t_end=check.get("t_end"),
    )


# --- reading and conditioning the logs -------------------------------------------------


def read_log(path: Path, columns: list[str]) -> pd.DataFrame:
    """The named columns of a CSV or Parquet log."""
    if path.suffix.lower() == ".parquet":
        return pd.read_parquet(path, columns=columns)
    return pd.read_csv(path, usecols=columns)


def unwrap_counter(logged: np.ndarray, bits: int) -> np.ndarray:
    """Absolute counts from the low ``bits`` bits of a counter (0: already absolute).

    Parameters
    ----------
    logged : ndarray, shape (n,)
        Logged counter values [count].
    bits : int
        Counter width.

    Returns
    -------
    ndarray of int64, shape (n,)
        Absolute counts [count].
    """
    logged = np.asarray(logged, dtype=np.int64)
    if bits == 0:
        return logged
    modulus, half = 1 << bits, 1 << (bits - 1)
    first = (logged[0] + half) % modulus - half  # signed start value
    steps = (np.diff(logged) + half) % modulus - half  # each step into [-2^(B-1), 2^(B-1))
    return first + np.concatenate([[0], np.cumsum(steps)])


def chain_angles(chain: ChainLog, frame: pd.DataFrame) -> np.ndarray:
    """Joint angles ``theta = home + direction * count * r``, shape (n, k) [rad]."""
    counts = np.column_stack([unwrap_counter(frame[c].to_numpy(), chain.counter_bits) for c in chain.columns])
    return chain.home_rad + chain.direction * chain.resolution_rad * counts


def on_timeline(timeline: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation of the columns of ``values`` (m, c) onto ``timeline``; NaN outside."""
    return np.column_stack([np.interp(timeline, t, values[:, j], left=np.nan, right=np.nan) for j in range(values.shape[1])])


@dataclass(frozen=True)
class Logs:
    """The conditioned logs on the reference timeline.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Timeline [s].
    theta : dict of str to ndarray, shape (n, k)
        Joint angles of every system [rad].
    yr_lo, yr_hi : ndarray, shape (n,)
        Range of the true y seen by the lasers (Eq. 31) [m].
    """

    t: np.ndarray
    theta: dict[str, np.ndarray]
    yr_lo: np.ndarray
    yr_hi: np.ndarray


def read_logs(setup: Setup) -> Logs:
    """Read every log once, condition it and put it on the reference timeline."""
    wanted: dict[Path, list[str]] = {}
    for chain in setup.chains:
        wanted.setdefault(chain.file, []).extend([chain.time_column, *chain.columns])
    frames = {path: read_log(path, list(dict.fromkeys(columns))) for path, columns in wanted.items()}
    reference = setup.chains[0]
    timeline = frames[reference.file][reference.time_column].to_numpy(dtype=float)
    angles = {reference.name: chain_angles(reference, frames[reference.file])}
    keep = np.ones(timeline.size, dtype=bool)
    for chain in setup.chains[1:]:
        frame = frames[chain.file]
        t = frame[chain.time_column].to_numpy(dtype=float)
        keep &= (timeline >= t[0]) & (timeline <= t[-1])  # inside this log's span
        angles[chain.name] = on_timeline(timeline, t, chain_angles(chain, frame))
    timeline = timeline[keep]
    laser = read_log(setup.laser_file, [setup.laser_time_column, *setup.laser_columns])
    readings = laser[list(setup.laser_columns)].to_numpy(dtype=float) * setup.laser_m_per_unit
    y_seen = setup.laser_y_at_zero_m + setup.laser_sign * readings  # y = y0 + sign * reading
    y_on_timeline = on_timeline(timeline, laser[setup.laser_time_column].to_numpy(dtype=float), y_seen)
    return Logs(
        t=timeline,
        theta={name: values[keep] for name, values in angles.items()},
        yr_lo=y_on_timeline.min(axis=1),  # Eq. 31
        yr_hi=y_on_timeline.max(axis=1),
    )


# --- kinematics and fusion -------------------------------------------------------------------


@dataclass(frozen=True)
class Pose:
    """End-effector of one system per sample (Eq. 1-5).

    Attributes
    ----------
    xy : ndarray, shape (n, 2)
        Position [m].
    phi : ndarray, shape (n,)
        Posture angle [rad].
    jacobian : ndarray, shape (n, 2, k)
        d(x, y)/d(theta) [m/rad].
    covariance : ndarray, shape (n, 2, 2)
        Resolution covariance ``r^2 J J^T`` [m^2].
    """

    xy: np.ndarray
    phi: np.ndarray
    jacobian: np.ndarray
    covariance: np.ndarray


def chain_pose(chain: ChainLog, theta: np.ndarray) -> Pose:
    """Forward kinematics, Jacobian and resolution covariance of one system.

    Parameters
    ----------
    chain : ChainLog
        Geometry and resolution.
    theta : ndarray, shape (n, k)
        Joint angles [rad].

    Returns
    -------
    Pose
    """
    a = chain.base_angle_rad + np.cumsum(theta, axis=1)  # absolute link angles
    lc = chain.links_m * np.cos(a)  # l_j cos a_j
    ls = chain.links_m * np.sin(a)  # l_j sin a_j
    xy = chain.base_m + np.column_stack([lc.sum(axis=1), ls.sum(axis=1)])  # x = x0 + sum l_j (cos, sin) a_j
    jacobian = np.stack(
        [-np.cumsum(ls[:, ::-1], axis=1)[:, ::-1], np.cumsum(lc[:, ::-1], axis=1)[:, ::-1]], axis=1
    )  # column j: sum over links m >= j (Eq. 2)
    covariance = chain.resolution_rad**2 * jacobian @ jacobian.transpose(0, 2, 1)  # J R R^T J^T (Eq. 5)
    return Pose(xy, a[:, -1], jacobian, covariance)


def fuse(points: np.ndarray, covariances: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MLE of N systems' positions (Eq. 11-12).

    Parameters
    ----------
    points : ndarray, shape (N, n, 2)
        Positions [m].
    covariances : ndarray, shape (N, n, 2, 2)
        Resolution covariances [m^2].
    weights : ndarray, shape (N,)
        Weights n_i [1].

    Returns
    -------
    xbar : ndarray, shape (n, 2)
        Fused position [m].
    covariance : ndarray, shape (n, 2, 2)
        ``Sigma = (sum n_i Sigma_i^-1)^-1`` [m^2].
    """
    information = weights[:, None, None, None] * np.linalg.inv(covariances)  # n_i Sigma_i^-1
    covariance = np.linalg.inv(information.sum(axis=0))  # Eq. 12
    xbar = covariance @ (information @ points[..., None]).sum(axis=0)  # Eq. 11
    return xbar[..., 0], covariance


def regressors(poses: list[Pose]) -> tuple[np.ndarray, np.ndarray]:
    """H (n, 2 (N - 1), p) and z (n, 2 (N - 1)) of Eq. 32-33: ``J_0 d0 - J_i di = x_i - x_0``."""
    n = poses[0].xy.shape[0]
    widths = [pose.jacobian.shape[2] for pose in poses]
    starts = np.cumsum([0, *widths])
    H = np.zeros((n, 2 * (len(poses) - 1), starts[-1]))
    for i in range(1, len(poses)):
        H[:, 2 * i - 2 : 2 * i, : widths[0]] = poses[0].jacobian
        H[:, 2 * i - 2 : 2 * i, starts[i] : starts[i + 1]] = -poses[i].jacobian
    z = np.concatenate([pose.xy - poses[0].xy for pose in poses[1:]], axis=1)
    return H, z


def rls_filterpy(H: np.ndarray, z: np.ndarray, forgetting_factor: float, prior_variance: np.ndarray) -> np.ndarray:
    """Joint-angle biases by filterpy's KalmanFilter, one sample at a time (Eq. 34).

    Parameters
    ----------
    H : ndarray, shape (m, q, p)
        Regressors [m/rad].
    z : ndarray, shape (m, q)
        Position differences [m].
    forgetting_factor : float
        lambda [1].
    prior_variance : ndarray, shape (p,)
        Diagonal of P0 [rad^2].

    Returns
    -------
    ndarray, shape (m, p)
        Theta after each sample [rad].
    """
    p, q = H.shape[2], H.shape[1]
    kf = KalmanFilter(dim_x=p, dim_z=q)
    kf.F = np.eye(p)  # the biases are constant
    kf.Q = np.zeros((p, p))
    kf.R = np.eye(q)  # unit weights of Eq. 34
    kf.alpha = 1.0 / math.sqrt(forgetting_factor)  # predict: P <- P / lambda (fading memory)
    kf.P = np.diag(prior_variance)
    history = np.empty((H.shape[0], p))
    for n in range(H.shape[0]):
        kf.predict()
        kf.update(z[n], H=H[n])
        history[n] = kf.x[:, 0]
    return history


# --- the whole computation, timed phase by phase ---------------------------------------------


@dataclass(frozen=True)
class Fused:
    """MLE position (n, 2) [m] and covariance (n, 2, 2) [m^2]."""

    xy: np.ndarray
    covariance: np.ndarray


@dataclass(frozen=True)
class BaselineRun:
    """Results of the baseline and the wall time of each phase.

    Attributes
    ----------
    logs : Logs
    poses : dict of str to Pose
        At the measured angles.
    fused : Fused
    bias : ndarray, shape (rls_samples, p)
        Theta after each of the first rls_samples samples [rad].
    corrected : dict of str to ndarray, shape (n, 2)
        Bias-corrected positions of every system and ``"mle"`` [m].
    means : dict
        ``true_range_m`` and, per system and ``"mle"``, ``mean_y_before_m``
        and ``mean_y_after_m`` (Table III) [m].
    rls_samples : int
        Samples the filterpy loop ran on.
    seconds : dict of str to float
        Wall time of each phase (PHASES), ``rls`` extrapolated to all samples [s].
    rls_note : str
        How the RLS time was obtained.
    """

    logs: Logs
    poses: dict[str, Pose]
    fused: Fused
    bias: np.ndarray
    corrected: dict[str, np.ndarray]
    means: dict[str, Any]
    rls_samples: int
    seconds: dict[str, float] = field(default_factory=dict)
    rls_note: str = ""

    @property
    def samples(self) -> int:
        """Samples n on the timeline."""
        return int(self.logs.t.size)

    @property
    def rls_complete(self) -> bool:
        """Whether the filterpy loop ran over the whole log."""
        return self.rls_samples == self.samples

    @property
    def total_seconds(self) -> float:
        """Sum of the phase times [s]."""
        return float(sum(self.seconds.values()))


def _timed(seconds: dict[str, float], phase: str, work: Callable[[], Any]) -> Any:
    start = time.perf_counter()
    value = work()
    seconds[phase] = time.perf_counter() - start
    return value


def _positions(setup: Setup, theta: dict[str, np.ndarray]) -> dict[str, Pose]:
    return {chain.name: chain_pose(chain, theta[chain.name]) for chain in setup.chains}


def _fuse(setup: Setup, poses: dict[str, Pose]) -> Fused:
    points = np.stack([pose.xy for pose in poses.values()])
    covariances = np.stack([pose.covariance for pose in poses.values()])
    return Fused(*fuse(points, covariances, np.asarray([chain.weight for chain in setup.chains])))


def _prior_variance(setup: Setup) -> np.ndarray:
    return np.concatenate([np.full(chain.links_m.size, chain.p0) for chain in setup.chains])


def _held(bias: np.ndarray, samples: int) -> np.ndarray:
    """Bias per sample: the estimates, then the last one held."""
    full = np.empty((samples, bias.shape[1]))
    full[: bias.shape[0]] = bias
    full[bias.shape[0] :] = bias[-1]
    return full


def _corrected(setup: Setup, logs: Logs, bias: np.ndarray) -> tuple[dict[str, Pose], Fused]:
    """Poses and MLE at ``theta + dtheta`` (Eq. 35)."""
    starts = np.cumsum([0, *[chain.links_m.size for chain in setup.chains]])
    theta = {chain.name: logs.theta[chain.name] + bias[:, starts[i] : starts[i + 1]] for i, chain in enumerate(setup.chains)}
    poses = _positions(setup, theta)
    return poses, _fuse(setup, poses)


def table_iii(setup: Setup, logs: Logs, before: dict[str, np.ndarray], after: dict[str, np.ndarray]) -> dict[str, Any]:
    """Means of y over the check window before and after bias removal, and the true range (Table III)."""
    mask = np.isfinite(logs.yr_lo) & np.isfinite(logs.yr_hi)
    if setup.t_start is not None:
        mask &= logs.t >= setup.t_start
    if setup.t_end is not None:
        mask &= logs.t <= setup.t_end
    means = {"true_range_m": [float(logs.yr_lo[mask].mean()), float(logs.yr_hi[mask].mean())]}
    for name in before:
        means[name] = {"mean_y_before_m": float(before[name][mask, 1].mean()), "mean_y_after_m": float(after[name][mask, 1].mean())}
    return means


def run_baseline(folder: str | Path, rls_samples: int | None = None) -> BaselineRun:
    """Run the whole baseline on an experiment folder, timing each phase.

    Parameters
    ----------
    folder : str or Path
        The experiment folder.
    rls_samples : int, optional
        Run the filterpy loop on the first rls_samples (at least 1) samples
        and extrapolate its time; None: the whole log.

    Returns
    -------
    BaselineRun
    """
    setup = read_setup(folder)
    seconds: dict[str, float] = {}
    logs = _timed(seconds, "read", lambda: read_logs(setup))
    n = logs.t.size
    run = n if rls_samples is None else max(1, min(n, rls_samples))
    poses = _timed(seconds, "positions", lambda: _positions(setup, logs.theta))
    fused = _timed(seconds, "fuse", lambda: _fuse(setup, poses))
    start = time.perf_counter()
    H, z = regressors(list(poses.values()))
    built = time.perf_counter()
    bias = rls_filterpy(H[:run], z[:run], setup.forgetting_factor, _prior_variance(setup))
    looped = time.perf_counter()
    del H, z
    seconds["rls"] = (built - start) + (looped - built) * n / run  # loop time scaled to all samples
    note = "whole log" if run == n else f"filterpy loop timed on {run} samples, extrapolated to {n}"
    held = _held(bias, n)
    corrected_poses, corrected_fused = _timed(seconds, "correct", lambda: _corrected(setup, logs, held))
    before = {**{name: pose.xy for name, pose in poses.items()}, "mle": fused.xy}
    after = {**{name: pose.xy for name, pose in corrected_poses.items()}, "mle": corrected_fused.xy}
    means = _timed(seconds, "means", lambda: table_iii(setup, logs, before, after))
    return BaselineRun(logs, poses, fused, bias, after, means, run, seconds, note)
