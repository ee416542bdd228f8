"""PID with feedback linearisation: design by pole placement, the PID law's properties, MuJoCo step responses."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from quadsim.agents.pid import PID, AttitudeAltitudePID, PIDGains, default_limits, design_pid
from quadsim.control.feedback_linearization import channel_damping, generalised_input
from quadsim.experiments.step_response import step_response
from quadsim.physics.mixer import Mixer
from quadsim.physics.plant import QuadPlant


@pytest.mark.parametrize(("damping", "bandwidth"), [(0.534, 3.0), (41.2, 12.0), (22.7, 8.0), (0.0, 5.0)])
def test_design_places_the_requested_poles(damping, bandwidth):
    dt = 0.01
    kp, ki, kd = design_pid(damping, bandwidth, dt)
    a_d, b_d, *_ = cont2discrete((np.array([[0, 1], [0, -damping]]), np.array([[0], [1]]), np.eye(2), 0), dt)
    a_aug = np.block([[a_d, np.zeros((2, 1))], [np.array([[-dt, 0.0]]), np.ones((1, 1))]])
    b_aug = np.vstack([b_d, [[0.0]]])
    closed = a_aug - b_aug @ np.array([[kp, kd, -ki]])
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(closed).real), np.sort(np.exp(-bandwidth * np.array([1, 1.25, 1.5]) * dt)), rtol=1e-8
    )


def test_feedback_linearisation_eq27_with_gravity(params):
    eta = np.array([0.2, -0.1, 0.5])
    u = generalised_input([0.0, 1.0, 2.0, 3.0], eta, params)
    assert u[0] == pytest.approx(params.m * params.g / (np.cos(0.2) * np.cos(-0.1)))
    np.testing.assert_allclose(u[1:], [params.Ixx, 2 * params.Iyy, 3 * params.Izz])
    np.testing.assert_allclose(channel_damping(params)[1], params.Ar / params.Ixx)


def test_no_derivative_kick_on_a_set_point_step():
    gains = PIDGains(kp=2.0, ki=1.0, kd=5.0, output_min=-100, output_max=100)
    pid = PID(gains, 0.01)
    pid.update(0.0, 0.0)
    assert pid.update(1.0, 0.0) == pytest.approx(2.0 * 1.0)  # Kp e only: the measurement did not move


def test_anti_windup_stops_integrating_at_the_limit():
    gains = PIDGains(kp=1.0, ki=10.0, kd=0.0, output_min=-0.5, output_max=0.5)
    pid = PID(gains, 0.01)
    for _ in range(1000):
        assert pid.update(1.0, 0.0) == 0.5
    assert pid.saturated and pid.integral == 0.0  # never integrated while saturated with e pushing outwards
    assert pid.update(-1.0, 0.0) == -0.5  # recovers at once, no wound-up integral to unwind


def test_pid_fits_the_controller_protocol(params):
    from quadsim.control.protocols import Controller

    assert isinstance(AttitudeAltitudePID(params), Controller)


def test_yaw_error_wraps_across_pi(params):
    controller = AttitudeAltitudePID(params)
    v = controller.virtual_acceleration(np.array([1.0, 0, 0, np.pi - 0.05]), np.array([1.0, 0, 0, -np.pi + 0.05]))
    assert v[3] < 0  # the short way round is negative: -0.1 rad, not +6.18 rad


def test_bad_gains_and_bandwidths(params):
    with pytest.raises(ValueError, match=r"PIDGains\.kp must be finite"):
        PIDGains(kp=np.nan, ki=0, kd=0, output_min=-1, output_max=1)
    with pytest.raises(ValueError, match=r"PIDGains\.output_min must be < output_max"):
        PIDGains(kp=1, ki=0, kd=0, output_min=1, output_max=1)
    with pytest.raises(ValueError, match="bandwidth keys must be among"):
        AttitudeAltitudePID(params, bandwidth={"yaw": 3.0})


def test_limits_fit_inside_the_rotors(params):
    """At the limits of one channel (others at zero) the mixer needs no saturation."""
    limits = default_limits(params)
    mixer = Mixer(params)
    for i, axis in enumerate(("z", "phi", "theta", "psi")):
        for bound in limits[axis]:
            v = np.zeros(4)
            v[i] = bound
            assert not mixer.mix(generalised_input(v, np.zeros(3), params)).saturation.any, (axis, bound)


def test_hover_holds_and_recovers_with_pid(params):
    plant = QuadPlant(params)
    controller = AttitudeAltitudePID(params)
    plant.set_state(position=[0, 0, 1.2], euler=[0.1, -0.1, 0.2], body_rates=[0.5, 0.5, -0.5])
    reference = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(500):
        y = np.concatenate([[plant.position[2]], plant.euler])
        plant.apply_thrusts(plant.mixer.mix(controller.update(reference, y)).thrusts)
        plant.step(round(0.01 / plant.physics_dt))  # one 10-ms control period
    assert abs(plant.position[2] - 1.0) <= 1e-3
    assert np.max(np.abs(plant.euler)) <= 1e-4


# Specs the default gains are chosen to meet (docs/explanation/control.md, "PID with feedback linearisation"): overshoot
# (%), 2 % settling time (s).
SPECS = {"z": (20.0, 3.0), "phi": (10.0, 1.0), "theta": (10.0, 1.0), "psi": (5.0, 2.0)}


@pytest.mark.parametrize("axis", list(SPECS))
def test_step_responses_meet_the_specs(params, axis):
    r = step_response(axis, params=params)
    max_overshoot, max_settling = SPECS[axis]
    assert r.overshoot_pct <= max_overshoot
    assert r.settling_time_s <= max_settling
    assert abs(r.steady_state_error) <= 1e-3 * abs(r.step)
    assert r.saturated_periods == 0


def test_kernel_arrays_are_views_of_this_pids_state_after_copies_and_resets():
    """What the closed loop's compiled chain updates is the PID's own state: its kernel views write into it, a
    deep copy's into the copy's (not the original's), and after a reset into the new state."""
    import copy

    from quadsim import kernels
    from quadsim.physics.params import QuadParams

    pid = AttitudeAltitudePID(QuadParams.preset("paper"), 0.01, n=2).pid
    shape = (2, 4)

    def run(p, y):
        arrays = p.kernel_arrays(shape)
        out, sat = np.empty(8), np.empty(8, dtype=bool)
        empty = np.empty(0)
        kernels.pid_update(np.zeros(8), np.full(8, y), empty, False, *arrays, out, sat)
        return out

    run(pid, 0.01)
    twin = copy.deepcopy(pid)
    run(twin, 0.03)
    assert np.all(pid._last == 0.01) and np.all(twin._last == 0.03)  # the copy's update left the original alone
    run(pid, 0.03)
    for name in ("integral", "rate", "_last", "_started"):  # the same update on each: the same state
        np.testing.assert_array_equal(getattr(pid, name), getattr(twin, name))
    pid.reset()
    run(pid, 0.02)
    assert pid.integral.shape == shape and np.all(pid._last == 0.02) and np.all(pid._started)
