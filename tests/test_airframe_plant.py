"""BatchPlant of airframes: N rotors, one compiled model per airframe, one layout per batch, and the first-order
motor lag with its own time constant up and down, checked against the analytic step responses."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.physics.airframe import Airframe
from quadsim.physics.batch_plant import BatchPlant
from quadsim.physics.params import QuadParams


def _step(airframe: Airframe, plant: BatchPlant, command: np.ndarray, periods: int, substeps: int):
    """Hold ``command`` (N, R) for ``periods`` control periods of ``substeps`` physics steps; the acting thrusts and
    the heights after every physics step."""
    plant.apply_thrusts(command)
    thrusts, heights = [], []
    for _ in range(periods):
        for _ in range(substeps):
            plant.step(1)
            thrusts.append(plant.thrusts)
            heights.append(plant.qpos[:, 2].copy())
        # one call per control period, as the loop makes: the time constant is chosen at its start
    return np.array(thrusts), np.array(heights)


def _height(t, T0, Tc, m, g, tau):
    """Height (m) from 1 m at rest under the lagged total thrust T(t) = Tc + (T0 - Tc) exp(-t / tau) (N)."""
    return 1.0 + ((Tc - m * g) * t**2 / 2 + (T0 - Tc) * tau * (t - tau * (1 - np.exp(-t / tau)))) / m


def _lagged(f0, command, t, tau):
    return command + (f0 - command) * np.exp(-t / tau)


@pytest.mark.parametrize("several_models", [False, True])
def test_lag_steps_up_and_down_are_the_analytic_responses(several_models):
    """Firefly (tau_up 12.5 ms, tau_down 25 ms): a rotor commanded up follows c + (f0 - c) exp(-t / tau_up), one
    commanded down exp(-t / tau_down), after every physics step, in a batch of one model (Batch.expand) or several
    (each vehicle its own model copy)."""
    a = Airframe.preset("firefly")
    items = [a, a.replace(name="heavier", mass=1.6) if several_models else a]
    plant = BatchPlant(items, physics_dt=0.002, nthread=1)
    f0 = plant.thrusts
    command = f0.copy()
    command[0, [0, 2, 4]] += 0.8  # up
    command[0, [1, 3, 5]] -= 0.8  # down
    command[1] = f0[1] * 0.7  # all down
    dt, substeps = 0.002, 5
    plant.apply_thrusts(command)
    worst = apart = 0.0
    tau = np.where(command > f0, a.tau_up, a.tau_down)
    for k in range(1, 11):  # ten control periods of 10 ms
        plant.step(substeps)
        t = k * substeps * dt
        worst = max(worst, np.abs(plant.thrusts - _lagged(f0, command, t, tau)).max())
        apart = max(apart, np.abs(plant.thrusts - _lagged(f0, command, t, a.tau_up)).max())
    assert worst <= 1e-12
    assert apart > 0.1  # not the response of one time constant both ways: the test tells them apart


def test_the_body_rises_with_the_lagged_thrust():
    """Firefly at hover (no vertical drag), every rotor stepped up then down: the height follows the double
    integral of the lagged thrust, z = z0 + ((T_c - m g) t^2 / 2 + (T_0 - T_c) tau (t - tau (1 - exp(-t / tau))))
    / m, with tau_up going up and tau_down coming down, to RK4's accuracy (1e-7 m over 0.1 s at 1 ms); the other
    time constant would be millimetres off."""
    a = Airframe.preset("firefly")
    assert a.linear_drag[2] == 0.0
    m, g = a.mass, a.g
    for sign, tau, other in ((1.0, a.tau_up, a.tau_down), (-1.0, a.tau_down, a.tau_up)):
        plant = BatchPlant(a, physics_dt=0.001, nthread=1)
        f0 = plant.thrusts
        command = f0 * (1 + sign * 0.3)
        _, z = _step(a, plant, command, periods=10, substeps=10)
        t = 0.001 * np.arange(1, 101)
        T0, Tc = f0.sum(), command.sum()

        assert np.abs(z[:, 0] - _height(t, T0, Tc, m, g, tau)).max() <= 1e-7
        assert np.abs(z[:, 0] - _height(t, T0, Tc, m, g, other)).max() > 1e-3


def test_a_motor_ideal_one_way_takes_its_command_at_once():
    """tau_down = 0: a rotor slowing down is an ideal motor (its thrust is the command after the step), one speeding
    up lags."""
    a = Airframe.preset("hummingbird").replace(name="fast-brake", tau_down=0.0)
    plant = BatchPlant(a, physics_dt=0.005, nthread=1)
    f0 = plant.thrusts
    command = f0 + np.array([[0.5, -0.5, 0.5, -0.5]])
    plant.apply_thrusts(command)
    plant.step(2)
    np.testing.assert_array_equal(plant.thrusts[0, [1, 3]], command[0, [1, 3]])
    np.testing.assert_allclose(plant.thrusts[0, [0, 2]], _lagged(f0, command, 0.01, a.tau_up)[0, [0, 2]], rtol=1e-12)


def test_symmetric_lag_needs_no_per_period_time_constant():
    a = Airframe.preset("hummingbird_rotorpy")  # tau 5 ms both ways
    plant = BatchPlant(a, physics_dt=0.001, nthread=1)
    f0 = plant.thrusts
    command = f0 * np.array([[1.5, 0.5, 1.5, 0.5]])
    plant.apply_thrusts(command)
    plant.step(7)
    np.testing.assert_allclose(plant.thrusts, _lagged(f0, command, 0.007, 0.005), rtol=0, atol=1e-12)


def test_the_flywheel_carries_the_airframes_net_rotor_momentum():
    """h = I_r sum_i spin_i sqrt(f_i / kf_i) about body z after every command (the hexacopter's spins)."""
    a = Airframe.preset("firefly").without_motor_lag()
    plant = BatchPlant(a, nthread=1)
    plant.set_state(position=[0, 0, 2], euler=[0, 0, 0], body_rates=[0.1, -0.2, 0.3])
    f = a.hover_thrusts() * np.array([1.1, 0.9, 1.2, 0.8, 1.0, 1.05])
    plant.apply_thrusts(f[None])
    absolute_spin = plant.qvel[0, 6] + plant.qvel[0, 5]
    assert absolute_spin == pytest.approx(float(a.net_rotor_speed(f)), rel=1e-12)


def test_one_batch_holds_one_model_layout():
    """Plus quads and airframes, or airframes of other rotor counts, flywheels or lags, do not share a Batch: a
    ValueError says why and what to do; equal layouts share one (one compiled model per distinct airframe)."""
    cases = [
        ([QuadParams.preset("paper"), Airframe.preset("hummingbird")], "mixes QuadParams .* and Airframes"),
        ([Airframe.preset("firefly"), Airframe.preset("hummingbird")], "4 rotors, a flywheel"),
        ([Airframe.preset("crazyflie2x"), Airframe.preset("hummingbird_rotorpy")], "no motor lag"),
        ([Airframe.preset("hummingbird"), Airframe.preset("hummingbird_rotorpy")], "no flywheel"),
    ]
    for items, words in cases:
        with pytest.raises(ValueError, match=rf"{words}.*fly them in separate plants \(simulate_batch does\)"):
            BatchPlant(items, nthread=1)
    a, b = Airframe.preset("firefly"), Airframe.preset("firefly_ppnnpn")
    plant = BatchPlant([a, b, a], nthread=1)
    assert plant.n_rotors == 6 and plant.thrusts.shape == (3, 6)
    assert plant.get_model(0) is plant.get_model(2) and plant.get_model(1) is not plant.get_model(0)
    with pytest.raises(ValueError, match=r"thrusts must be an array of shape \(3, 6\)"):
        plant.apply_thrusts(np.ones((3, 4)))
