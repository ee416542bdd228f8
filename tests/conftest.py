"""Shared fixtures; loads the Hypothesis profile (``tests/hypothesis_profiles.py``) before any test module."""

from __future__ import annotations

import pytest

from quadsim.physics.params import QuadParams

import hypothesis_profiles  # noqa: F401  registers and loads the "ci" or "explore" profile


@pytest.fixture(scope="session")
def params() -> QuadParams:
    return QuadParams.preset("paper")


def pytest_configure(config: pytest.Config) -> None:
    # Until pyproject.toml registers it: tests that fly an hour of simulated time (about a minute of wall time).
    config.addinivalue_line("markers", "slow: a long-run test (about a minute); deselect with -m 'not slow'")
