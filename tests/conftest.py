"""Shared fixtures; loads the Hypothesis profile (``tests/hypothesis_profiles.py``) before any test module."""

from __future__ import annotations

import pytest

from quadsim.physics.params import QuadParams

import hypothesis_profiles  # noqa: F401  registers and loads the "ci" or "explore" profile


@pytest.fixture(scope="session")
def params() -> QuadParams:
    return QuadParams.preset("paper")
