"""Control allocation for any airframe: exact inverse, limits, saturation report, failed rotors, rank errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe
from quadsim.physics.allocation import METHODS, Allocator, compare_methods
from quadsim.physics.controllability import analyse
from quadsim.physics.mixer import Mixer
from quadsim.physics.params import QuadParams

from hypothesis_profiles import examples

PRESETS = sorted(AIRFRAME_PRESETS)
unit = st.floats(0.0, 1.0)


@settings(max_examples=examples(40))
@given(st.sampled_from(PRESETS), st.sampled_from(METHODS), st.lists(unit, min_size=6, max_size=6))
def test_attainable_wrenches_are_met_exactly_within_limits(name, method, share):
    """u = B f0 for thrusts f0 within limits: the allocation gives B f = u, every f_i within its limits."""
    a = Airframe.preset(name)
    f0 = a.thrust_min + np.array(share[: a.n_rotors]) * (a.thrust_max - a.thrust_min)
    u = a.wrench(f0)
    result = Allocator(a, method=method).allocate(u)
    assert result.exact
    np.testing.assert_allclose(a.wrench(result.thrusts), u, rtol=0, atol=1e-9 * a.hover_thrust)
    assert np.all(result.thrusts >= a.thrust_min) and np.all(result.thrusts <= a.thrust_max)
    assert result.describe() == ""


def test_healthy_quad_allocation_is_the_mixers_eq_26():
    params = QuadParams.preset("paper")
    mixer, alloc = Mixer(params), Allocator(Airframe.preset("paper"))
    u = mixer.wrench(np.random.default_rng(0).uniform(0.2, 2.5, (100, 4)))
    np.testing.assert_allclose(alloc.allocate(u).thrusts, mixer.thrusts(u), rtol=1e-12, atol=1e-13)


def test_hexacopter_uses_the_minimum_norm_solution_near_hover():
    a = Airframe.preset("firefly")
    u = a.hover_wrench + np.array([0.5, 0.05, -0.03, 0.01])
    f = Allocator(a).allocate(u).thrusts
    np.testing.assert_allclose(f, np.linalg.pinv(a.effectiveness()) @ u, rtol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_saturation_is_reported_never_silent(method):
    a = Airframe.preset("firefly")
    u = np.array([1.2 * a.thrust_max.sum(), 0.0, 0.0, 0.0])  # more thrust than the rotors have
    result = Allocator(a, method=method).allocate(u)
    assert not result.exact
    np.testing.assert_allclose(result.thrusts, a.thrust_max)
    assert result.saturated.all()
    np.testing.assert_allclose(result.error, [-0.2 * a.thrust_max.sum(), 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(result.achieved, a.wrench(result.thrusts), atol=1e-12)
    assert "T off by" in result.describe()


def test_lsq_is_never_worse_than_rpi_and_both_meet_every_attainable_wrench():
    rows = compare_methods("firefly", samples=300)
    by = {r["method"]: r for r in rows}
    assert 0.0 < by["lsq"]["attainable_share"] < 1.0  # the draw has wrenches inside and outside the set
    for r in rows:
        assert r["exact_share"] == pytest.approx(by["lsq"]["attainable_share"])
    assert by["lsq"]["max_excess_error"] == 0.0 and by["rpi+lsq"]["max_excess_error"] == pytest.approx(0.0, abs=1e-9)
    assert by["rpi"]["mean_excess_error"] >= 0.0


@pytest.mark.parametrize("name", ["firefly", "firefly_ppnnpn"])
@pytest.mark.parametrize("lost", range(6))
def test_hexacopter_reallocates_hover_after_a_rotor_loss(name, lost):
    """A failed rotor leaves B; the others hold hover, B_healthy f = m g e1, wherever the hover is attainable
    (every loss for P N P N P N, with the opposite rotor at 0; losses of rotors 1-4 for P P N N P N)."""
    a = Airframe.preset(name)
    result = Allocator(a, failed=[lost]).allocate(a.hover_wrench)
    assert result.thrusts[lost] == 0.0
    attainable = analyse(a, failed=[lost]).acai >= 0
    assert bool(result.exact) == attainable
    healthy = np.delete(np.arange(6), lost)
    achieved = a.effectiveness()[:, healthy] @ result.thrusts[healthy]
    if attainable:
        np.testing.assert_allclose(achieved, a.hover_wrench, atol=1e-9 * a.hover_thrust)
    assert np.all(result.thrusts >= 0) and np.all(result.thrusts <= a.thrust_max)


def test_stuck_rotor_keeps_its_thrust():
    a = Airframe.preset("firefly_ppnnpn")
    stuck = np.zeros(6)
    stuck[1] = 1.0
    u = a.hover_wrench
    result = Allocator(a, failed=[False, True, False, False, False, False], stuck=stuck).allocate(u)
    assert result.thrusts[1] == 1.0 and result.exact
    np.testing.assert_allclose(a.wrench(result.thrusts), u, atol=1e-9 * a.hover_thrust)


def test_quad_with_a_lost_rotor_is_a_rank_error_naming_it():
    a = Airframe.preset("paper")
    with pytest.raises(ValueError, match=r"airframe 'paper' \(failed rotors: 2\).*rank 3 < 4.*axes=\(0, 1, 2\)"):
        Allocator(a, failed=[1])
    # Giving up yaw: hover holds with the opposite rotor (4) stopped.
    result = Allocator(a, failed=[1], axes=(0, 1, 2)).allocate(a.hover_wrench)
    assert result.exact
    np.testing.assert_allclose(result.thrusts, [a.hover_thrust / 2, 0.0, a.hover_thrust / 2, 0.0], atol=1e-12)
    assert result.error[3] == 0.0 and result.achieved[3] != 0.0  # yaw not controlled: not an error


def test_vectorised_over_rows_and_shapes():
    a = Airframe.preset("firefly")
    alloc = Allocator(a)
    u = a.hover_wrench + np.random.default_rng(2).normal(0, [3.0, 0.3, 0.3, 0.05], (2, 3, 4))
    batch = alloc.allocate(u)
    assert batch.thrusts.shape == (2, 3, 6) and batch.error.shape == (2, 3, 4) and batch.exact.shape == (2, 3)
    for idx in np.ndindex(2, 3):
        one = alloc.allocate(u[idx])
        np.testing.assert_allclose(batch.thrusts[idx], one.thrusts, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "qp"}, "method must be one of"),
        ({"axes": (3, 1)}, "axes must be increasing"),
        ({"weights": (1, 1, 0, 1)}, "weights must be 4 finite numbers > 0"),
        ({"failed": [7]}, r"failed rotor indices must be integers in 0..5"),
        ({"failed": [True, False]}, "failed must be 6 booleans"),
        ({"failed": [0], "stuck": [-1, 0, 0, 0, 0, 0]}, r"stuck thrust of rotor 1 must be in \[0,"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Allocator(Airframe.preset("firefly"), **kwargs)


def test_bad_wrench_is_refused():
    alloc = Allocator(Airframe.preset("firefly"))
    with pytest.raises(ValueError, match=r"wrench must be finite \[T, tau_x, tau_y, tau_z\]"):
        alloc.allocate([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="wrench must be finite"):
        alloc.allocate([np.nan, 0.0, 0.0, 0.0])
