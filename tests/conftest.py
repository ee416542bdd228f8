"""Shared fixtures."""

from __future__ import annotations

import pytest

from quadsim.params import QuadParams


@pytest.fixture(scope="session")
def params() -> QuadParams:
    return QuadParams.preset("paper")
