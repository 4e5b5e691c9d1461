"""Benchmark of the positions and fuse computations (issue 3): 1M samples of the paper's three chains.

``python benchmarks/bench_kinematics.py [--samples N]`` times forward kinematics, Jacobians and resolution
covariances of the three Table I chains (Eq. 1-5) and their MLE fusion (Eq. 11-12) on whole columns, in
memory (the stages add reading and writing Parquet), and prints the best of three runs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from plpipe.core.fusion import fuse_mle
from plpipe.core.kinematics import encoder_resolution, pose_and_covariance

CHAINS = (  # Table I: links [m], base [m], joint angles at the weaving centre [rad], resolution [rad]
    ((0.335, 0.4395, 0.25), (0.0, 0.0), (1.5531, -1.6327, -1.4914), encoder_resolution(1000, 4, 100)),
    ((0.246, 0.681, 0.223), (0.008, -0.025), (2.4578, -2.2523, -1.9565), encoder_resolution(300_000, 4, 1)),
    ((0.538, 0.364, 0.248), (0.032, 0.0), (1.3377, -2.0056, -0.8951), encoder_resolution(300_000, 4, 1)),
)
WEIGHTS = (0.5, 1.0, 1.0)  # n of Eq. 6
TARGET_S = 1.0  # issue 3: "well under a second" for 1M samples


def positions_and_fusion(thetas: list[np.ndarray]) -> None:
    """The work of the positions and fuse stages on whole columns (as the stages call them)."""
    columns = []
    for (links, base, _, resolution), theta in zip(CHAINS, thetas):
        x, y, _, sxx, sxy, syy = pose_and_covariance(theta, links, resolution, base)
        columns.append((x, y, sxx, sxy, syy))
    x, y, sxx, sxy, syy = (list(c) for c in zip(*columns))
    fuse_mle(x, y, sxx, sxy, syy, WEIGHTS)


def run(samples: int = 1_000_000, repeats: int = 3) -> dict:
    """Best wall time of ``repeats`` runs [s] at ``samples`` samples."""
    rng = np.random.default_rng(0)
    # joint-major (n, 3) like the stages' theta_matrix
    thetas = [np.asfortranarray(np.asarray(centre) + 0.02 * rng.standard_normal((samples, 3))) for _, _, centre, _ in CHAINS]
    best = min(_timed(positions_and_fusion, thetas) for _ in range(repeats))
    return {"samples": samples, "seconds": best, "target_s": TARGET_S, "met": best < TARGET_S}


def _timed(function, argument) -> float:
    start = time.perf_counter()
    function(argument)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    result = run(parser.parse_args().samples)
    verdict = "meets" if result["met"] else "misses"
    print(f"positions + fuse, {result['samples']} samples of 3 chains: {result['seconds']:.3f} s (best of 3), {verdict} the < {TARGET_S:g} s target")


if __name__ == "__main__":
    main()
