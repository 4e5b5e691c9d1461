"""Chain consistency: pairwise RMS and NIS-normalised differences, block sums, leave-one-out suspects."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.consistency import (
    PairDisagreement,
    PairSums,
    add_pairs,
    all_consistent,
    chain_pairs,
    disagreements,
    leave_one_out_suspects,
)

TOLERANCE_M = 1e-3


def test_pairs_come_in_config_order():
    assert chain_pairs(["manipulator", "pl1", "pl2"]) == [("manipulator", "pl1"), ("manipulator", "pl2"), ("pl1", "pl2")]
    assert chain_pairs(["a", "b"]) == [("a", "b")]


def test_exact_rms_and_normalised_rms():
    # d = (3, 4) um and (-3, 0) um; S = diag(1, 4) um^2: NIS = 9 + 4 = 13 and 9 + 0 = 9
    um = 1e-6
    sums = PairSums().add(np.array([3.0, -3.0]) * um, np.array([4.0, 0.0]) * um,
                          np.full(2, 1.0) * um**2, np.zeros(2), np.full(2, 4.0) * um**2)
    pair = sums.disagreement("a", "b", TOLERANCE_M)
    assert pair.rms_x_m == pytest.approx(3.0 * um, rel=1e-15)
    assert pair.rms_y_m == pytest.approx(np.sqrt(8.0) * um, rel=1e-15)
    assert pair.rms_m == pytest.approx(np.sqrt(17.0) * um, rel=1e-15)
    assert pair.normalised_rms == pytest.approx(np.sqrt(22.0 / 4.0), rel=1e-14)  # mean NIS 11, per degree of freedom 5.5
    assert pair.consistent


def test_correlated_covariance_enters_the_normalisation():
    # S = [[2, 1], [1, 2]], S^-1 = [[2, -1], [-1, 2]] / 3; d = (1, 1): NIS = 2/3
    sums = PairSums().add(np.array([1.0]), np.array([1.0]), np.array([2.0]), np.array([1.0]), np.array([2.0]))
    assert sums.disagreement("a", "b", 10.0).normalised_rms == pytest.approx(np.sqrt(1.0 / 3.0), rel=1e-15)


@pytest.mark.parametrize(
    ("dx_m", "dy_m", "consistent"),
    [(0.6e-3, 0.8e-3, True), (0.6e-3, 0.80001e-3, False), (0.0, 1.0e-3, True), (1.5e-3, 0.0, False), (0.9e-3, 0.9e-3, False)],
)
def test_consistent_means_the_planar_rms_within_the_tolerance(dx_m, dy_m, consistent):
    n = 4
    pair = PairSums().add(np.full(n, dx_m), np.full(n, -dy_m), np.ones(n), np.zeros(n), np.ones(n)).disagreement("a", "b", TOLERANCE_M)
    assert pair.consistent is consistent


def test_gaussian_differences_with_their_covariance_normalise_to_one():
    rng = np.random.default_rng(12)
    n = 200_000
    sxx, sxy, syy = 4e-10, 1e-10, 1e-10  # [m^2]
    d = rng.multivariate_normal([0.0, 0.0], [[sxx, sxy], [sxy, syy]], size=n)
    pair = PairSums().add(d[:, 0], d[:, 1], np.full(n, sxx), np.full(n, sxy), np.full(n, syy)).disagreement("a", "b", TOLERANCE_M)
    assert pair.normalised_rms == pytest.approx(1.0, abs=0.01)
    assert pair.rms_x_m == pytest.approx(2e-5, rel=0.01)


@settings(max_examples=30, deadline=None)
@given(cut=st.integers(min_value=0, max_value=50), seed=st.integers(min_value=0, max_value=2**16))
def test_block_sums_equal_one_pass(cut, seed):
    rng = np.random.default_rng(seed)
    dx, dy = rng.normal(size=(2, 50)) * 1e-4
    sigma = (np.full(50, 2e-8), np.full(50, 1e-9), np.full(50, 3e-8))
    whole = PairSums().add(dx, dy, *sigma).disagreement("a", "b", TOLERANCE_M)
    split = PairSums().add(dx[:cut], dy[:cut], *(s[:cut] for s in sigma)).add(dx[cut:], dy[cut:], *(s[cut:] for s in sigma))
    parts = split.disagreement("a", "b", TOLERANCE_M)
    assert parts.rms_x_m == pytest.approx(whole.rms_x_m, rel=1e-13)
    assert parts.rms_y_m == pytest.approx(whole.rms_y_m, rel=1e-13)
    assert parts.normalised_rms == pytest.approx(whole.normalised_rms, rel=1e-13)


def test_add_pairs_sums_both_covariances():
    names = ["a", "b", "c"]
    x = {"a": 0.0, "b": 3e-3, "c": 4e-3}
    positions = {n: (np.full(2, x[n]), np.zeros(2)) for n in names}
    covariances = {n: (np.full(2, 1e-10), np.zeros(2), np.full(2, 1e-10)) for n in names}
    sums = add_pairs({pair: PairSums() for pair in chain_pairs(names)}, positions, covariances)
    table = disagreements(sums, TOLERANCE_M)
    assert [(p.a, p.b) for p in table] == chain_pairs(names)
    assert [p.rms_x_m for p in table] == pytest.approx([3e-3, 4e-3, 1e-3], rel=1e-15)
    assert table[2].normalised_rms == pytest.approx(np.sqrt(1e-6 / 2e-10 / 2.0), rel=1e-12)  # S = 2e-10 I
    assert [p.consistent for p in table] == [False, False, True] and not all_consistent(table)
    assert table[2].to_dict() == {"a": "b", "b": "c", "rms_x_m": table[2].rms_x_m, "rms_y_m": 0.0,
                                  "normalised_rms": table[2].normalised_rms, "consistent": True}


def _pair(a, b, consistent):
    return PairDisagreement(a, b, 1e-3, 0.0, 1.0, consistent)


def test_suspects_are_the_chains_whose_removal_leaves_the_others_agreeing():
    without = {
        "manipulator": [_pair("pl1", "pl2", False)],
        "pl1": [_pair("manipulator", "pl2", False)],
        "pl2": [_pair("manipulator", "pl1", True)],
    }
    assert leave_one_out_suspects(without) == ["pl2"]
    assert leave_one_out_suspects({name: [_pair("x", "y", False)] for name in without}) == []
    assert leave_one_out_suspects({"a": [], "b": [_pair("a", "c", True)]}) == ["b"]  # no pair left: nothing shown
