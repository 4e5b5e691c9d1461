"""Fusion in tiles with checks on sums and minima (issue 7): the numbers and the errors of the plain formulas."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.fusion import SINGULAR_RTOL, fuse_mle, singular_samples
from plpipe.core.tiles import TILE_SAMPLES
from plpipe.errors import ConfigError, InputError, NumericalError

pytestmark = pytest.mark.usefixtures("each_fusion_kernel")  # every test with the compiled kernel and with numpy

SAMPLES = 2 * TILE_SAMPLES + 5  # two full tiles and a short one
SCALE = 1e-10  # [m^2] typical resolution covariance
WEIGHTS = np.array([0.5, 1.0, 1.0])
FIELDS = ("x", "y", "sxx", "sxy", "syy")


def systems(samples: int = SAMPLES, seed: int = 0) -> dict[str, np.ndarray]:
    """Three systems' positions ~0.5 m and SPD covariances ~SCALE, shape (3, samples)."""
    rng = np.random.default_rng(seed)
    factor = rng.normal(size=(3, samples, 2, 2))
    sigma = SCALE * (factor @ np.swapaxes(factor, -1, -2) + 0.1 * np.eye(2))
    return {
        "x": 0.5 + 1e-5 * rng.normal(size=(3, samples)),
        "y": 0.05 + 1e-5 * rng.normal(size=(3, samples)),
        "sxx": sigma[..., 0, 0],
        "sxy": sigma[..., 0, 1],
        "syy": sigma[..., 1, 1],
    }


def stacked_formula(s: dict[str, np.ndarray], weights: np.ndarray) -> dict[str, np.ndarray]:
    """Eq. 11-12 on the whole (N, n) stacks at once, sums by np.sum over the systems."""
    det = s["sxx"] * s["syy"] - s["sxy"] * s["sxy"]
    w = weights[:, np.newaxis]
    ixx, ixy, iyy = s["syy"] / det * w, -s["sxy"] / det * w, s["sxx"] / det * w
    bx = np.sum(ixx * s["x"] + ixy * s["y"], axis=0)
    by = np.sum(ixy * s["x"] + iyy * s["y"], axis=0)
    axx, axy, ayy = ixx.sum(axis=0), ixy.sum(axis=0), iyy.sum(axis=0)
    fdet = axx * ayy - axy * axy
    fxx, fxy, fyy = ayy / fdet, -axy / fdet, axx / fdet
    return {"x": fxx * bx + fxy * by, "y": fxy * bx + fyy * by, "sxx": fxx, "sxy": fxy, "syy": fyy}


@pytest.mark.parametrize("samples", [0, 1, TILE_SAMPLES, SAMPLES], ids=["empty", "one", "one tile", "tiles and a tail"])
@pytest.mark.parametrize("as_rows", [False, True], ids=["stacked", "row list"])
def test_tiles_give_the_numbers_of_the_stacked_formula(samples, as_rows):
    s = systems(samples)
    given_inputs = {key: list(value) for key, value in s.items()} if as_rows else s
    fused = fuse_mle(**given_inputs, weights=WEIGHTS)
    expected = stacked_formula(s, WEIGHTS)
    for key in FIELDS:  # the same operations in the same order: identical doubles
        np.testing.assert_array_equal(getattr(fused, key), expected[key])


def test_tiles_agree_with_a_per_sample_solve():
    s = systems()
    fused = fuse_mle(**s, weights=WEIGHTS)
    picks = [0, TILE_SAMPLES - 1, TILE_SAMPLES, SAMPLES - 1]  # both sides of a tile edge and the tail
    for sample in picks:
        sigmas = [np.array([[s["sxx"][i, sample], s["sxy"][i, sample]], [s["sxy"][i, sample], s["syy"][i, sample]]]) for i in range(3)]
        information = sum(w * np.linalg.inv(sigma) for w, sigma in zip(WEIGHTS, sigmas))
        moment = sum(w * np.linalg.solve(sigma, [s["x"][i, sample], s["y"][i, sample]]) for i, (w, sigma) in enumerate(zip(WEIGHTS, sigmas)))
        np.testing.assert_allclose([fused.x[sample], fused.y[sample]], np.linalg.solve(information, moment), rtol=0, atol=1e-13)
        np.testing.assert_allclose(fused.sxx[sample], np.linalg.inv(information)[0, 0], rtol=1e-9)


def make_singular(s: dict[str, np.ndarray], system: int, sample: int) -> None:
    """Give one Sigma_i rank one at one sample."""
    s["sxx"][system, sample], s["sxy"][system, sample], s["syy"][system, sample] = SCALE, SCALE, SCALE


@pytest.mark.parametrize(
    "bad, reported",
    [
        ([(0, TILE_SAMPLES + 7)], (0, TILE_SAMPLES + 7)),  # in the second tile, counted over the whole input
        ([(0, 2 * TILE_SAMPLES + 1), (2, TILE_SAMPLES + 3)], (2, TILE_SAMPLES + 3)),  # the earliest sample wins
        ([(2, 40), (1, 40)], (1, 40)),  # at that sample, the first system
    ],
)
def test_singular_sample_found_across_tiles(bad, reported):
    s = systems()
    for system, sample in bad:
        make_singular(s, system, sample)
    names = ("manipulator", "pl1", "pl2")
    with pytest.raises(NumericalError) as caught:
        fuse_mle(**s, weights=WEIGHTS, names=names)
    assert caught.value.where == f"sample {reported[1]}"
    assert f"'{names[reported[0]]}'" in caught.value.message


def test_a_non_finite_value_is_reported_before_an_earlier_singular_sample():
    s = systems()
    make_singular(s, 1, 3)
    s["y"][2, 2 * TILE_SAMPLES] = np.inf
    with pytest.raises(InputError) as caught:
        fuse_mle(**s, weights=WEIGHTS)
    assert caught.value.where == f"sample {2 * TILE_SAMPLES}" and "'system 2'" in caught.value.message


def test_huge_finite_values_whose_sum_overflows_are_fused():
    # the finite-sum shortcut fails here; the exact check then finds every value finite
    huge = 1e308  # [m]
    x = np.array([[huge, huge], [0.0, 0.0]])
    covariance = np.full((2, 2), 2.0)  # Sigma_i = 2 I
    fused = fuse_mle(x, np.zeros((2, 2)), covariance, np.zeros((2, 2)), covariance, weights=(1.0, 1.0))
    np.testing.assert_array_equal(fused.x, [huge / 2, huge / 2])  # equal information: the midpoint
    np.testing.assert_array_equal(fused.sxx, [1.0, 1.0])


def test_no_systems_is_a_configuration_error():
    empty = np.zeros((0, 4))
    with pytest.raises(ConfigError, match="at least one system"):
        fuse_mle(empty, empty, empty, empty, empty, weights=[])


ratios = st.floats(-6.0, 6.0)  # log10 of det / (SINGULAR_RTOL trace^2) - 1 away from the threshold


@settings(max_examples=60, deadline=None)
@given(offset_exponent=ratios, above=st.booleans(), ulps=st.integers(-3, 3), anisotropy=st.floats(0.01, 100.0), sign=st.sampled_from([-1.0, 1.0]))
def test_refused_exactly_where_the_singular_rule_says(offset_exponent, above, ulps, anisotropy, sign):
    # Sigma_i next to det = SINGULAR_RTOL trace^2, a few ulps either side
    sxx, syy = SCALE, SCALE * anisotropy
    trace = sxx + syy
    target = SINGULAR_RTOL * trace * trace * (1.0 + (1.0 if above else -1.0) * 10.0**-offset_exponent)
    sxy = sign * np.sqrt(max(sxx * syy - target, 0.0))
    for _ in range(abs(ulps)):
        sxy = np.nextafter(sxy, np.inf if ulps > 0 else -np.inf)
    s = systems(8)
    s["sxx"][1, 5], s["sxy"][1, 5], s["syy"][1, 5] = sxx, sxy, syy
    singular = bool(singular_samples(s["sxx"], s["sxy"], s["syy"]).any())
    if singular:
        with pytest.raises(NumericalError, match="singular"):
            fuse_mle(**s, weights=WEIGHTS)
    else:
        fused = fuse_mle(**s, weights=WEIGHTS)
        for key in FIELDS:
            np.testing.assert_array_equal(getattr(fused, key), stacked_formula(s, WEIGHTS)[key])


def adjacent_across_threshold(sxx: float, syy: float) -> tuple[float, float]:
    """Two neighbouring doubles sxy: the last regular one and the first singular one by :func:`singular_samples`."""
    trace = sxx + syy
    sxy = np.sqrt(sxx * syy - SINGULAR_RTOL * trace * trace)  # det = SINGULAR_RTOL trace^2, up to rounding
    def singular(value):
        return bool(singular_samples(np.array([sxx]), np.array([value]), np.array([syy]))[0])
    step = -np.inf if singular(sxy) else np.inf  # a larger |sxy| is nearer to singular
    while singular(sxy) == singular(np.nextafter(sxy, step)):
        sxy = np.nextafter(sxy, step)
    pair = (sxy, np.nextafter(sxy, step))
    return pair if not singular(pair[0]) else pair[::-1]


@pytest.mark.parametrize("anisotropy", [1.0, 0.37, 3.1, 42.0])
def test_threshold_to_the_last_double(anisotropy):
    sxx, syy = SCALE, SCALE * anisotropy
    regular, singular = adjacent_across_threshold(sxx, syy)
    assert np.nextafter(regular, singular) == singular  # neighbouring doubles
    for sxy, refused in ((regular, False), (singular, True)):
        s = systems(8)
        s["sxx"][2, 6], s["sxy"][2, 6], s["syy"][2, 6] = sxx, sxy, syy
        if refused:
            with pytest.raises(NumericalError, match="'system 2'"):
                fuse_mle(**s, weights=WEIGHTS)
        else:
            np.testing.assert_array_equal(fuse_mle(**s, weights=WEIGHTS).sxx, stacked_formula(s, WEIGHTS)["sxx"])


@pytest.mark.parametrize(
    "entries",
    [(-SCALE, 0.0, -SCALE), (-SCALE, 0.1 * SCALE, -2 * SCALE), (0.0, 0.0, SCALE)],
    ids=["negative definite", "negative definite, correlated", "zero variance in x"],
)
def test_positive_determinant_alone_is_not_enough(entries):
    # det > SINGULAR_RTOL trace^2 holds for a negative definite Sigma: sxx > 0 must be checked too
    s = systems(TILE_SAMPLES + 2)
    s["sxx"][0, TILE_SAMPLES + 1], s["sxy"][0, TILE_SAMPLES + 1], s["syy"][0, TILE_SAMPLES + 1] = entries
    with pytest.raises(NumericalError) as caught:
        fuse_mle(**s, weights=WEIGHTS)
    assert caught.value.where == f"sample {TILE_SAMPLES + 1}"
