"""The altitude Kalman filter the z PID controls on under altitude noise, and the noise-weighted observer design."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadsim.agents.altitude_filter import (
    ACCEL_NOISE_STD,
    AltitudeFilter,
    altitude_estimate_kick,
    altitude_filter_gain,
)
from quadsim.faults import preset
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD
from quadsim.simulation.loop import constant_reference


def test_filter_is_stable_and_learns_the_accelerometer_bias() -> None:
    A, _, L = altitude_filter_gain(0.01, 0.03)
    C = np.array([1.0, 0.0, 0.0])
    assert np.max(np.abs(np.linalg.eigvals(A - np.outer(L, C)))) < 1.0
    # hovering, the accelerometer reading 0.2 m/s^2 too much, the altitude measured without noise
    f = AltitudeFilter(0.01, np.array([0.03]))
    for _ in range(20000):  # the bias pole is slow (0.999 per period): 200 s to 1e-6
        f.estimate(np.array([1.0]))
        f.update(np.array([0.2]))
    assert f.estimate(np.array([1.0]))[0] == pytest.approx(1.0, abs=1e-6)
    assert f.x[0, 1] == pytest.approx(0.0, abs=1e-6) and f.x[0, 2] == pytest.approx(0.2, abs=1e-6)


def test_the_kick_is_what_moves_the_estimate_beyond_the_vehicle() -> None:
    """altitude_estimate_kick against the filter (a known vertical acceleration, 3 cm of altitude noise, seed 0):
    each period [z_hat, w_hat] moves by the true acceleration plus a kick, white, of the predicted covariance."""
    dt, sigma = 0.01, 0.03
    A, B, _ = altitude_filter_gain(dt, sigma)
    rng = np.random.default_rng(0)
    f = AltitudeFilter(dt, np.array([sigma]))
    z, w, kicks = 1.0, 0.0, []
    for k in range(30000):
        a = 0.5 * np.sin(0.3 * k * dt)  # the true vertical acceleration (m/s^2)
        f.estimate(np.array([z + sigma * rng.standard_normal()]))
        before = f.x[0].copy()
        f.update(np.array([a + ACCEL_NOISE_STD * rng.standard_normal()]))
        kicks.append(f.x[0, :2] - (A @ before + B * a)[:2])
        z, w = z + dt * w + dt * dt / 2 * a, w + dt * a
    kicks = np.array(kicks[2000:])
    np.testing.assert_allclose(np.cov(kicks.T), altitude_estimate_kick(dt, sigma), rtol=0.1)
    for j in range(2):
        assert abs(np.corrcoef(kicks[1:, j], kicks[:-1, j])[0, 1]) < 0.05  # white
    with pytest.raises(ValueError, match="need sigma_z"):
        altitude_estimate_kick(dt, 0.0)


def test_vehicles_without_altitude_noise_pass_the_measurement() -> None:
    f = AltitudeFilter(0.01, np.array([0.0, 0.03]))
    z_hat = f.estimate(np.array([1.2, 1.2]))
    assert z_hat[0] == 1.2
    f.update(np.array([3.0, 3.0]))
    assert f.estimate(np.array([1.2, 1.2]))[0] == 1.2 and f.x[0, 0] == 0.0  # the first row never moves


def test_filtered_altitude_keeps_the_thrust_off_its_limits() -> None:
    """Hover with the default noise (3 cm on z): the controllers on the filter's estimate, against the raw z."""
    config = SimulationConfig(duration=15.0, sensor_noise_std=DEFAULT_SENSOR_NOISE_STD, observer=False, ftc=False)
    filtered = simulate(config, constant_reference(psi=0.5))
    plain = simulate(dataclasses.replace(config, altitude_filter=False), constant_reference(psi=0.5))
    late = filtered.t >= 5.0
    thrust = filtered.u_cmd[late, 0].std(), plain.u_cmd[late, 0].std()
    assert thrust[0] < 1.0 and thrust[0] < 0.4 * thrust[1]
    assert not np.any(filtered.saturation[late]) and np.any(plain.saturation[late])
    assert np.std(filtered.y_true[late, 0] - 1.0) < 0.6 * np.std(plain.y_true[late, 0] - 1.0)
    # what the controllers saw is the estimate, smoother than the measurement
    assert np.std(np.diff(filtered.y_control[late, 0])) < 0.2 * np.std(np.diff(filtered.y_meas[late, 0]))


def test_noise_weighted_observer_estimates_the_thrust_bias_under_altitude_noise() -> None:
    """Paper-3's 5 N thrust bias (onsets 45 s earlier) with the default noise on every output, z included, both
    observers fed the filter's altitude estimate: the Kalman-weighted one within 5 %, pole placement (too fast for
    the noise) more than 1.4 times its error (about 5 % of the bias)."""
    errors = {}
    for method in ("place", "kalman"):
        config = SimulationConfig(
            duration=20.0, faults=preset("paper-3", time_shift=-45.0), sensor_noise_std=DEFAULT_SENSOR_NOISE_STD,
            observer_channels=("T", "tau_phi"), observer_method=method,
        )  # fmt: skip
        ro = simulate(config, constant_reference(psi=0.5))
        late = ro.t >= 10.0
        errors[method] = np.mean(np.abs(ro.f_hat[late, 0] - ro.f_true[late, 0]))
        if method == "kalman":
            assert np.count_nonzero(np.any(ro.saturation != 0, axis=1)) < 0.01 * len(ro.t)
    assert errors["kalman"] < 0.05 * 5.0 and errors["place"] > 1.4 * errors["kalman"]


def test_the_z_agent_observes_the_altitude_the_controllers_see():
    """QuadFault-v0 on z with altitude noise: y in the observation is the filter's estimate, as for the PID."""
    import gymnasium as gym

    import quadsim  # noqa: F401  registers QuadFault-v0

    env = gym.make("quadsim:QuadFault-v0", axis="z", sensor_noise_std=(0.03, 0.003, 0.003, 0.008)).unwrapped
    env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.05], dtype=np.float32))
        seen = env.loop.controller_view()[0, 0]
        assert obs[0] == np.float32(seen) and seen != env.loop.measure()[1][0, 0]
