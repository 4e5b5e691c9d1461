"""One verdict of the check, with its reasons and warnings as plain sentences (issue 12).

Precedence, the most fundamental first: ``inconsistent`` (the chains disagree
beyond ``[check] max_disagreement_m``, whatever the means say), then
``incomplete`` (coverage below ``[check] min_coverage``), then ``failed`` (a
mean outside the true range, Table III); ``passed`` only when none applies.
Every reason that applies is given, not only the verdict's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

from plpipe.core.consistency import PairDisagreement
from plpipe.core.coverage import GAP_PERIODS

MM_PER_M = 1000.0  # [mm/m]
DROPPED_WARNING_SHARE = 0.01  # [1] share of a log's samples left out of the timeline above which it is warned about ...
EDGE_SAMPLES = 2  # [1] ... besides one sample before and one after the timeline, which a log on its own clock drops as a rule
FULL_SHARE = 1.0  # [1]
PLAIN_DIGITS_UP_TO = 1000.0  # [1] ratios from here on are printed as whole numbers (1380, not 1.38e+03)
COVERAGE_PREFIX = "coverage: "  # the source of a coverage warning in check.json's warnings


class Verdict(Enum):
    """The outcome of the check, in order of precedence."""

    INCONSISTENT = "inconsistent"
    INCOMPLETE = "incomplete"
    FAILED = "failed"
    PASSED = "passed"


@dataclass(frozen=True)
class Outcome:
    """The verdict and the sentences that explain it.

    Attributes
    ----------
    verdict : Verdict
    reasons : tuple of str
        One sentence per finding that keeps the check from passing.
    """

    verdict: Verdict
    reasons: tuple[str, ...]


def _mm(value_m: float) -> str:
    return f"{MM_PER_M * value_m:.3f} mm"


def _times(value: float) -> str:
    """A ratio to three significant digits below PLAIN_DIGITS_UP_TO, a whole number from there on."""
    return f"{value:.3g}" if value < PLAIN_DIGITS_UP_TO else f"{value:.0f}"


def _share(value: float) -> str:
    return f"{100.0 * value:.1f}%"


def disagreement_reason(pair: PairDisagreement, tolerance_m: float) -> str:
    """Why one pair of chains is inconsistent."""
    return (
        f"After bias removal {pair.a} and {pair.b} disagree by {_mm(pair.rms_m)} RMS "
        f"(x {_mm(pair.rms_x_m)}, y {_mm(pair.rms_y_m)}; {_times(pair.normalised_rms)} times their resolution), "
        f"more than the tolerance max_disagreement_m = {_mm(tolerance_m)}."
    )


def suspects_reason(suspects: Sequence[str], chains: int) -> str:
    """What leave-one-out found."""
    if chains < 3:
        return "With only two chains, which one is wrong cannot be told (leave-one-out needs three or more)."
    if not suspects:
        return "Leaving out any single chain and estimating the biases again still leaves the others disagreeing: no single chain explains it."
    names = ", ".join(suspects)
    return f"Leave-one-out: without {names} the biases estimated again make the other chains agree, so the suspect is {names}."


def coverage_reasons(coverage: Mapping[str, Any], minimum: float) -> list[str]:
    """Sentences for every coverage share below ``minimum`` (timeline kept, laser over the window)."""
    reasons = []
    if coverage["share_used"] < minimum:
        logs = coverage["logs"]
        longest = max(logs, key=lambda log: log["span_s"])
        shortest = min(logs, key=lambda log: log["share_of_reference"])
        reasons.append(
            f"The timeline keeps {_share(coverage['share_used'])} of the longest log's span ({longest['file']}, "
            f"{longest['span_s']:.6g} s), below min_coverage = {_share(minimum)}; {shortest['file']} covers "
            f"{_share(shortest['share_of_reference'])} of the reference log ({shortest['t_first_s']:.6g} to {shortest['t_last_s']:.6g} s)."
        )
    if coverage["laser_share_of_window"] < minimum:
        reasons.append(
            f"The laser interval covers {_share(coverage['laser_share_of_window'])} of the check window, "
            f"below min_coverage = {_share(minimum)}."
        )
    return reasons


def coverage_warnings(coverage: Mapping[str, Any], minimum: float) -> list[str]:
    """Gaps in every log, logs with many samples outside the timeline and a partial laser, as sentences.

    A laser share below ``minimum`` is a reason (:func:`coverage_reasons`), not a warning.
    """
    warnings = []
    for log in coverage["logs"]:
        if log["samples_dropped"] > DROPPED_WARNING_SHARE * log["samples"] + EDGE_SAMPLES:
            warnings.append(
                f"{COVERAGE_PREFIX}{log['samples_dropped']} of the {log['samples']} samples of {log['file']} lie outside "
                f"the timeline ({coverage['timeline_s'][0]:.6g} to {coverage['timeline_s'][1]:.6g} s) and are not used."
            )
        if log["gap_count"]:
            gap = max(log["gaps"], key=lambda g: g["length_s"])
            warnings.append(
                f"{COVERAGE_PREFIX}{log['file']} has {log['gap_count']} gap(s) longer than {GAP_PERIODS:g} sample periods "
                f"({log['median_period_s']:.3g} s), the longest {gap['length_s']:.3g} s from t = {gap['t_s']:.6g} s."
            )
    if minimum <= coverage["laser_share_of_window"] < FULL_SHARE:
        warnings.append(f"{COVERAGE_PREFIX}the laser interval covers {_share(coverage['laser_share_of_window'])} of the check window.")
    return warnings


def outside_reasons(systems: Mapping[str, Mapping[str, Any]], true_range_m: Sequence[float]) -> list[str]:
    """A sentence for every system (or the MLE) whose mean y after bias removal is outside the true range."""
    lo, hi = true_range_m
    return [
        f"After bias removal the mean y of {name}, {_mm(entry['mean_y_after_m'])}, lies outside the true range "
        f"{_mm(lo)} to {_mm(hi)}."
        for name, entry in systems.items()
        if not entry["inside_after"]
    ]


def decide(inconsistent: Sequence[str], incomplete: Sequence[str], failed: Sequence[str]) -> Outcome:
    """The verdict of highest precedence that has a reason, and every reason in that order.

    Parameters
    ----------
    inconsistent, incomplete, failed : sequence of str
        The reasons found for each verdict (empty when it does not apply).
    """
    found = [(Verdict.INCONSISTENT, inconsistent), (Verdict.INCOMPLETE, incomplete), (Verdict.FAILED, failed)]
    verdict = next((verdict for verdict, reasons in found if reasons), Verdict.PASSED)
    return Outcome(verdict, tuple(reason for _, reasons in found for reason in reasons))
