"""Benchmark of the RLS bias removal engines (paper Section IV-C, Eq. 34).

The problem: three chains of the paper (Table I), 9 unknowns and 4 equations
per sample, a smooth excited weaving-like motion, injected joint biases and
encoder quantisation. The FAST engine runs on every sample; the filterpy
loop runs on the first ``--filterpy-samples`` samples and its time is
extrapolated linearly (its cost per sample does not depend on n). The
agreement of the two engines is measured on that subsample for each
forgetting factor.

Run ``python benchmarks/bench_rls.py [--samples N]``; the result goes to
benchmarks/results/bench_rls.json. ``run(samples)`` returns the same dict.
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc
from pathlib import Path

import numpy as np
from plpipe.core.kinematics import Chain, encoder_resolution, forward_kinematics, position_jacobian
from plpipe.core.resolution import chain_joint_angles
from plpipe.core.rls import bias_regressors, rls_update
from plpipe.core.rls_settings import RlsEngine
from plpipe.core.rls_state import rls_initial_state
from plpipe.io.atomic import atomic_write_text

RESULT_PATH = Path(__file__).parent / "results" / "bench_rls.json"
DEFAULT_SAMPLES = 1_000_000
FILTERPY_SAMPLES = 50_000  # samples the filterpy loop is timed on
AGREEMENT_SAMPLES = 20_000  # samples of each extra forgetting factor's engine comparison
TARGET_RATIO = 25.0  # [1] FAST must be at least this much faster than the filterpy loop
PAPER_LAMBDA = 1.0 - 1e-6  # Eq. 36
FORGETTING_FACTORS = (1.0, 1.0 - 1e-6, 0.9999, 0.999)
PRIOR_VARIANCE = 0.15  # [rad^2] Eq. 36
SAMPLE_RATE_HZ = 1000.0  # [Hz]
MANIPULATOR_R = encoder_resolution(1000, 4, 100)  # [rad] Section IV-A
PL_R = encoder_resolution(300_000, 4, 1)  # [rad] Section IV-A
CHAINS = (  # Table I; tool offsets are the PL phi minus the manipulator's
    Chain("manipulator", (0.335, 0.4395, 0.25), (0.0, 0.0), 0.0, MANIPULATOR_R, 0.5, 0.0, -1),
    Chain("pl1", (0.246, 0.681, 0.223), (0.008, -0.025), 0.0, PL_R, 1.0, -1.751 + 1.571, -1),
    Chain("pl2", (0.538, 0.364, 0.248), (0.032, 0.0), 0.0, PL_R, 1.0, -1.563 + 1.571, -1),
)
BIASES = ((1e-3, -2e-3, 5e-4), (-1e-3, 1e-3, 2e-3), (5e-4, 5e-4, -1e-3))  # [rad] true minus measured


def build_problem(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Regressors H (n, 4, 9) and z (n, 4) of a weaving motion (Eq. 29) widened to excite the biases."""
    t = np.arange(samples) / SAMPLE_RATE_HZ
    x = 0.47 + 0.02 * np.sin(2.0 * np.pi * t) + 0.03 * np.sin(2.0 * np.pi * 0.13 * t)  # [m]
    y = 0.10 + 0.05 * np.sin(2.0 * np.pi * 0.07 * t)  # [m]
    phi = -np.pi / 2.0 + 0.3 * np.sin(2.0 * np.pi * 0.031 * t)  # [rad]
    jacobians, positions = [], []
    for chain, bias in zip(CHAINS, BIASES):
        measured = chain_joint_angles(chain, x, y, phi) - np.asarray(bias)
        measured = np.round(measured / chain.resolution_rad) * chain.resolution_rad  # encoder quantisation
        jacobians.append(position_jacobian(measured, chain.links_m, chain.base_angle_rad))
        px, py, _ = forward_kinematics(measured, chain.links_m, chain.base_m, chain.base_angle_rad)
        positions.append(np.stack([px, py], axis=-1))
    return bias_regressors(jacobians, positions)


def _timed(H: np.ndarray, z: np.ndarray, forgetting_factor: float, engine: RlsEngine) -> tuple[float, float, np.ndarray]:
    """CPU and wall time [s] of one rls_update over all of H, and the Theta history."""
    state = rls_initial_state(np.full(H.shape[2], PRIOR_VARIANCE))
    cpu, wall = time.process_time(), time.perf_counter()
    _, history = rls_update(state, H, z, forgetting_factor, engine)
    return time.process_time() - cpu, time.perf_counter() - wall, history


def _fast_peak_memory(H: np.ndarray, z: np.ndarray) -> int:
    """Peak bytes allocated by the FAST engine (tracemalloc, numpy buffers included; inputs excluded)."""
    tracemalloc.start()
    try:
        _timed(H, z, PAPER_LAMBDA, RlsEngine.FAST)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def run(samples: int = DEFAULT_SAMPLES, filterpy_samples: int = FILTERPY_SAMPLES, repeats: int = 3) -> dict:
    """Time both engines side by side and compare them; returns the JSON-ready result.

    Times are CPU times of this process (``time.process_time``), robust to
    other jobs on a shared machine; wall times are reported beside them.
    """
    filterpy_samples = min(filterpy_samples, samples)
    H, z = build_problem(samples)
    fast_s, fast_wall_s = min(_timed(H, z, PAPER_LAMBDA, RlsEngine.FAST)[:2] for _ in range(repeats))  # best CPU time
    sub_H, sub_z = H[:filterpy_samples], z[:filterpy_samples]
    filterpy_s, filterpy_wall_s, reference = _timed(sub_H, sub_z, PAPER_LAMBDA, RlsEngine.FILTERPY)
    filterpy_per_sample_s = filterpy_s / filterpy_samples
    agreement = {}
    for lam in FORGETTING_FACTORS:
        count = filterpy_samples if lam == PAPER_LAMBDA else min(AGREEMENT_SAMPLES, samples)
        slow = reference if lam == PAPER_LAMBDA else _timed(H[:count], z[:count], lam, RlsEngine.FILTERPY)[2]
        fast = _timed(H[:count], z[:count], lam, RlsEngine.FAST)[2]
        agreement[repr(lam)] = {"samples": count, "max_abs_difference_rad": float(np.abs(fast - slow).max())}
    ratio = filterpy_per_sample_s * samples / fast_s
    return {
        "samples": samples,
        "unknowns": int(H.shape[2]),
        "equations": int(H.shape[1]),
        "forgetting_factor": PAPER_LAMBDA,
        "fast_seconds": fast_s,
        "fast_wall_seconds": fast_wall_s,
        "fast_seconds_best_of": repeats,
        "fast_per_sample_us": fast_s / samples * 1e6,
        "fast_peak_memory_mb": _fast_peak_memory(H, z) / 2**20,
        "input_memory_mb": (H.nbytes + z.nbytes) / 2**20,
        "filterpy_samples_timed": filterpy_samples,
        "filterpy_seconds_timed": filterpy_s,
        "filterpy_wall_seconds_timed": filterpy_wall_s,
        "filterpy_per_sample_us": filterpy_per_sample_s * 1e6,
        "filterpy_seconds_extrapolated": filterpy_per_sample_s * samples,
        "ratio": ratio,
        "ratio_wall": filterpy_wall_s / filterpy_samples * samples / fast_wall_s,
        "target_ratio": TARGET_RATIO,
        "meets_target": bool(ratio >= TARGET_RATIO),
        "agreement": agreement,
    }


def main() -> None:
    """Command line: run, print a summary, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=DEFAULT_SAMPLES)
    parser.add_argument("--filterpy-samples", type=int, default=FILTERPY_SAMPLES)
    args = parser.parse_args()
    result = run(args.samples, args.filterpy_samples)
    print(f"{result['samples']} samples, {result['unknowns']} unknowns, {result['equations']} equations, lambda = {PAPER_LAMBDA}")
    print(f"fast engine:    {result['fast_seconds']:.3f} s ({result['fast_per_sample_us']:.3f} us/sample, best of {result['fast_seconds_best_of']}), "
          f"peak memory {result['fast_peak_memory_mb']:.1f} MB (inputs {result['input_memory_mb']:.1f} MB)")
    print(f"filterpy loop:  {result['filterpy_per_sample_us']:.2f} us/sample, timed on {result['filterpy_samples_timed']} samples, "
          f"extrapolated linearly to {result['filterpy_seconds_extrapolated']:.1f} s")
    print(f"ratio {result['ratio']:.1f}x (CPU time; wall {result['ratio_wall']:.1f}x): "
          f"{'meets' if result['meets_target'] else 'MISSES'} the {TARGET_RATIO:g}x target")
    for lam, entry in result["agreement"].items():
        print(f"lambda = {lam}: max |fast - filterpy| = {entry['max_abs_difference_rad']:.2e} rad over {entry['samples']} samples")
    atomic_write_text(RESULT_PATH, json.dumps(result, indent=2) + "\n")
    print(f"wrote {RESULT_PATH}")


if __name__ == "__main__":
    main()
