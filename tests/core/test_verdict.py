"""One verdict: precedence, reasons naming systems and numbers, coverage reasons and warnings."""

import pytest
from plpipe.core.consistency import PairDisagreement
from plpipe.core.verdict import (
    Verdict,
    coverage_reasons,
    coverage_warnings,
    decide,
    disagreement_reason,
    outside_reasons,
    suspects_reason,
)

MIN_COVERAGE = 0.9


@pytest.mark.parametrize(
    ("inconsistent", "incomplete", "failed", "verdict"),
    [
        ([], [], [], Verdict.PASSED),
        ([], [], ["f"], Verdict.FAILED),
        ([], ["c"], ["f"], Verdict.INCOMPLETE),
        (["i"], ["c"], ["f"], Verdict.INCONSISTENT),
        (["i"], [], [], Verdict.INCONSISTENT),
        (["i"], [], ["f"], Verdict.INCONSISTENT),
        ([], ["c"], [], Verdict.INCOMPLETE),
    ],
)
def test_precedence_and_every_reason_kept(inconsistent, incomplete, failed, verdict):
    outcome = decide(inconsistent, incomplete, failed)
    assert outcome.verdict is verdict
    assert outcome.reasons == (*inconsistent, *incomplete, *failed)


def test_disagreement_reason_names_the_pair_and_numbers():
    pair = PairDisagreement("manipulator", "pl2", 5.592e-3, 0.159e-3, 656.57, False)
    text = disagreement_reason(pair, 1e-3)
    assert text.startswith("After bias removal manipulator and pl2 disagree by 5.594 mm RMS")
    assert "x 5.592 mm, y 0.159 mm" in text and "657 times their resolution" in text and "1.000 mm" in text
    large = PairDisagreement("pl1", "pl2", 5.583e-3, 0.161e-3, 1310.62, False)
    assert "1311 times their resolution" in disagreement_reason(large, 1e-3)


@pytest.mark.parametrize(
    ("suspects", "chains", "expected"),
    [(["pl2"], 3, "so the suspect is pl2."), ([], 3, "no single chain explains it"), ([], 2, "only two chains")],
)
def test_suspects_reason(suspects, chains, expected):
    assert expected in suspects_reason(suspects, chains)


def _coverage(share_used=1.0, laser=1.0, dropped=0, gaps=()):
    log = {"file": "pl.csv", "samples": 1000, "t_first_s": 0.0, "t_last_s": 5.0, "span_s": 5.0, "share_of_reference": share_used,
           "samples_dropped": dropped, "median_period_s": 0.005, "gap_count": len(gaps),
           "gaps": [{"t_s": t, "length_s": length} for t, length in gaps]}
    reference = {**log, "file": "encoders.csv", "t_last_s": 20.0, "span_s": 20.0, "share_of_reference": 1.0,
                 "samples_dropped": 0, "gap_count": 0, "gaps": []}
    return {"share_used": share_used, "laser_share_of_window": laser, "timeline_s": [0.0, 5.0], "logs": [reference, log]}


def test_coverage_below_the_minimum_is_a_reason_with_the_numbers():
    reasons = coverage_reasons(_coverage(share_used=0.25), MIN_COVERAGE)
    assert len(reasons) == 1
    assert "keeps 25.0% of the longest log's span (encoders.csv, 20 s), below min_coverage = 90.0%" in reasons[0]
    assert "pl.csv covers 25.0% of the reference log" in reasons[0]
    assert coverage_reasons(_coverage(share_used=0.9), MIN_COVERAGE) == []  # the minimum itself is enough
    laser = coverage_reasons(_coverage(laser=0.5), MIN_COVERAGE)
    assert laser == ["The laser interval covers 50.0% of the check window, below min_coverage = 90.0%."]


def test_coverage_warnings_name_gaps_dropped_samples_and_a_partial_laser():
    assert coverage_warnings(_coverage(), MIN_COVERAGE) == []
    assert coverage_warnings(_coverage(dropped=12), MIN_COVERAGE) == []  # 1% + the two edge samples
    dropped = coverage_warnings(_coverage(dropped=13), MIN_COVERAGE)
    assert dropped == ["coverage: 13 of the 1000 samples of pl.csv lie outside the timeline (0 to 5 s) and are not used."]
    gaps = coverage_warnings(_coverage(gaps=[(1.0, 0.1), (2.5, 0.4)]), MIN_COVERAGE)
    assert gaps == ["coverage: pl.csv has 2 gap(s) longer than 5 sample periods (0.005 s), the longest 0.4 s from t = 2.5 s."]
    assert coverage_warnings(_coverage(laser=0.95), MIN_COVERAGE) == ["coverage: the laser interval covers 95.0% of the check window."]
    assert coverage_warnings(_coverage(laser=0.5), MIN_COVERAGE) == []  # a reason then, not a warning


def test_outside_reasons_name_every_estimate_outside():
    systems = {"manipulator": {"mean_y_after_m": 0.0486, "inside_after": True},
               "pl1": {"mean_y_after_m": 0.05001, "inside_after": False},
               "mle": {"mean_y_after_m": 0.0482, "inside_after": False}}
    reasons = outside_reasons(systems, (0.04836, 0.04895))
    assert reasons == [
        "After bias removal the mean y of pl1, 50.010 mm, lies outside the true range 48.360 mm to 48.950 mm.",
        "After bias removal the mean y of mle, 48.200 mm, lies outside the true range 48.360 mm to 48.950 mm.",
    ]
