"""The closed loop on the MuJoCo plant: faults, PI observer and FTC with the paper's scenarios (onsets shifted)."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.control.augmented import FaultObservabilityError
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.simulation import ClosedLoop, SimulationConfig, simulate, simulate_batch
from quadsim.simulation.metrics import convergence_times, summarize

SHIFT = -48.0  # paper onsets 50, 60, 70, 80 s -> 2, 12, 22, 32 s


@pytest.mark.parametrize(("name", "duration", "limit"), [("paper-1", 6.0, 1.5), ("paper-2", 36.0, 1.0)])
def test_observer_captures_the_faults_on_mujoco(name, duration, limit):
    schedule = preset(name, time_shift=SHIFT)
    rollout = simulate(SimulationConfig(duration=duration, faults=schedule))
    assert rollout.terminated is None
    assert rollout.channels == ("T", "tau_phi", "tau_theta", "tau_psi")
    times = convergence_times(rollout, schedule)
    assert len(times) == 4
    for key, t in times.items():
        assert t <= limit, (key, t)


@pytest.mark.parametrize("name", ["paper-1", "paper-2"])
def test_ftc_keeps_flying_where_no_ftc_fails(name):
    schedule = preset(name, time_shift=SHIFT)
    duration = 36.0
    with_ftc = simulate(SimulationConfig(duration=duration, faults=schedule, ftc=True))
    without = simulate(SimulationConfig(duration=duration, faults=schedule, ftc=False))
    assert with_ftc.terminated is None
    settled = with_ftc.t > max(schedule.onsets) + 3.0
    assert np.max(np.abs(with_ftc.y_true - with_ftc.reference)[settled]) <= 1e-3
    # Without compensation the saturated PID loses the vehicle (paper Fig. 5: "without FTC").
    assert without.terminated is not None and without.terminated.startswith("flip")


def test_paper_3_sensor_biases_are_not_estimable_and_remain():
    """A constant bias on a measured angle looks like a real attitude offset: the rank condition fails.

    With the observer on the actuator channels only, the actuator faults are compensated and the sensor biases
    pass into the attitude (the controller tracks the biased measurement).
    """
    schedule = preset("paper-3", time_shift=SHIFT)
    with pytest.raises(FaultObservabilityError, match="theta"):
        simulate(SimulationConfig(duration=1.0, faults=schedule))
    rollout = simulate(SimulationConfig(duration=30.0, faults=schedule, observer_channels=("T", "tau_phi")))
    assert rollout.terminated is None
    late = rollout.t > 27.0
    offset = rollout.y_true[late] - rollout.reference[late]
    np.testing.assert_allclose(offset[:, 2], -0.15, atol=1e-3)  # theta flies 0.15 rad below the set-point
    np.testing.assert_allclose(offset[:, 3], -0.01, atol=1e-3)
    np.testing.assert_allclose(offset[:, :2], 0.0, atol=1e-3)  # T and tau_phi faults compensated


def test_summary_numbers_follow_the_rollout():
    schedule = preset("paper-1", time_shift=-46.0)  # onset at 4 s
    rollout = simulate(SimulationConfig(duration=10.0, faults=schedule))
    summary = summarize(rollout, schedule)
    assert summary["onsets_s"] == [4.0] and summary["terminated"] is None
    assert summary["flown_s"] == pytest.approx(rollout.t[-1])
    # The RMS tracking errors from the rollout's own arrays (angle errors stay far below pi here: no wrapping).
    error = rollout.y_true[:, :4] - rollout.reference
    assert np.max(np.abs(error[:, 1:])) < 1.0
    for key, rows in (("rmse_all", rollout.t >= 0.0), ("rmse_before_faults", rollout.t < 4.0),
                      ("rmse_after_faults", rollout.t >= 4.0 + 5.0)):  # fmt: skip
        assert list(summary[key]) == ["z", "phi", "theta", "psi"]
        by_hand = [np.sqrt(np.sum(error[rows, i] ** 2) / np.count_nonzero(rows)) for i in range(4)]
        np.testing.assert_allclose(list(summary[key].values()), by_hand, rtol=1e-6, atol=0, err_msg=key)
    assert summary["rmse_after_faults"]["phi"] > 0.0  # the comparison above is not between zeros
    assert summary["rmse_before_faults"]["z"] < 1e-6  # hover before the faults
    for j, channel in enumerate(rollout.channels):
        final = summary["estimation"][channel]
        assert final["final_true"] == rollout.f_true[-1, j] and final["final_estimate"] == rollout.f_hat[-1, j]
        assert final["final_abs_error"] == abs(rollout.f_hat[-1, j] - rollout.f_true[-1, j])
    for channel in ("T", "tau_phi", "tau_theta", "tau_psi"):
        assert summary["estimation"][channel]["convergence_time_s"]["4"] <= 1.5


def test_rollout_records_and_saves(tmp_path):
    rollout = simulate(SimulationConfig(duration=0.5, faults=preset("paper-1", time_shift=-49.8)))
    n = rollout.t.size
    assert n == 50
    for name in ("position", "euler", "u_cmd", "u_applied", "thrusts", "f_true", "f_hat", "saturation"):
        assert getattr(rollout, name).shape[0] == n and np.all(np.isfinite(getattr(rollout, name)))
    path = tmp_path / "rollout.npz"
    rollout.save(str(path))
    data = np.load(path)
    np.testing.assert_array_equal(data["f_hat"], rollout.f_hat)
    assert list(data["channels"]) == list(rollout.channels)
    csv = tmp_path / "rollout.csv"
    rollout.to_csv(str(csv))
    table = np.genfromtxt(csv, delimiter=",", names=True)
    assert table.shape == (n,)
    np.testing.assert_allclose(table["position_z"], rollout.position[:, 2])
    np.testing.assert_allclose(table["f_hat_T"], rollout.f_hat[:, 0])


def test_same_seed_same_rollout_with_noise():
    config = SimulationConfig(duration=1.0, sensor_noise_std=(0.01, 0.002, 0.002, 0.002), seed=3)
    a, b = simulate(config), simulate(config)
    np.testing.assert_array_equal(a.y_meas, b.y_meas)
    np.testing.assert_array_equal(a.position, b.position)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"duration": 0.0}, "SimulationConfig.duration must be"),
        ({"control_dt": 0.0105}, "must be a whole multiple of physics_dt"),
        ({"sensor_noise_std": (0, 0, -1, 0)}, "sensor_noise_std must be 4 numbers >= 0"),
        ({"observer": False, "ftc": True}, "ftc needs observer=True"),
    ],
)
def test_bad_config(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SimulationConfig(**kwargs)


def test_closed_loop_override_drives_one_axis_and_resets(params):
    """The agent hook: a constant yaw virtual acceleration v gives psi = v t^2 / 2 at first (drag still small)."""
    loop = ClosedLoop(SimulationConfig(observer=False, ftc=False))
    reference = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(5):
        loop.step(reference, override={3: 2.0})
    t = loop.t[0]
    psi = loop.plant.euler[0, 2]
    damping = params.Ar / params.Izz
    expected = 2.0 / damping * (t - (1 - np.exp(-damping * t)) / damping)  # s_ddot = -a s_dot + v from rest
    assert psi == pytest.approx(expected, rel=0.05)
    loop.reset()
    assert loop.t[0] == 0.0 and loop.plant.euler[0, 2] == 0.0


def test_closed_loop_refuses_to_step_after_termination():
    loop = ClosedLoop(SimulationConfig(observer=False, ftc=False))
    loop.plant.set_state(position=[0, 0, 0.01], euler=[0, 0, 0])
    loop.step(np.array([1.0, 0, 0, 0]))
    assert loop.terminated[0].startswith("crash")
    with pytest.raises(RuntimeError, match="call reset"):
        loop.step(np.array([1.0, 0, 0, 0]))


def test_constant_wind_pushes_the_vehicle_downwind_and_the_drag_balances(params):
    """With a steady wind w and attitude held level, the vehicle drifts until zeta_dot = w (drag -A(v - w) = 0)."""
    from quadsim.simulation.disturbances import ConstantWind, wind_force

    wind = ConstantWind(velocity=(2.0, -1.0, 0.0))
    rollout = simulate(SimulationConfig(duration=30.0, wind=wind, observer=False, ftc=False))
    assert rollout.terminated is None
    np.testing.assert_allclose(rollout.wind[-1], [2.0, -1.0, 0.0])
    np.testing.assert_allclose(rollout.velocity[-1, :2], [2.0, -1.0], atol=1e-3)
    np.testing.assert_allclose(wind_force([2.0, -1.0, 0.0], params), [0.6, -0.3, 0.0])


def test_dryden_turbulence_is_seeded_in_the_loop():
    from quadsim.simulation.disturbances import DrydenConfig, DrydenTurbulence

    def run(seed):
        wind = DrydenTurbulence(DrydenConfig(wind_speed_6m=5.0, altitude=10.0), dt=0.01)
        return simulate(SimulationConfig(duration=2.0, wind=wind, seed=seed, observer=False, ftc=False))

    a, b, c = run(1), run(1), run(2)
    np.testing.assert_array_equal(a.wind, b.wind)
    np.testing.assert_array_equal(a.position, b.position)
    assert not np.array_equal(a.wind, c.wind)
    assert np.std(a.wind[:, 0]) > 0.1


def test_yaw_past_pi_keeps_the_observer_and_ftc_sound():
    """Turning through psi = pi: the loop unwraps yaw, so the observer sees no 2 pi jump and estimates no fault."""

    def reference(t):  # 3.0 rad first (reached at the yaw-rate limit, ~0.44 rad/s), then 3.6 rad: past pi
        return np.array([1.0, 0.0, 0.0, 3.6 if t >= 8.0 else 3.0])

    faults = preset("paper-1", time_shift=-30.0)  # onset at 20 s, after the run: the observer must see none
    rollout = simulate(SimulationConfig(duration=13.0, faults=faults), reference)
    assert rollout.terminated is None
    assert np.max(rollout.y_true[:, 3]) > np.pi  # it really went past pi, continuously
    assert np.max(np.abs(np.diff(rollout.y_true[:, 3]))) < 0.1
    assert np.max(np.abs(rollout.f_hat)) < 0.05  # no spurious fault estimate across the wrap
    np.testing.assert_allclose(rollout.y_true[-1, 3], 3.6, atol=1e-2)


@pytest.mark.parametrize("physics_dt", [0.01, 0.001])
def test_a_fall_to_the_floor_terminates_cleanly_at_the_default_step(physics_dt):
    """Every rotor off at 0.2 s: a free fall from 1 m meets the floor at about 4.4 m/s. At the default 10-ms step
    the crash is detected within a period of the contact (the floor stops the hull, no NaN, no bounce through)."""
    off = FaultSchedule([FaultSpec(target=f"rotor{i}", kind="rotor_off", onset=0.2) for i in range(1, 5)])
    rollout = simulate(SimulationConfig(duration=3.0, physics_dt=physics_dt, faults=off, observer=False, ftc=False))
    assert rollout.terminated is not None and rollout.terminated.startswith("crash")
    assert 0.55 < rollout.t[-1] < 0.75  # 0.2 s + sqrt(2 * 0.95 m / g) = 0.64 s
    for name in ("position", "velocity", "quat", "thrusts"):
        assert np.all(np.isfinite(getattr(rollout, name)))
    assert rollout.position[-1, 2] > -0.05  # did not pass through the floor


def _varied_configs(n: int) -> list[SimulationConfig]:
    """n different vehicles: faults of every group and several kinds, noise, wind, perturbed parameters."""
    from quadsim.physics.params import QuadParams
    from quadsim.simulation.disturbances import DrydenConfig, DrydenTurbulence

    nominal = QuadParams.preset("paper")
    configs = []
    for i in range(n):
        kind = i % 4
        if kind == 0:
            extra = {"faults": preset("paper-1", time_shift=-49.0)}
        elif kind == 1:
            faults = FaultSchedule(
                [f for f in preset("paper-3", time_shift=-49.5).faults if f.target.group.value == "actuator"]
            )
            extra = {"faults": faults, "sensor_noise_std": (0.01, 0.002, 0.002, 0.004)}
        elif kind == 2:
            wind = DrydenTurbulence(DrydenConfig(wind_speed_6m=4.0, altitude=5.0), dt=0.01)
            loe = FaultSpec(target="rotor2", kind="loss_of_effectiveness", onset=0.5, effectiveness=0.7)
            extra = {"faults": FaultSchedule([loe]), "wind": wind, "observer": False, "ftc": False}
        else:
            faults = FaultSchedule([
                FaultSpec(target="phi", kind="noise", onset=0.3, sigma=0.002),
                FaultSpec(target="tau_psi", kind="stuck", onset=1.0, end=2.0),
                FaultSpec(target="T", kind="drift", onset=0.5, rate=0.2),
            ], seed=i)  # fmt: skip
            extra = {
                "faults": faults,
                "observer_channels": ("T", "tau_psi"),  # a sensor fault on an angle is not estimable here
                "plant_params": nominal.replace(m=nominal.m * (1.0 + 0.01 * (i % 7))),
            }
        configs.append(SimulationConfig(duration=3.0, seed=i, **extra))
    return configs


def test_vehicle_k_of_a_batch_of_64_flies_as_it_does_alone():
    """Same answers: 64 different vehicles in one batch (faults on actuators, sensors and rotors, sensor noise,
    Dryden wind, perturbed masses, per-vehicle set-points); vehicle k's rollout is bit-identical to flying its
    config alone."""
    configs = _varied_configs(64)
    refs = np.tile([1.0, 0.0, 0.0, 0.0], (64, 1))
    refs[:, 3] = np.linspace(-0.5, 0.5, 64)
    batch = simulate_batch(configs, refs)
    for k in (0, 1, 2, 3, 42):
        alone = simulate(configs[k], lambda _t, r=refs[k]: r)
        assert batch[k].terminated == alone.terminated and batch[k].channels == alone.channels
        for name in ("t", "position", "quat", "velocity", "body_rates", "y_meas", "u", "thrusts", "f_hat", "wind"):
            np.testing.assert_array_equal(getattr(batch[k], name), getattr(alone, name), err_msg=f"{k}: {name}")
    assert len({r.position[-1].tobytes() for r in batch}) == 64  # they really are 64 different flights


def test_one_vehicles_nan_never_touches_another():
    """A NaN set-point in vehicle 3's row: it stops with a non-finite state; the others fly as they do alone."""
    configs = _varied_configs(8)
    refs = np.tile([1.0, 0.0, 0.0, 0.2], (8, 1))
    refs[3, 1] = np.nan
    batch = simulate_batch(configs, refs)
    assert batch[3].terminated == "non-finite state"
    for k in (2, 4):
        alone = simulate(configs[k], lambda _t, r=refs[k]: r)
        np.testing.assert_array_equal(batch[k].position, alone.position)
        assert batch[k].terminated is None


def test_fly_away_ends_a_run_only_where_asked():
    """A steady 2 m/s wind carries the vehicle 50 m downwind in about 26 s: with fly_away=50 the run ends there as a
    fly-away (the env's rule); without a limit (the default of scenario runs) it flies the whole 30 s."""
    from quadsim.simulation.disturbances import ConstantWind

    def run(limit):
        wind = ConstantWind(velocity=(2.0, 0.0, 0.0))
        return simulate(SimulationConfig(duration=30.0, wind=wind, observer=False, ftc=False, fly_away=limit))

    limited, free = run(50.0), run(None)
    assert limited.terminated == "fly-away: more than 50 m from the start" and 24.0 < limited.t[-1] < 28.0
    assert free.terminated is None and free.position[-1, 0] > 50.0
    with pytest.raises(ValueError, match="fly_away"):
        SimulationConfig(fly_away=-1.0)
