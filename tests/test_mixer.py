"""The mixer: eq (8) and its exact inverse eq (26), and the saturation report."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from quadsim.physics.mixer import ROTOR_DIRECTIONS, ROTOR_SPIN, Mixer

from hypothesis_profiles import examples

finite = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=examples(200))
@given(arrays(float, (5, 4), elements=finite))
def test_round_trip_both_ways(params, u):
    mixer = Mixer(params)
    np.testing.assert_allclose(mixer.wrench(mixer.thrusts(u)), u, atol=1e-9)
    np.testing.assert_allclose(mixer.thrusts(mixer.wrench(u)), u, atol=1e-9)


def test_wrench_is_r_cross_f_plus_reaction_torque(params):
    """Eq (8) from first principles: tau = sum r_i x (0, 0, f_i) - spin_i (b/k) f_i e3."""
    mixer = Mixer(params)
    rng = np.random.default_rng(1)
    f = rng.uniform(0, 2, 4)
    tau = sum(np.cross(params.L * ROTOR_DIRECTIONS[i], [0, 0, f[i]]) for i in range(4))
    tau = tau - np.array([0, 0, params.b / params.k]) * (ROTOR_SPIN @ f)
    np.testing.assert_allclose(mixer.wrench(f), [f.sum(), *tau], atol=1e-15)


def test_eq26_in_rotor_speeds(params):
    """omega_i^2 of eq (26) as printed, e.g. omega_1^2 = T/4k - tau_theta/2kL - tau_psi/4b."""
    T, tp, tt, ty = 4.6, 0.01, -0.02, 0.003
    k, L, b = params.k, params.L, params.b
    expected = [
        T / (4 * k) - tt / (2 * k * L) - ty / (4 * b),
        T / (4 * k) - tp / (2 * k * L) + ty / (4 * b),
        T / (4 * k) + tt / (2 * k * L) - ty / (4 * b),
        T / (4 * k) + tp / (2 * k * L) + ty / (4 * b),
    ]
    np.testing.assert_allclose(Mixer(params).thrusts([T, tp, tt, ty]) / k, expected, rtol=1e-12)


def test_saturation_is_reported_per_rotor(params):
    mixer = Mixer(params)
    hover = params.hover_thrust
    inside = mixer.mix([hover, 0, 0, 0])
    assert not inside.saturation.any and inside.saturation.describe() == ""
    result = mixer.mix([hover, 0.0, 1.0, 0.0])  # pitch torque beyond what rotors 1 and 3 can give
    requested = mixer.thrusts([hover, 0.0, 1.0, 0.0])
    assert requested[0] < 0 and requested[2] > params.thrust_max
    np.testing.assert_array_equal(result.saturation.clipped, [True, False, True, False])
    assert result.saturation.excess[0] == pytest.approx(requested[0])
    assert result.saturation.excess[2] == pytest.approx(requested[2] - params.thrust_max)
    np.testing.assert_allclose(result.thrusts[[0, 2]], [0.0, params.thrust_max])
    text = result.saturation.describe()
    assert "rotor 1 below min by" in text and "rotor 3 above max by" in text


def test_omega_gamma_sign(params):
    mixer = Mixer(params)
    f = np.array([1.2, 1.0, 1.2, 1.0])  # rotors 1 and 3 (counter-clockwise) faster
    w = np.sqrt(f / params.k)
    assert mixer.omega_gamma(f) == pytest.approx(w[0] - w[1] + w[2] - w[3])
    assert mixer.omega_gamma(f) > 0
    with pytest.raises(ValueError, match="rotor thrusts must be >= 0 N"):
        mixer.omega([-1.0, 1.0, 1.0, 1.0])


def test_a_vehicles_thrusts_do_not_depend_on_the_batch(params):
    """One vehicle's (4,) input, the same row among N, and N vehicles each with their own parameters: the same bits
    for that vehicle (the closed loop flies one vehicle and a batch through the same sums)."""
    from quadsim.physics.params import stack_params

    rng = np.random.default_rng(3)
    u = rng.normal(size=(7, 4)) * [10, 0.5, 0.5, 0.1]
    one = Mixer(params)
    batch = one.thrusts(u)
    for k in range(7):
        assert np.array_equal(one.thrusts(u[k]), batch[k])
        assert np.array_equal(one.wrench(batch[k]), one.wrench(batch)[k])
    other = dataclasses.replace(params, L=params.L * 1.5)
    mixed = Mixer(stack_params([params, other] * 3 + [params], 7))
    assert np.array_equal(mixed.thrusts(u)[0::2], batch[0::2])
    assert not np.array_equal(mixed.thrusts(u)[1::2], batch[1::2])
