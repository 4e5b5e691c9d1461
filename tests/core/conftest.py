"""Fixtures of the core tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.helpers.kernels import KERNELS, fusion_kernel, kinematics_kernel


@pytest.fixture(scope="module", params=KERNELS)
def each_kinematics_kernel(request: pytest.FixtureRequest) -> Iterator[str]:
    """Every test of a module that uses it runs once with each kinematics implementation (module-wide: hypothesis allows it)."""
    with kinematics_kernel(request.param):
        yield request.param


@pytest.fixture(scope="module", params=KERNELS)
def each_fusion_kernel(request: pytest.FixtureRequest) -> Iterator[str]:
    """Every test of a module that uses it runs once with each fusion implementation (module-wide: hypothesis allows it)."""
    with fusion_kernel(request.param):
        yield request.param
