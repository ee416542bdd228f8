"""The full 12-state model in the loop: sensor faults on phi and theta estimated with a position fix, z and psi with a
second source, the position fix in the heading frame, and the configuration's checks."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.control.augmented import FaultObservabilityError, augment
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.physics.linear_model import linear_model
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.disturbances import ConstantWind
from quadsim.simulation.loop import constant_reference
from quadsim.simulation.metrics import convergence_times
from quadsim.simulation.scenario import load_scenario, parse_scenario

FIX = ("z", "phi", "theta", "psi", "x", "y")


@pytest.mark.parametrize(
    ("outputs", "sensor_channels", "estimable"),
    [
        (FIX, ("phi", "theta"), True),
        (FIX, ("psi",), False),
        (FIX, ("z",), False),
        ((*FIX, "psi_mag"), ("theta", "psi"), True),
        ((*FIX, "z_baro"), ("z",), True),
        ((*FIX, "z_baro"), ("z", "z_baro"), False),  # a bias on both sources at once
        ((*FIX, "psi_mag"), ("psi", "psi_mag"), False),
    ],
)
def test_rank_and_observability_checks_on_the_full_model(outputs, sensor_channels, estimable) -> None:
    plant = linear_model(model="full", outputs=outputs)
    if estimable:
        system = augment(plant, actuator_channels=("T", "tau_phi"), sensor_channels=sensor_channels)
        assert system.r == 2 + len(sensor_channels)
    else:
        with pytest.raises(FaultObservabilityError, match="cannot be estimated") as info:
            augment(plant, actuator_channels=("T", "tau_phi"), sensor_channels=sensor_channels)
        if len(sensor_channels) == 1:
            assert "second, independent source" in str(info.value)


def test_the_paper_model_says_to_measure_the_position() -> None:
    with pytest.raises(FaultObservabilityError, match="horizontal position fix"):
        augment(linear_model(), sensor_channels=("theta",))


@pytest.mark.parametrize("magnetometer", [False, True])
def test_paper_3_sensor_faults_estimated_and_compensated_on_the_mujoco_plant(magnetometer: bool) -> None:
    """Paper-3 (onsets 45 s earlier): theta's 0.15 rad bias within 5 % in <= 2 s, theta back within 0.005 rad of its
    set-point; with the magnetometer, psi's bias likewise."""
    schedule = preset("paper-3", time_shift=-45.0)
    config = SimulationConfig(
        duration=30.0, faults=schedule, sensors=(*FIX, "psi_mag") if magnetometer else FIX, observer_model="full",
        observer_channels=None if magnetometer else ("T", "tau_phi", "theta"),
    )  # fmt: skip
    ro = simulate(config, constant_reference(psi=0.5))
    assert ro.terminated is None
    times = convergence_times(ro, schedule, tolerance=0.05)
    assert times[("theta", 15.0)] <= 2.0
    j = ro.channels.index("theta")
    assert ro.f_hat[-1, j] == pytest.approx(0.15, rel=0.05)
    late = ro.t >= 17.0
    assert np.max(np.abs(ro.y_true[late, 2])) < 0.005  # the true attitude, not the biased measurement
    assert np.max(np.abs(ro.y_meas[late, 2] - 0.15)) < 0.005  # the sensor still reads the bias
    if magnetometer:
        assert times[("psi", 25.0)] <= 2.0
        assert np.max(np.abs(ro.y_true[ro.t >= 27.0, 3] - 0.5)) < 0.005
    else:
        assert "psi" not in ro.channels


def test_position_fix_is_in_the_heading_frame() -> None:
    """Flying to a heading of 1.5 rad in a wind along world x, the fix of period k reads R(psi_{k-1})^T (position -
    start), psi_{k-1} the heading the controllers saw in the period before."""
    config = SimulationConfig(
        duration=3.0, sensors=FIX, observer=False, ftc=False, wind=ConstantWind(velocity=(2, 0, 0))
    )
    ro = simulate(config, constant_reference(psi=1.5))
    dx, dy = ro.position[1:, 0], ro.position[1:, 1]
    heading = ro.y_control[:-1, 3]
    c, s = np.cos(heading), np.sin(heading)
    assert np.ptp(dx) > 0.1 and heading[-1] > 1.2  # the wind moved it; it turned
    np.testing.assert_allclose(ro.y_true[1:, 4], c * dx + s * dy, atol=1e-12)
    np.testing.assert_allclose(ro.y_true[1:, 5], -s * dx + c * dy, atol=1e-12)
    # the second sources measure the same states (their columns exist; unused, as here, they are never read)
    np.testing.assert_array_equal(ro.y_true[:, 6], ro.y_true[:, 0])
    np.testing.assert_array_equal(ro.y_true[:, 7], ro.y_true[:, 3])


def test_position_hold_steps_and_rejects_a_steady_wind() -> None:
    """A 1 m step of the held position at heading 0 and 1.5 rad; station kept in a 3 m/s wind (the integral)."""
    for psi in (0.0, 1.5):
        ro = simulate(
            SimulationConfig(duration=12.0, sensors=FIX, hold_position=(1.0, 0.0), observer=False, ftc=False),
            constant_reference(psi=psi),
        )
        assert ro.terminated is None
        assert np.max(ro.position[:, 0]) < 1.15  # overshoot under 15 %
        assert np.max(np.abs(ro.position[ro.t >= 9.0, 0] - 1.0)) < 0.02
        assert np.max(np.abs(ro.euler[:, :2])) < 0.35  # the tilt limit (0.3 rad) and the attitude loop's overshoot
    windy = SimulationConfig(
        duration=30.0, sensors=FIX, hold_position=(0.0, 0.0), observer=False, ftc=False,
        wind=ConstantWind(velocity=(3.0, 1.0, 0.0)),
    )  # fmt: skip
    ro = simulate(windy, constant_reference(psi=0.5))
    assert np.max(np.abs(ro.position[:, :2])) < 0.3 and np.max(np.abs(ro.position[-1, :2])) < 0.01


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sensors": ("z", "phi", "theta")}, "sensors must be"),
        ({"sensors": (*FIX[:4], "gps")}, "sensors must be"),
        ({"sensors": (*FIX[:4], "x")}, "x and y together"),
        ({"observer_model": "full"}, "needs the position fix"),
        ({"observer_model": "twelve"}, "observer_model must be one of"),
        ({"observer_method": "wiener"}, "observer_method"),
        ({"aux_noise_std": (0.1, -1.0, 0.0, 0.0)}, "aux_noise_std"),
        ({"hold_position": (1.0, 0.0)}, "needs the position fix"),
        ({"hold_position": (1.0,), "sensors": FIX}, "hold_position must be"),
        ({"faults": FaultSchedule([FaultSpec(target="psi_mag", beta=0.1)])}, "does not measure"),
    ],
)
def test_config_checks_the_sensors(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        SimulationConfig(**kwargs)


def test_scenario_sensors_table() -> None:
    scenario = load_scenario("paper-3-full")
    assert scenario.config.sensors == (*FIX, "psi_mag") and scenario.config.observer_model == "full"
    assert scenario.config.observer_method == "lqr"
    parsed = parse_scenario({"sensors": {"extra": ["x", "y", "z_baro"], "noise_std": "default"}})
    assert parsed.config.aux_noise_std == (0.02, 0.02, 0.1, 0.01)
    with pytest.raises(ValueError, match=r"sensors.extra\[0\]: unknown sensor 'gps'"):
        parse_scenario({"sensors": {"extra": ["gps"]}})
    with pytest.raises(ValueError, match=r"sensors.noise_std.lidar: unknown key"):
        parse_scenario({"sensors": {"extra": ["x", "y"], "noise_std": {"lidar": 0.1}}})


def test_position_step_response_is_what_the_readme_lists() -> None:
    from quadsim.experiments.step_response import position_step_response

    r = position_step_response("y")
    assert r.overshoot_pct < 15.0 and r.settling_time_s < 7.0 and abs(r.steady_state_error) < 1e-3
    with pytest.raises(ValueError, match="axis must be one of"):
        position_step_response("z")


def test_a_vehicle_flies_as_alone_beside_one_with_more_sensors() -> None:
    """Noise on both: the paper-sensor vehicle's noise does not depend on the batch measuring eight columns."""
    from quadsim.simulation import simulate_batch
    from quadsim.simulation.disturbances import DEFAULT_AUX_NOISE_STD, DEFAULT_SENSOR_NOISE_STD

    plain = SimulationConfig(duration=2.0, sensor_noise_std=DEFAULT_SENSOR_NOISE_STD, seed=3)
    full = SimulationConfig(
        duration=2.0, sensor_noise_std=DEFAULT_SENSOR_NOISE_STD, aux_noise_std=DEFAULT_AUX_NOISE_STD, seed=4,
        sensors=(*FIX, "psi_mag"), observer_model="full", observer_method="kalman",
    )  # fmt: skip
    batch = simulate_batch([plain, full])
    for k, config in enumerate((plain, full)):
        alone = simulate(config)
        for name in ("position", "y_meas", "u", "f_hat"):
            np.testing.assert_array_equal(getattr(batch[k], name)[:, :4], getattr(alone, name)[:, :4], err_msg=name)
