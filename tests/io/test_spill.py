"""A spilled column (plpipe.io.spill): what was appended comes back in blocks, as often as asked, and no file is left."""

from __future__ import annotations

import os

import numpy as np
import pytest
from plpipe.io.spill import SpilledColumn


@pytest.mark.parametrize("block", [1, 3, 1 << 20])
def test_appended_values_come_back_in_blocks_each_time(monkeypatch, block):
    monkeypatch.setattr("plpipe.io.spill.SPILL_BLOCK_VALUES", block)
    values = np.random.default_rng(4).standard_normal(10)
    with SpilledColumn() as spill:
        spill.append(values[:4])
        spill.append(values[4:].astype(np.float32).astype(np.float64))
        spill.append(np.zeros(0))
        expected = np.concatenate([values[:4], values[4:].astype(np.float32).astype(np.float64)])
        for _ in range(2):  # read again from the start
            blocks = list(spill.blocks())
            assert all(b.size <= block for b in blocks) and spill.size == 10
            np.testing.assert_array_equal(np.concatenate(blocks), expected)
        spill.append(np.array([7.0]))  # appending after a reading goes at the end
        assert np.concatenate(list(spill.blocks()))[-1] == 7.0 and spill.size == 11


def test_the_spill_file_has_no_name(tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # TMPDIR read again
    with SpilledColumn() as spill:
        spill.append(np.arange(5.0))
        assert os.listdir(tmp_path) == []  # already unlinked while in use
    assert os.listdir(tmp_path) == []
