"""fuse_block (issue 7): the stage's singular-posture message, found only after fusion fails, and its values."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from plpipe.core.fusion import fuse_mle
from plpipe.errors import InputError, NumericalError
from plpipe.io.columns import FUSED_FIELDS as FIELDS
from plpipe.io.columns import fuse_block
from plpipe.io.config import load_config
from plpipe.io.experiment import RunOptions, StageContext

from tests.helpers.builders import base_config, write_experiment

SCALE = 1e-10  # [m^2]
OFFSET = 1_000  # first sample of the block in the whole log


@pytest.fixture
def ctx(tmp_path):
    logs = {
        "enc.csv": pd.DataFrame({"t": [0.0, 0.1], **{c: [0, 0] for c in ("m1", "m2", "p1", "p2")}}),
        "laser.csv": pd.DataFrame({"t": [0.0, 1.0], "L1": [0.0, 0.0], "L2": [0.0, 0.0]}),
    }
    folder = write_experiment(tmp_path / "exp", base_config(), logs=logs)
    return StageContext(load_config(folder), RunOptions(processed_root=tmp_path / "processed"))


def block(ctx: StageContext, samples: int = 6, suffix: str = "") -> dict[str, np.ndarray]:
    """Per-system columns with well-conditioned covariances, and t = 0.5 s + sample / 10."""
    rng = np.random.default_rng(0)
    out = {"t": 0.5 + np.arange(samples) / 10}
    for system in ctx.config.systems:
        out[f"{system.name}_x{suffix}"] = 0.5 + 1e-5 * rng.normal(size=samples)
        out[f"{system.name}_y{suffix}"] = 0.1 + 1e-5 * rng.normal(size=samples)
        out[f"{system.name}_sxx{suffix}"] = SCALE * rng.uniform(1.0, 2.0, samples)
        out[f"{system.name}_sxy{suffix}"] = SCALE * rng.uniform(-0.5, 0.5, samples)
        out[f"{system.name}_syy{suffix}"] = SCALE * rng.uniform(1.0, 2.0, samples)
    return out


@pytest.mark.parametrize("suffix", ["", "_corr"])
def test_values_are_the_mle_of_the_block(ctx, suffix):
    columns = block(ctx, suffix=suffix)
    systems = ctx.config.systems
    fused = fuse_block(ctx, columns, OFFSET, suffix)
    expected = fuse_mle(
        *([columns[f"{s.name}_{f}{suffix}"] for s in systems] for f in FIELDS), weights=[s.weight for s in systems]
    )
    assert list(fused) == [f"mle_{f}{suffix}" for f in FIELDS]
    for f in FIELDS:
        np.testing.assert_array_equal(fused[f"mle_{f}{suffix}"], getattr(expected, f))


def test_singular_posture_is_named_by_system_sample_and_time(ctx):
    columns = block(ctx)
    columns["pl1_sxx"][4], columns["pl1_sxy"][4], columns["pl1_syy"][4] = SCALE, SCALE, SCALE  # rank one
    with pytest.raises(NumericalError) as caught:
        fuse_block(ctx, columns, OFFSET)
    assert caught.value.where == "system pl1"
    assert f"sample {OFFSET + 4}, t = 0.9 s" in caught.value.message
    assert caught.value.file == str(ctx.config.path)


def test_singular_posture_is_reported_before_an_earlier_non_finite_position(ctx):
    # as when the singular check ran first: a chain at a singular posture is the finding, whatever else is wrong
    columns = block(ctx)
    columns["manipulator_x"][1] = np.nan
    columns["pl1_sxx"][3], columns["pl1_sxy"][3], columns["pl1_syy"][3] = SCALE, -SCALE, SCALE
    with pytest.raises(NumericalError) as caught:
        fuse_block(ctx, columns, OFFSET)
    assert caught.value.where == "system pl1" and f"sample {OFFSET + 3}" in caught.value.message


def test_non_finite_covariance_counts_as_singular(ctx):
    columns = block(ctx)
    columns["manipulator_syy"][2] = np.inf
    with pytest.raises(NumericalError) as caught:
        fuse_block(ctx, columns, OFFSET)
    assert caught.value.where == "system manipulator" and f"sample {OFFSET + 2}" in caught.value.message


def test_non_finite_position_alone_is_fusion_input_error(ctx):
    columns = block(ctx)
    columns["pl1_y"][5] = np.nan
    with pytest.raises(InputError) as caught:
        fuse_block(ctx, columns, OFFSET)
    assert caught.value.where == "sample 5" and "'pl1'" in caught.value.message
