"""A run reads the tables it has just written from memory, and writes exactly what it writes reading them from disk."""

import pytest
from plpipe.io import held, parquet
from plpipe.io.experiment import RunOptions
from plpipe.runner.pipeline import run_experiment
from plpipe.simulate.writer import simulate_experiment

from tests.helpers.outputs import differences, snapshot


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return simulate_experiment(tmp_path_factory.mktemp("sim") / "exp", seed=11, duration_s=3.0, rate_hz=200.0)


@pytest.fixture(scope="module")
def simulated_parquet(simulated, tmp_path_factory):
    from benchmarks.data import parquet_experiment

    return parquet_experiment(simulated, tmp_path_factory.mktemp("sim-parquet") / "exp")


def _run(folder, root, monkeypatch, budget):
    served = []
    original = held.held_chunks

    def counting(path, columns, rows):
        chunks = original(path, columns, rows)
        if chunks is not None:
            served.append(path.name)
        return chunks

    monkeypatch.setattr(held, "HELD_BYTES", budget)
    monkeypatch.setattr(parquet, "held_chunks", counting)
    options = RunOptions(processed_root=root / "processed", reports_root=root / "reports", report_worker=False)
    assert run_experiment(folder, options).ran[0] == "ingest"
    assert held._held == {}  # nothing outlives the run
    return served


@pytest.mark.parametrize("logs", ["csv", "parquet"])
def test_a_run_reads_its_tables_from_memory_with_the_same_outputs(simulated, simulated_parquet, tmp_path, monkeypatch, logs):
    """ingest.parquet is held only when its rows are known in advance: from Parquet logs, not from CSV."""
    folder = simulated_parquet if logs == "parquet" else simulated
    served = _run(folder, tmp_path / "memory", monkeypatch, held.HELD_BYTES)
    assert {"positions.parquet", "fused.parquet", "bias.parquet"} <= set(served)
    assert ("ingest.parquet" in served) is (logs == "parquet")
    assert _run(folder, tmp_path / "disk", monkeypatch, 0) == []
    assert differences(snapshot(tmp_path / "memory"), snapshot(tmp_path / "disk")) == []


def test_the_last_stage_of_a_run_holds_nothing(simulated_parquet, tmp_path, monkeypatch):
    """plpipe bias: nothing reads bias.parquet afterwards in that process, so it is not held."""
    kept = []
    original = held.HeldTable

    def noting(identity, blocks, nbytes):
        kept.append(len(blocks))
        return original(identity, blocks, nbytes)

    monkeypatch.setattr(held, "HeldTable", noting)
    options = RunOptions(processed_root=tmp_path / "processed", reports_root=tmp_path / "reports")
    assert run_experiment(simulated_parquet, options, until="positions").ran == ["ingest", "positions"]
    assert len(kept) == 1  # ingest's table, read by positions; not positions' own
