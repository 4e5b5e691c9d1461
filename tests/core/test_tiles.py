"""Cache-sized tiles (plpipe.core.tiles)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.tiles import TILE_SAMPLES, tiles


@settings(max_examples=60, deadline=None)
@given(samples=st.integers(0, 3 * TILE_SAMPLES), size=st.sampled_from([7, 1000, TILE_SAMPLES]))
def test_tiles_cover_every_sample_once_in_order(samples, size):
    indices = np.arange(samples)
    covered = np.concatenate([indices[tile] for tile in tiles(samples, size)] or [indices])
    np.testing.assert_array_equal(covered, indices)
    lengths = [len(range(samples)[tile]) for tile in tiles(samples, size)]
    assert all(length == size for length in lengths[:-1]) and all(0 < length <= size for length in lengths)


def test_default_size_and_no_samples():
    assert [tile.start for tile in tiles(2 * TILE_SAMPLES + 1)] == [0, TILE_SAMPLES, 2 * TILE_SAMPLES]
    assert list(tiles(0)) == []
