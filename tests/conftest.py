"""Shared fixtures; loads the Hypothesis profile (``tests/hypothesis_profiles.py``) before any test module."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from quadsim.physics.params import QuadParams

import hypothesis_profiles  # noqa: F401  registers and loads the "ci" or "explore" profile


@pytest.fixture(scope="session")
def params() -> QuadParams:
    return QuadParams.preset("paper")


@pytest.fixture(scope="module")
def rerun_home(tmp_path_factory) -> Iterator[dict[str, str]]:
    """Rerun's SDK and CLI write their config and data (analytics settings) under a temp folder, not the user's:
    the XDG variables of a module's tests (``pytestmark = pytest.mark.usefixtures("rerun_home")``), as a dict for
    the subprocesses they start."""
    home = tmp_path_factory.mktemp("rerun_home")
    env = {"XDG_CONFIG_HOME": str(home / "config"), "XDG_DATA_HOME": str(home / "data")}
    with pytest.MonkeyPatch.context() as mp:
        for key, value in env.items():
            mp.setenv(key, value)
        yield env


@pytest.fixture(scope="session", autouse=True)
def design_cache(tmp_path_factory) -> Iterator[None]:
    """The suite's own disk cache of designs (quadsim.cache), not the user's: filled by the first test that designs,
    read by the rest and by the processes they start."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("QUADSIM_CACHE_DIR", str(tmp_path_factory.mktemp("quadsim_cache")))
        yield
