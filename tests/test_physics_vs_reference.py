"""MuJoCo against the independent reference integration of the paper's equations (issue acceptance test)."""

from __future__ import annotations

import pytest

from quadsim.physics.validation import ATTITUDE_TOLERANCE, POSITION_TOLERANCE, random_case, run_case, run_validation


def test_twenty_random_cases_agree(params):
    """20 random piecewise-constant command sequences, random attitudes and rates, 3 s at the 1 ms RK4 step."""
    results = run_validation(20, seed=0, params=params)
    assert len(results) == 20
    for r in results:
        assert r.t[-1] == pytest.approx(3.0)
        assert max(abs(r.case.euler[:2])) <= 0.5
        assert r.max_position_error <= POSITION_TOLERANCE, r.case.seed
        assert r.max_attitude_error <= ATTITUDE_TOLERANCE, r.case.seed


@pytest.mark.parametrize(("kwargs", "what"), [({"gyroscopic": False}, "gyroscopic"), ({"drag": False}, "drag")])
def test_comparison_detects_a_missing_term(params, kwargs, what):
    """The comparison is sharp enough to see each term: without it the error is far larger than with it."""
    case = random_case(7, params, amplitude=0.2, max_rate=3.0)
    full = run_case(case, params)
    broken = run_case(case, params, **kwargs)
    assert full.max_attitude_error <= ATTITUDE_TOLERANCE
    worst = max(broken.max_position_error / POSITION_TOLERANCE, broken.max_attitude_error / ATTITUDE_TOLERANCE)
    assert worst > 1.0, f"removing the {what} term went unnoticed"


def test_semi_implicit_euler_misses_the_tolerance(params):
    """Why RK4 is the default: MuJoCo's first-order Euler drifts past 1e-3 m within 3 s at the same step."""
    case = random_case(0, params)
    rk4 = run_case(case, params)
    euler = run_case(case, params, integrator="Euler")
    assert rk4.max_position_error <= POSITION_TOLERANCE < euler.max_position_error
