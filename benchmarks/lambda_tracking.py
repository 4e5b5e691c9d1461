"""What the forgetting factor buys: lag and noise of the bias estimate when a joint bias drifts.

The numbers of docs/data-contract.md ("Choosing lambda and p0") come from::

    python -m benchmarks.lambda_tracking                 # 300 s at 100 Hz, lambda = 1, 0.9999, 0.999

A simulated weaving experiment (``plpipe simulate``, the manipulator's
gravity sag switched off so that every chain's error is a joint bias) is
written twice: as simulated, and with a ramp on one joint of PL1, whose
encoder then reads ``drift_rate * t`` more than the truth. The pipeline runs
up to the bias stage on both, once per lambda. The estimate is linear in the
data, so the difference of the two estimates is the response to the drift
alone, free of what the motion leaves unobserved; over the last third of the
log:

- *lag*: how far that response trails the drift, its mean shortfall over the
  drift rate [s]; an exponentially weighted least-squares fit of a ramp
  trails it by about ``lambda / ((1 - lambda) f_s)`` (lambda = 1: half the
  time elapsed);
- *noise*: the RMS about its best straight line of the estimate's error on
  the log without drift [rad], the price of a short memory;
- *leak*: the largest mean response of the other (constant) biases to the
  drift [rad].
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from plpipe.io.experiment import RunOptions
from plpipe.io.parquet import read_table
from plpipe.runner.pipeline import run_experiment
from plpipe.simulate.model import GravityDeflection
from plpipe.simulate.writer import simulate_experiment

SYSTEM, JOINT = "pl1", 2  # the drifting joint
PL_LOG, COUNTER_BITS = "pl.csv", 16  # the simulator's PL log and its counter width
PL_RESOLUTION_RAD = 2 * np.pi / (300_000 * 4)  # [rad/count] the simulated PL encoders (Section IV-A)
DRIFT_RAD_PER_S = 2e-5  # [rad/s] about 4 counts a second
LAMBDAS = (1.0, 0.9999, 0.999)  # [1]
DURATION_S = 300.0  # [s]
RATE_HZ = 100.0  # [Hz]
TAIL_SHARE = 1.0 / 3.0  # [1] the part of the log the lag and noise are measured over
NO_SAG = GravityDeflection(link_end_masses_kg=(0.0, 0.0, 0.0))  # every chain's error a joint bias


@dataclass(frozen=True)
class Tracking:
    """How one forgetting factor follows the ramp.

    Attributes
    ----------
    forgetting_factor : float
        lambda [1].
    lag_s : float
        Mean shortfall of the drifting joint's response over the drift rate [s].
    expected_lag_s : float
        ``lambda / ((1 - lambda) f_s)``, or half the mean time of the last third for lambda = 1 [s].
    noise_rad : float
        RMS of that joint's error about its best straight line, without drift [rad].
    leak_rad : float
        Largest mean response of the other biases to the drift [rad].
    """

    forgetting_factor: float
    lag_s: float
    expected_lag_s: float
    noise_rad: float
    leak_rad: float


def drifting_experiment(folder: Path, duration_s: float, rate_hz: float, drift_rad_per_s: float, seed: int = 0) -> Path:
    """A simulated experiment whose PL1 joint reads ``drift_rad_per_s * t`` too much (its truth.parquet unchanged)."""
    simulate_experiment(folder, seed=seed, duration_s=duration_s, rate_hz=rate_hz, deflection=NO_SAG)
    log = pd.read_csv(folder / PL_LOG)
    column = f"{SYSTEM}_{JOINT}"
    extra = np.rint(drift_rad_per_s * log["t"].to_numpy() / PL_RESOLUTION_RAD).astype(np.int64)  # direction +1
    log[column] = np.mod(log[column].to_numpy(dtype=np.int64) + extra, 1 << COUNTER_BITS)  # the counter's low bits
    log.to_csv(folder / PL_LOG, index=False)
    return folder


def expected_lag_s(forgetting_factor: float, rate_hz: float, tail_mean_t_s: float) -> float:
    """Lag of an exponentially weighted fit of a ramp: ``lambda / ((1 - lambda) f_s)``; lambda = 1 averages from the start [s]."""
    if forgetting_factor == 1.0:
        return tail_mean_t_s / 2.0
    return forgetting_factor / ((1.0 - forgetting_factor) * rate_hz)


def bias_estimates(folder: Path, forgetting_factor: float, work: Path) -> pd.DataFrame:
    """bias.parquet of the pipeline run up to the bias stage with one lambda."""
    options = RunOptions(processed_root=work / "processed", reports_root=work / "reports", forgetting_factor=forgetting_factor)
    return read_table(run_experiment(folder, options, until="bias").context.processed / "bias.parquet")


def measure(folders: tuple[Path, Path], forgetting_factor: float, drift_rad_per_s: float, rate_hz: float, work: Path) -> Tracking:
    """Lag, noise and leak of one lambda from the experiments (without drift, with drift)."""
    still, drifting = (bias_estimates(folder, forgetting_factor, work / folder.name) for folder in folders)
    t = still["t"].to_numpy()
    tail = t >= t[0] + (1.0 - TAIL_SHARE) * (t[-1] - t[0])
    column = f"{SYSTEM}_bias{JOINT}"
    truth = float(read_table(folders[0] / "truth.parquet")[f"{SYSTEM}_homing_bias{JOINT}"].iloc[0])
    error = still[column].to_numpy() - truth
    line = np.polyval(np.polyfit(t[tail], error[tail], 1), t[tail])
    response = drifting[column].to_numpy() - still[column].to_numpy()  # the true response is -drift_rad_per_s * t
    others = [c for c in still.columns if "_bias" in c and c != column]  # <system>_bias<j>
    return Tracking(
        forgetting_factor=forgetting_factor,
        lag_s=float(np.mean(response[tail] / drift_rad_per_s + t[tail])),  # response(t) = -rate (t - lag)
        expected_lag_s=expected_lag_s(forgetting_factor, rate_hz, float(np.mean(t[tail]))),
        noise_rad=float(np.sqrt(np.mean((error[tail] - line) ** 2))),
        leak_rad=max(abs(float(np.mean(drifting[c].to_numpy()[tail] - still[c].to_numpy()[tail]))) for c in others),
    )


def tracking_study(
    lambdas: Sequence[float] = LAMBDAS,
    duration_s: float = DURATION_S,
    rate_hz: float = RATE_HZ,
    drift_rad_per_s: float = DRIFT_RAD_PER_S,
) -> list[Tracking]:
    """Lag and noise of PL1's bias estimate for every lambda, on one drifting experiment."""
    with tempfile.TemporaryDirectory(prefix="plpipe-lambda-") as scratch:
        root = Path(scratch)
        folders = tuple(drifting_experiment(root / name, duration_s, rate_hz, rate) for name, rate in (("still", 0.0), ("drift", drift_rad_per_s)))
        return [measure(folders, lam, drift_rad_per_s, rate_hz, root / f"run-{lam}") for lam in lambdas]


def format_table(results: Sequence[Tracking]) -> str:
    """The Markdown table of docs/data-contract.md."""
    lines = [
        "| lambda | lag [s] | lambda / ((1 - lambda) f_s) [s] | noise without drift [urad RMS] | leak into the other biases [urad] |",
        "|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.forgetting_factor:g} | {r.lag_s:.1f} | {r.expected_lag_s:.1f} | {r.noise_rad * 1e6:.2f} | {r.leak_rad * 1e6:.0f} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the table for the given duration and rate."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.lambda_tracking", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=DURATION_S, help="log length [s]")
    parser.add_argument("--rate", type=float, default=RATE_HZ, help="reference sampling rate [Hz]")
    parser.add_argument("--drift", type=float, default=DRIFT_RAD_PER_S, help="drift rate of PL1's joint 2, not 0 [rad/s]")
    arguments = parser.parse_args(argv)
    print(f"drift {arguments.drift:g} rad/s on {SYSTEM} joint {JOINT}, {arguments.duration:g} s at {arguments.rate:g} Hz")
    print(format_table(tracking_study(LAMBDAS, arguments.duration, arguments.rate, arguments.drift)))


if __name__ == "__main__":
    main()
