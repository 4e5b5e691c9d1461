"""The RLS bias removal diagnostics (Eq. 32-36) as a reader sees them.

The bias stage stores a dict of diagnostics (:class:`plpipe.core.rls.RlsDiagnostics`
as JSON: per-unknown lists, weak directions, a convergence trace...). The
report shows one table row per unknown (final bias, when it settled, prior
and final variance), a few facts in sentences, and one sentence per warning;
the trace itself is drawn in the convergence figures, never listed.

The dict is read defensively: a missing or malformed entry shows as ``n/a``
(or is left out), never as an error, so a report of an older bias stage
still renders.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from plpipe.report.numbers import MISSING, format_fixed
from plpipe.report.style import display_name
from plpipe.report.timeline import Timeline, clipped_index

MRAD_PER_RAD = 1e3  # [mrad/rad]
BIAS_DECIMALS = 4  # [mrad]: 0.1 urad, below a PL's encoder resolution of 5 urad
SECONDS_DECIMALS = 2  # [s]
VARIANCE_DIGITS = 3  # significant digits of a variance [rad^2]
COMPONENTS_SHOWN = 3  # largest components named for a weak direction
UNKNOWN_LABEL = re.compile(r"(?P<system>.+)_bias(?P<joint>\d+)")  # plpipe.core.rls.unknown_labels


@dataclass(frozen=True)
class UnknownRow:
    """One unknown of Theta as the table shows it (texts, units in the column headings)."""

    unknown: str
    final_bias_mrad: str
    settled_after_s: str
    prior_variance: str
    final_variance: str


@dataclass(frozen=True)
class RlsView:
    """What the page shows of the diagnostics.

    Attributes
    ----------
    unknowns : tuple of UnknownRow
        One row per unknown, in Theta's order (empty without labels).
    facts : tuple of str
        Sentences on the run: forgetting factor, excitation, wind-up, weak directions.
    warnings : tuple of str
        One sentence per warning of the bias stage.
    windup : bool
        The stage flagged covariance wind-up.
    """

    unknowns: tuple[UnknownRow, ...]
    facts: tuple[str, ...]
    warnings: tuple[str, ...]
    windup: bool

    @property
    def empty(self) -> bool:
        """Nothing to show (the stage reported no diagnostics)."""
        return not (self.unknowns or self.facts or self.warnings)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(float(value))


def _numbers(diagnostics: Mapping[str, Any], key: str, length: int) -> list[float | None]:
    """``diagnostics[key]`` as ``length`` numbers, None for any entry that is not one (all None if absent)."""
    values = diagnostics.get(key)
    if not isinstance(values, (list, tuple)) or len(values) != length:
        return [None] * length
    return [float(v) if _is_number(v) else None for v in values]


def _labels(diagnostics: Mapping[str, Any]) -> list[str]:
    labels = diagnostics.get("labels")
    if isinstance(labels, (list, tuple)) and all(isinstance(label, str) for label in labels):
        return list(labels)
    return []


def unknown_name(label: str, labels: Mapping[str, str] | None = None) -> str:
    """``pl1_bias2`` -> ``pl1 Δθ2`` (the system's display label where given); other labels as they are."""
    match = UNKNOWN_LABEL.fullmatch(label)
    if match is None:
        return label
    return f"{display_name(match['system'], labels)} Δθ{match['joint']}"


def _variance_text(value: float | None) -> str:
    return MISSING if value is None else f"{value:.{VARIANCE_DIGITS}g}"


def settled_samples(diagnostics: Mapping[str, Any], samples: int) -> dict[str, int]:
    """Sample after which each unknown stays settled, by label; unknowns not settled (or not stated) left out."""
    names = _labels(diagnostics)
    settled = _numbers(diagnostics, "settled_after", len(names))
    return {name: int(s) for name, s in zip(names, settled) if s is not None and 0 <= s < samples}


def named_samples(diagnostics: Mapping[str, Any], samples: int) -> set[int]:
    """Indices of every sample whose time the view or the figures ask a :class:`Timeline` for (clipped to the log).

    Settling samples, the sample of the peak variance growth and the traced
    samples (``trace_samples``, when it is a list of numbers).
    """
    if samples == 0:
        return set()
    wanted = [*_numbers(diagnostics, "settled_after", len(_labels(diagnostics)))]
    wanted.append(diagnostics.get("peak_variance_growth_sample"))
    traced = diagnostics.get("trace_samples")
    if isinstance(traced, (list, tuple)):
        wanted += list(traced)
    return {clipped_index(float(s), samples) for s in wanted if _is_number(s)}


def _time_text(sample: float, timeline: Timeline) -> str:
    """Time of a sample from the start of the log [s] (the index clipped to the log)."""
    if timeline.samples == 0:
        return MISSING
    return format_fixed(timeline.at(sample) - timeline.first, SECONDS_DECIMALS)


def _settled_text(sample: float | None, timeline: Timeline, samples: int) -> str:
    """Time after which an unknown stayed in its band [s], or ``not settled`` by the end of the log."""
    if sample is None:
        return MISSING
    return "not settled" if sample >= samples else _time_text(sample, timeline)


def _unknown_rows(
    diagnostics: Mapping[str, Any], timeline: Timeline, final_bias: Mapping[str, float], labels: Mapping[str, str]
) -> tuple[UnknownRow, ...]:
    names = _labels(diagnostics)
    count = len(names)
    samples = diagnostics.get("samples")
    samples = int(samples) if _is_number(samples) else timeline.samples
    prior = _numbers(diagnostics, "prior_variance", count)
    final = _numbers(diagnostics, "final_variance", count)
    settled = _numbers(diagnostics, "settled_after", count)
    rows = []
    for j, name in enumerate(names):
        bias = final_bias.get(name)
        rows.append(UnknownRow(
            unknown=unknown_name(name, labels),
            final_bias_mrad=MISSING if bias is None else format_fixed(bias * MRAD_PER_RAD, BIAS_DECIMALS),
            settled_after_s=_settled_text(settled[j], timeline, samples),
            prior_variance=_variance_text(prior[j]),
            final_variance=_variance_text(final[j]),
        ))
    return tuple(rows)


def _sentence(text: str) -> str:
    """Capital first letter, a full stop at the end."""
    text = " ".join(str(text).split())
    if not text:
        return ""
    text = text[0].upper() + text[1:]
    return text if text.endswith((".", "!", "?")) else text + "."


def _weak_direction_sentence(index: int, direction: Mapping[str, Any], names: Sequence[str],
                             labels: Mapping[str, str]) -> str | None:
    relative = direction.get("relative")
    components = _numbers(direction, "components", len(names)) if names else []
    if not _is_number(relative) or not components or None in components:
        return None
    order = np.argsort(-np.abs(np.asarray(components)))[:COMPONENTS_SHOWN]
    combination = " + ".join(f"{components[j]:.3g} × {unknown_name(names[j], labels)}" for j in order)
    kind = "unobservable" if direction.get("unobservable") is True else "weakly excited"
    held = (" The prior P0 pins it, so it does not disturb the estimate." if direction.get("held_by_prior") is True
            else " Nothing holds it: the estimate along it is unreliable.")
    return (f"Direction {index} of the bias unknowns is {kind}: it carries {relative:.2g} of the largest "
            f"information, mostly {combination.replace('+ -', '- ')}.{held}")


def _facts(diagnostics: Mapping[str, Any], timeline: Timeline, labels: Mapping[str, str]) -> list[str]:
    facts = []
    lam, engine, samples = (diagnostics.get(k) for k in ("forgetting_factor", "engine", "samples"))
    if _is_number(lam):
        engine_text = f" ({engine} engine)" if isinstance(engine, str) else ""
        count = f" over {int(samples)} samples" if _is_number(samples) else ""
        facts.append(f"Forgetting factor λ = {lam:.8g}{engine_text}{count}.")
    condition, with_prior = diagnostics.get("condition_number"), diagnostics.get("condition_number_with_prior")
    if _is_number(condition):
        prior_text = f" ({with_prior:.3g} with the prior P0)" if _is_number(with_prior) else ""
        facts.append(f"Condition number of the information matrix: {condition:.3g}{prior_text}; "
                     "large values mean some combination of biases is barely excited.")
    growth, label, sample = (diagnostics.get(k) for k in
                             ("peak_variance_growth", "peak_variance_growth_label", "peak_variance_growth_sample"))
    if _is_number(growth):
        who = unknown_name(label, labels) if isinstance(label, str) else ""
        when = f"at t = {_time_text(sample, timeline)} s" if _is_number(sample) else ""
        detail = ", ".join(part for part in (who, when) if part)
        windup = diagnostics.get("windup") is True
        facts.append(("Covariance wind-up" if windup else "No covariance wind-up")
                     + f": the largest variance reached {growth:.4g} times its prior"
                     + (f" ({detail})." if detail else "."))
    names = _labels(diagnostics)
    weak = diagnostics.get("weak_directions")
    if isinstance(weak, (list, tuple)):
        sentences = [_weak_direction_sentence(i, d, names, labels) for i, d in enumerate(weak, start=1)
                     if isinstance(d, Mapping)]
        facts += [s for s in sentences if s]
    return facts


def _warnings(diagnostics: Mapping[str, Any]) -> tuple[str, ...]:
    warnings = diagnostics.get("warnings") or []
    items = warnings if isinstance(warnings, (list, tuple)) else [warnings]
    return tuple(s for s in (_sentence(w) for w in items) if s)


def rls_view(
    diagnostics: Mapping[str, Any],
    timeline: Timeline,
    final_bias: Mapping[str, float],
    labels: Mapping[str, str] | None = None,
) -> RlsView:
    """The diagnostics of the bias stage for the page.

    Parameters
    ----------
    diagnostics : mapping
        What the bias stage stored (any JSON; malformed entries show as ``n/a``).
    timeline : Timeline
        The log's sample times (settling times are counted from its first),
        holding every sample of :func:`named_samples`.
    final_bias : mapping of str to float
        Bias estimate of each unknown after the last sample, by label [rad].
    labels : mapping of str to str, optional
        Display label of each system.
    """
    labels = labels or {}
    return RlsView(
        unknowns=_unknown_rows(diagnostics, timeline, final_bias, labels),
        facts=tuple(_facts(diagnostics, timeline, labels)),
        warnings=_warnings(diagnostics),
        windup=diagnostics.get("windup") is True,
    )
