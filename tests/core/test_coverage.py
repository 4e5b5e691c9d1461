"""Coverage of the logs: spans, share of the reference, dropped samples, gaps, share used."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.coverage import GAP_PERIODS, LISTED_GAPS, coverage_document, find_gaps, log_coverage, median, select, share_used

PERIOD_S = 0.01


def test_gaps_are_steps_longer_than_a_few_median_periods():
    t = np.concatenate([np.arange(10) * PERIOD_S, 0.2 + np.arange(5) * PERIOD_S, 0.3 + np.arange(3) * PERIOD_S])
    period, count, gaps = find_gaps(t)
    assert period == pytest.approx(PERIOD_S, rel=1e-12)
    assert count == 2 and [gap.t_s for gap in gaps] == [t[9], t[14]]  # 0.09 -> 0.2 (11 periods) and 0.24 -> 0.3 (6 periods)
    assert [gap.length_s for gap in gaps] == [t[10] - t[9], t[15] - t[14]]
    exactly = np.array([0.0, PERIOD_S, 2 * PERIOD_S, 2 * PERIOD_S + GAP_PERIODS * PERIOD_S])
    assert find_gaps(exactly)[1] == 0  # a step of exactly GAP_PERIODS periods is not a gap
    assert find_gaps(np.array([1.0])) == (0.0, 0, [])


def test_log_coverage_exact_values():
    reference = np.arange(100) * PERIOD_S  # 0 .. 0.99 s
    log = np.concatenate([0.25 + np.arange(20) * PERIOD_S, 0.6 + np.arange(21) * PERIOD_S])  # 0.25..0.44, gap, 0.6..0.8
    entry = log_coverage("pl.csv", log, reference, (0.3, 0.7))
    assert (entry.file, entry.samples, entry.t_first_s, entry.t_last_s) == ("pl.csv", 41, 0.25, pytest.approx(0.8))
    assert entry.share_of_reference == pytest.approx(56 / 100)  # reference samples 0.25 .. 0.80
    assert entry.samples_dropped == 5 + 10  # 0.25..0.29 before, 0.71..0.80 after
    assert entry.gap_count == 1 and entry.gaps[0].t_s == pytest.approx(0.44) and entry.gaps[0].length_s == pytest.approx(0.16)
    assert entry.span_s == pytest.approx(0.55)
    document = entry.to_dict()
    assert document["gaps"] == [{"t_s": entry.gaps[0].t_s, "length_s": entry.gaps[0].length_s}] and document["span_s"] == entry.span_s


def test_only_the_longest_gaps_are_listed_in_time_order():
    steps = np.full(40, PERIOD_S)
    lengths = [0.1, 0.5, 0.2, 0.9, 0.3, 0.7, 0.15]
    steps[np.arange(len(lengths)) * 5 + 2] = lengths
    t = np.concatenate([[0.0], np.cumsum(steps)])
    entry = log_coverage("encoders.csv", t, t, (t[0], t[-1]))
    assert entry.gap_count == len(lengths) and len(entry.gaps) == LISTED_GAPS
    assert [g.length_s for g in entry.gaps] == pytest.approx([0.5, 0.2, 0.9, 0.3, 0.7])
    assert [g.t_s for g in entry.gaps] == sorted(g.t_s for g in entry.gaps)
    assert entry.samples_dropped == 0 and entry.share_of_reference == 1.0


def test_share_used_is_the_kept_span_over_the_longest_span():
    reference = np.arange(101) * PERIOD_S  # 1 s
    laser = np.arange(0, 1.2, 0.02)  # 1.18 s
    logs = [log_coverage("encoders.csv", reference, reference, (0.0, 0.25)), log_coverage("laser.csv", laser, reference, (0.0, 0.25))]
    assert share_used((0.0, 0.25), logs) == pytest.approx(0.25 / 1.18, rel=1e-12)
    document = coverage_document((0.0, 0.25), logs)
    assert document["timeline_s"] == [0.0, 0.25] and [log["file"] for log in document["logs"]] == ["encoders.csv", "laser.csv"]
    single = log_coverage("one.csv", np.array([3.0]), np.array([3.0]), (3.0, 3.0))
    assert share_used((3.0, 3.0), [single]) == 1.0


def in_blocks(values: np.ndarray, size: int):
    """A column as coverage Blocks of ``size`` values (the last shorter)."""
    return lambda: (values[start : start + size] for start in range(0, values.size, size))


@settings(max_examples=40, deadline=None)
@given(samples=st.integers(1, 400), block=st.integers(1, 60), buffer=st.sampled_from([1, 3, 64, 1 << 20]), kind=st.sampled_from(["jitter", "few steps", "regular"]), seed=st.integers(0, 2**31))
def test_coverage_in_blocks_is_the_whole_log_coverage(samples, block, buffer, kind, seed):
    # every number the same, the median exactly, whatever the blocks and however few values the selection holds at once
    rng = np.random.default_rng(seed)
    steps = {
        "jitter": PERIOD_S * (1 + 1e-3 * rng.standard_normal(samples)),
        "few steps": rng.choice([PERIOD_S, PERIOD_S + 1e-9, 7 * PERIOD_S, 30 * PERIOD_S], samples),  # ties and gaps
        "regular": np.full(samples, PERIOD_S),
    }[kind]
    t = 1e3 + np.cumsum(steps)
    reference = 1e3 + PERIOD_S * np.arange(2 * samples) / 2
    kept = (float(t[samples // 4]), float(t[-1 - samples // 4]))
    whole = log_coverage("pl.csv", t, reference, kept)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("plpipe.core.coverage.SELECT_BUFFER", buffer)
        blocked = log_coverage("pl.csv", in_blocks(t, block), in_blocks(reference, block + 3), kept)
    assert blocked == whole
    assert whole.median_period_s == (float(np.median(np.diff(t))) if samples > 1 else 0.0)


@pytest.mark.parametrize("n", [1, 2, 3, 10, 11])
@pytest.mark.parametrize("buffer", [1, 2, 1 << 20])
def test_median_and_selection_are_exact(monkeypatch, n, buffer):
    monkeypatch.setattr("plpipe.core.coverage.SELECT_BUFFER", buffer)
    values = np.random.default_rng(n).uniform(1e-6, 1.0, n)
    assert median(in_blocks(values, 3), n) == float(np.median(values))
    assert select(in_blocks(values, 4), list(range(n)), n) == dict(enumerate(np.sort(values).tolist()))
    assert median(in_blocks(np.zeros(0), 3), 0) == 0.0


def test_gaps_across_block_boundaries_are_found_once(monkeypatch):
    t = np.concatenate([np.arange(10) * PERIOD_S, 0.2 + np.arange(5) * PERIOD_S, 0.3 + np.arange(3) * PERIOD_S])
    for size in (1, 9, 10, 11):  # the 0.09 -> 0.2 gap straddles a boundary for some of them
        assert find_gaps(in_blocks(t, size)) == find_gaps(t)
