"""Hypothesis profiles of the test suite, chosen by the environment variable ``QUADSIM_HYPOTHESIS_PROFILE``.

``ci`` (the default of ``make test`` and CI)
    ``derandomize=True``: every run draws the same examples, so a test passes or fails by the code alone, never by
    luck (a fresh clone has no example database to replay). ``deadline=None``: the work is numerical and its
    wall time depends on the machine's load; no test asserts wall time.
``explore`` (``make test-explore``)
    fresh randomness on every run and :data:`EXPLORE_FACTOR` times the examples of each test, with the example
    database on, to look for new counterexamples on purpose. A counterexample found this way is added to its test
    as an explicit ``@example`` so that the ``ci`` profile checks it on every run.
"""

from __future__ import annotations

import os

from hypothesis import settings

__all__ = ["EXPLORE_FACTOR", "PROFILE", "examples"]

#: How many more examples each test draws under the ``explore`` profile.
EXPLORE_FACTOR = 10
PROFILES = ("ci", "explore")
PROFILE = os.environ.get("QUADSIM_HYPOTHESIS_PROFILE", "ci")
if PROFILE not in PROFILES:
    raise ValueError(f"QUADSIM_HYPOTHESIS_PROFILE must be one of {PROFILES}, got {PROFILE!r}")

settings.register_profile("ci", derandomize=True, deadline=None, database=None, print_blob=True)
settings.register_profile(
    "explore", derandomize=False, deadline=None, print_blob=True, max_examples=100 * EXPLORE_FACTOR
)
settings.load_profile(PROFILE)


def examples(n: int) -> int:
    """``max_examples`` of a test that draws ``n`` examples under ``ci``: n, or n * EXPLORE_FACTOR to explore."""
    return n * EXPLORE_FACTOR if PROFILE == "explore" else n
