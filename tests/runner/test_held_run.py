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


def test_a_run_reads_its_tables_from_memory_with_the_same_outputs(simulated, tmp_path, monkeypatch):
    served = _run(simulated, tmp_path / "memory", monkeypatch, held.HELD_BYTES)
    assert {"ingest.parquet", "positions.parquet", "fused.parquet", "bias.parquet"} <= set(served)
    assert _run(simulated, tmp_path / "disk", monkeypatch, 0) == []
    assert differences(snapshot(tmp_path / "memory"), snapshot(tmp_path / "disk")) == []
