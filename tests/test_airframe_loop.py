"""The closed loop flies any airframe: SimulationConfig(airframe=...), the allocation, reallocation after a rotor
loss, the motor lag, controllers and observer from the airframe; the paper's quad stays bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.agents.pid import (
    AXES,
    DEFAULT_BANDWIDTH,
    MIN_DAMPING_RATIO,
    AttitudeAltitudePID,
    airframe_authority,
    channel_poles,
    damping_ratio,
    default_limits,
    design_pid,
)
from quadsim.control.feedback_linearization import channel_damping, coupled_torques
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.physics.airframe import Airframe
from quadsim.physics.allocation import Allocator
from quadsim.physics.controllability import analyse
from quadsim.physics.linear_model import continuous_matrices, linear_model, mujoco_linearisation
from quadsim.physics.mixer import Mixer
from quadsim.physics.params import QuadParams
from quadsim.simulation import ClosedLoop, SimulationConfig, simulate, simulate_batch
from quadsim.simulation.loop import RECORDED

ARRAYS = [k for k in RECORDED if k not in ("f_hat",)] + ["f_hat", "f_true"]


def _same(a, b) -> None:
    """Every array of two rollouts byte for byte."""
    for key in ARRAYS:
        x, y = getattr(a, key), getattr(b, key)
        assert x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes(), key
    assert a.terminated == b.terminated and a.channels == b.channels


# ---------------------------------------------------------------------- the paper's quad, bit for bit
ROTOR_FAULTS = FaultSchedule([
    FaultSpec(target="rotor2", kind="rotor_off", onset=1.0),
    FaultSpec(target="rotor3", kind="loss_of_effectiveness", onset=0.5, effectiveness=0.7),
])  # fmt: skip


@pytest.mark.parametrize("faults", [None, preset("paper-1", time_shift=-48.5), ROTOR_FAULTS])
@pytest.mark.parametrize("spec", ["paper", Airframe.preset("paper"), {"preset": "paper"}])
def test_the_paper_airframe_flies_todays_quad_byte_for_byte(spec, faults):
    """airframe="paper" (a name, an Airframe, a dict) is params=QuadParams.preset("paper"): today's model, mixer,
    PID, observer and FTC, every array equal byte for byte."""
    reference = np.array([1.2, 0.0, 0.0, 0.3])
    today = simulate(SimulationConfig(duration=3.0, faults=faults), reference)
    ours = simulate(SimulationConfig(duration=3.0, faults=faults, airframe=spec), reference)
    _same(today, ours)
    assert ours.meta["airframe"] == "paper" and "airframe" not in today.meta


def test_the_luukkonen_airframe_is_its_quad_params():
    config = SimulationConfig(airframe="luukkonen", duration=2.0)
    assert config.params == QuadParams.preset("luukkonen") and config.quad_path
    _same(simulate(SimulationConfig(params=QuadParams.preset("luukkonen"), duration=2.0)), simulate(config))


def test_the_generic_path_flies_the_paper_quad_as_today():
    """The paper's quad with its rotors listed in another order is not the plus layout, so it flies the airframe
    path (its MJCF, the Allocator's inverse, limits from the effectiveness matrix, the rigid body's observer): the
    same vehicle, the same flight to round-off (1e-12 m, 1e-11 N), the rotors' columns permuted."""
    a = Airframe.preset("paper")
    order = [1, 2, 3, 0]
    rotated = a.replace(
        name="paper-rotated", rotor_positions=a.positions[order], rotor_spins=tuple(a.rotor_spins[i] for i in order)
    )
    assert rotated.plus_quad_mismatch() != ""
    reference = np.array([1.3, 0.0, 0.0, 0.4])
    faults = preset("paper-1", time_shift=-47.0)
    today = simulate(SimulationConfig(duration=6.0, faults=faults), reference)
    config = SimulationConfig(duration=6.0, faults=faults, airframe=rotated)
    assert not config.quad_path
    ours = simulate(config, reference)
    assert ours.terminated is None
    np.testing.assert_allclose(ours.position, today.position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.euler, today.euler, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.thrusts, today.thrusts[:, order], rtol=0, atol=1e-11)
    np.testing.assert_allclose(ours.f_hat, today.f_hat, rtol=0, atol=1e-10)
    assert not ours.saturation.any() and not today.saturation.any()


def test_the_allocators_inverse_is_eq_26_to_round_off():
    """For the plus quad the generic minimum-norm solution equals the mixer's eq (26) to 1e-15 of the thrust
    (the loop keeps eq 26 there, byte for byte: the tests above)."""
    params = QuadParams.preset("paper")
    mixer, alloc = Mixer(params), Allocator(Airframe.preset("paper"))
    rng = np.random.default_rng(3)
    u = mixer.wrench(rng.uniform(0.0, 3.0, (500, 4)))
    unconstrained, _ = alloc.thrusts(u)
    np.testing.assert_allclose(unconstrained, mixer.thrusts(u), rtol=0, atol=1e-15 * params.thrust_max)


def test_default_limits_from_the_allocation_are_the_plus_quads_for_paper():
    """Half the rotors' torque authority at hover (a linear programme on B and the rotor limits) over the moment of
    inertia: for the paper's quad today's L, b/k formula to 1e-12."""
    today = default_limits(QuadParams.preset("paper"))
    ours = default_limits(Airframe.preset("paper"))
    for axis, (lo, hi) in today.items():
        assert ours[axis] == pytest.approx((lo, hi), rel=1e-12)


@pytest.mark.parametrize("name", ["crazyflie2x", "firefly", "firefly_ppnnpn", "hummingbird"])
def test_the_torque_authority_is_attainable_and_no_more(name):
    """At the authority of each axis (the smaller of its two directions) the allocation meets [m g, +-tau e_j]
    exactly; 1 % beyond it, not in one of the directions."""
    a = Airframe.preset(name)
    alloc = Allocator(a, method="lsq")  # the bounded least squares: exact wherever the wrench is attainable
    for j, tau in enumerate(airframe_authority(a), start=1):
        beyond = []
        for sign in (1.0, -1.0):
            u = a.hover_wrench.copy()
            u[j] = sign * tau
            assert alloc.allocate(u).exact
            u[j] = sign * tau * 1.01
            beyond.append(bool(alloc.allocate(u).exact))
        assert not all(beyond)


# ---------------------------------------------------------------------- flying airframes
def test_crazyflie_hovers_and_steps_in_yaw_with_the_pid():
    """Crazyflie 2.x (X layout, 27 g): hover with every rotor at m g / 4 and nothing saturated; a 0.5 rad yaw step
    settles within 2 % by 1 s (measured 0.91 s, overshoot 0.088 rad) with no saturation and no height change."""
    a = Airframe.preset("crazyflie2x")
    hover = simulate(SimulationConfig(airframe="crazyflie2x", duration=2.0))
    assert hover.terminated is None and not hover.saturation.any()
    np.testing.assert_allclose(hover.thrusts, np.tile(a.hover_thrusts(), (200, 1)), rtol=1e-12)
    step = simulate(SimulationConfig(airframe="crazyflie2x", duration=3.0), np.array([1.0, 0.0, 0.0, 0.5]))
    psi, t = step.y_true[:, 3], step.t
    outside = np.abs(psi - 0.5) > 0.02 * 0.5
    assert t[outside].max() < 1.0
    assert psi.max() - 0.5 < 0.1
    assert not step.saturation.any()
    assert np.abs(step.y_true[:, 0] - 1.0).max() < 1e-9


def test_firefly_hovers_with_its_motor_lag():
    """Firefly (hexacopter, lagged motors by default): it holds 1 m with every rotor at m g / 6."""
    config = SimulationConfig(airframe="firefly", duration=3.0)
    assert config.plant.motor_lagged and config.n_rotors == 6
    r = simulate(config)
    assert r.terminated is None and not r.saturation.any()
    np.testing.assert_allclose(r.thrusts[-1], config.airframe.hover_thrusts(), rtol=1e-6)
    assert np.abs(r.y_true[:, 0] - 1.0).max() < 1e-6
    assert r.meta["motor_lag"] == [0.0125, 0.025] and r.meta["rotors"] == 6


LAGGED = ["firefly", "firefly_ppnnpn", "hummingbird", "hummingbird_rotorpy"]


def _flown_poles(gains: np.ndarray, damping: float, airframe: Airframe, dt: float) -> np.ndarray:
    """Poles of one channel's closed loop, built here as a state map (not through python-control): the ZOH channel
    with the lag, the integral, the filtered difference and the last measurement of quadsim.agents.pid.PID."""
    from scipy.signal import cont2discrete

    kp, ki, kd = gains
    tau = max(airframe.tau_up, airframe.tau_down)
    if tau > 0:
        a_c, b_c = np.array([[0, 1, 0], [0, -damping, 1], [0, 0, -1 / tau]]), np.array([[0], [0], [1 / tau]])
    else:
        a_c, b_c = np.array([[0, 1], [0, -damping]]), np.array([[0], [1]])
    nx = len(a_c)
    a_d, b_d, *_ = cont2discrete((a_c, b_c, np.eye(nx), np.zeros((nx, 1))), dt, method="zoh")
    alpha = dt / (0.02 + dt)
    n = nx + 3  # [x, integral, filtered rate, last y]
    y = np.eye(n)[0]
    rate = (1 - alpha) * np.eye(n)[nx + 1] + alpha / dt * (y - np.eye(n)[nx + 2])
    v = -kp * y + ki * np.eye(n)[nx] - kd * rate
    m = np.zeros((n, n))
    m[:nx] = np.hstack([a_d, np.zeros((nx, 3))]) + b_d @ v[None]
    m[nx], m[nx + 1], m[nx + 2] = np.eye(n)[nx] - dt * y, rate, y
    return np.linalg.eigvals(m)


@pytest.mark.parametrize("name", [*LAGGED, "crazyflie2x", "crazyflie2p", "paper"])
def test_every_airframes_pid_loop_is_damped_with_its_lag_and_filter(name):
    """The PID of an airframe, as flown (motor lag at max(tau_up, tau_down), derivative filter, ZOH): every pole in
    the unit circle, damped by zeta >= MIN_DAMPING_RATIO; channel_poles agrees with a state map built here."""
    airframe, dt = Airframe.preset(name), 0.01
    pid = AttitudeAltitudePID(airframe, dt)
    damping = channel_damping(airframe.rigid_body())
    for j, axis in enumerate(AXES):
        gains = np.array([pid.pid.gains.kp[j], pid.pid.gains.ki[j], pid.pid.gains.kd[j]])
        tau = max(airframe.tau_up, airframe.tau_down)
        poles = channel_poles(*gains, damping=damping[j], dt=dt, motor_tau=tau)
        flown = _flown_poles(gains, damping[j], airframe, dt)
        np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(flown[np.abs(flown) > 1e-9]), atol=1e-7)
        assert np.abs(poles).max() < 1 and damping_ratio(poles, dt) >= MIN_DAMPING_RATIO - 1e-12, (axis, poles)


def test_the_default_bandwidths_are_unstable_with_a_25_ms_motor_lag():
    """Why the airframes' bandwidths are lowered: at 12 rad/s the Firefly's roll loop with its 25-ms lag has a
    pole outside the unit circle (flown, a limit cycle of about 0.04 rad bounded only by the output limits)."""
    airframe = Airframe.preset("firefly")
    damping = channel_damping(airframe.rigid_body())[1]
    poles = channel_poles(*design_pid(damping, DEFAULT_BANDWIDTH["phi"], 0.01), damping=damping, dt=0.01,
                          motor_tau=airframe.tau_down)  # fmt: skip
    assert np.abs(poles).max() > 1 and damping_ratio(poles, 0.01) < 0


@pytest.mark.parametrize("name", [*LAGGED, "crazyflie2x"])
def test_a_roll_disturbance_dies_out_with_the_motor_lag(name):
    """A 0.05 rad roll set-point for 1 s, then level: the error decays to below 1e-4 rad by 6 s (it grew into a
    0.04-0.06 rad limit cycle at the default bandwidths on the lagged airframes)."""
    config = SimulationConfig(airframe=name, duration=6.0)
    r = simulate(config, lambda t: np.array([1.0, 0.05 if t < 1.0 else 0.0, 0.0, 0.0]))
    assert r.terminated is None
    late = r.t > 5.0
    assert np.abs(r.y_true[late, 1:3]).max() < 1e-4


def test_motor_lag_off_flies_ideal_motors():
    """motor_lag=False: the same airframe without its lag; the flights differ (the lag is on by default)."""
    reference = np.array([1.5, 0.0, 0.0, 0.3])
    lagged = simulate(SimulationConfig(airframe="hummingbird", duration=2.0), reference)
    ideal = simulate(SimulationConfig(airframe="hummingbird", duration=2.0, motor_lag=False), reference)
    assert ideal.meta["motor_lag"] is None and lagged.meta["motor_lag"] == [0.0125, 0.025]
    assert np.abs(lagged.position - ideal.position).max() > 1e-3
    assert abs(lagged.y_true[-1, 0] - 1.5) < 0.05 and abs(ideal.y_true[-1, 0] - 1.5) < 0.05


ROTOR_OFF = FaultSchedule([FaultSpec(target="rotor1", kind="rotor_off", onset=1.0)])


def test_a_hexacopter_survives_a_rotor_off_with_reallocation_and_is_lost_without():
    """Firefly, rotor 1 off at 1 s. With reallocate="oracle" the allocation drops rotor 1 from B: 10 s of hover
    within 5 mm and 1e-3 rad. Without, the five remaining rotors are driven as if the sixth still pushed: it flips
    within 2 s (measured 1.85 s after the onset)."""
    configs = [
        SimulationConfig(airframe="firefly", duration=10.0, faults=ROTOR_OFF, reallocate=r) for r in ("oracle", None)
    ]
    kept, lost = simulate_batch(configs)
    assert kept.terminated is None and len(kept.t) == 1000
    after = kept.t >= 1.0
    assert np.abs(kept.y_true[after, 0] - 1.0).max() < 5e-3
    assert np.abs(kept.y_true[after, 1:4]).max() < 1e-3
    assert lost.terminated is not None and lost.terminated.startswith("flip") and lost.t[-1] < 3.0


def test_the_loop_against_the_acai_table_after_a_rotor_loss():
    """Du et al.'s index after one loss, and what the loop shows with reallocate="oracle" over 10 s:

    * firefly (P N P N P N), rotor 1: ACAI = 0 with yaw (hover on the boundary of the attainable set). The loop
      holds hover and heading exactly, but the minimum-norm thrusts leave the limits in most periods (no margin:
      the opposite rotor idles near zero thrust).
    * firefly_ppnnpn, rotor 1: ACAI > 0: hover and heading held, saturation in a minority of periods.
    * firefly_ppnnpn, rotor 5: ACAI < 0 with yaw, > 0 without: it keeps hovering (height within 2 cm, tilt within
      0.06 rad) while yaw is lost: the least-squares allocation gives up yaw torque and the vehicle spins up (yaw
      rate above 5 rad/s). (The greedy RPI alone loses thrust and tilt with yaw there and flips: loop.py.)
    """
    cases = [("firefly", 1), ("firefly_ppnnpn", 1), ("firefly_ppnnpn", 5)]
    acai = [analyse(name, failed=[rotor - 1]).acai for name, rotor in cases]
    assert acai[0] == 0.0 and acai[1] > 0 and acai[2] < 0 and analyse("firefly_ppnnpn", failed=[4], yaw=False).acai > 0
    configs = [
        SimulationConfig(airframe=name, duration=10.0, reallocate="oracle",
                         faults=FaultSchedule([FaultSpec(target=f"rotor{rotor}", kind="rotor_off", onset=1.0)]))
        for name, rotor in cases
    ]  # fmt: skip
    boundary, margin, no_yaw = simulate_batch(configs)
    share = [np.mean(np.any(r.saturation[r.t >= 1.0] != 0, axis=1)) for r in (boundary, margin, no_yaw)]
    assert all(r.terminated is None and len(r.t) == 1000 for r in (boundary, margin, no_yaw))
    for r in (boundary, margin):
        assert np.abs(r.y_true[r.t >= 1.0, 3]).max() < 0.01
        assert np.abs(r.y_true[r.t >= 1.0, 0] - 1.0).max() < 0.02
    assert share[0] > 0.8 and share[1] < 0.3
    assert np.abs(no_yaw.y_true[no_yaw.t >= 1.0, 0] - 1.0).max() < 0.02
    assert np.abs(no_yaw.euler[no_yaw.t >= 1.0, :2]).max() < 0.06
    assert abs(no_yaw.body_rates[-1, 2]) > 5.0


def test_a_quad_reallocated_after_a_loss_gives_up_yaw():
    """The paper's quad cannot hold four axes on three rotors (rank 3): reallocated, it keeps height and level while
    it spins (measured 0.88 rad/s after 5 s); without, it flips."""
    kept, lost = simulate_batch(
        [SimulationConfig(duration=6.0, faults=ROTOR_OFF, reallocate=r) for r in ("oracle", None)]
    )
    # until the loss, eq (26) byte for byte
    assert kept.thrusts[kept.t < 1.0].tobytes() == lost.thrusts[lost.t < 1.0].tobytes()
    assert kept.terminated is None and lost.terminated.startswith("flip")
    assert abs(kept.y_true[-1, 0] - 1.0) < 0.01 and np.abs(kept.euler[-100:, :2]).max() < 0.01
    assert abs(kept.body_rates[-1, 2]) > 0.3


def test_mixed_airframes_in_one_batch_equal_each_flown_alone():
    """Configs of several airframes (several model layouts) in one simulate_batch: one batch per layout, each rollout
    byte for byte the one of its config flown alone, in order."""
    reference = np.array([1.1, 0.0, 0.0, 0.2])
    configs = [
        SimulationConfig(duration=1.5),
        SimulationConfig(duration=1.5, airframe="firefly", faults=ROTOR_OFF, reallocate="oracle"),
        SimulationConfig(duration=1.0, airframe="crazyflie2x", seed=4, sensor_noise_std=(0.01, 0.001, 0.001, 0.001)),
        SimulationConfig(duration=1.5, faults=preset("paper-1", time_shift=-49.0)),
        SimulationConfig(duration=1.5, airframe="firefly_ppnnpn"),
        SimulationConfig(duration=1.5, airframe="hummingbird"),
    ]
    together = simulate_batch(configs, reference)
    for config, rollout in zip(configs, together, strict=True):
        _same(rollout, simulate(config, reference))
    with pytest.raises(ValueError, match=r"several model layouts .* one controller for all of them cannot serve"):
        simulate_batch(configs, reference, controller=object())
    with pytest.raises(ValueError, match=r"ClosedLoop: configs\[1\] \(firefly\) and configs\[0\] \(QuadParams\) fly "
                       r"MuJoCo models of different layouts"):  # fmt: skip
        ClosedLoop(configs[:2], nthread=1)


def test_one_loop_flies_several_airframes_of_one_layout():
    """firefly and firefly_ppnnpn (six rotors, flywheel, lag) share one batch and one ClosedLoop."""
    loop = ClosedLoop([SimulationConfig(airframe="firefly"), SimulationConfig(airframe="firefly_ppnnpn")], nthread=1)
    assert loop.n_rotors == 6 and not loop.quad_path
    record = loop.step(np.array([1.0, 0.0, 0.0, 0.0]))
    assert record["thrusts"].shape == (2, 6) and record["saturation"].shape == (2, 6)


# ---------------------------------------------------------------------- products of inertia and the observer
TILTED = Airframe.preset("crazyflie2x").replace(
    name="cf-tilted", inertia=[[1.4e-5, 2e-6, 1e-6], [2e-6, 1.5e-5, -1e-6], [1e-6, -1e-6, 2.17e-5]],
    rotational_drag=1e-6,
)  # fmt: skip


def test_coupled_torques_are_euler_equations():
    J = np.array(TILTED.inertia)
    v, w = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -0.2])
    np.testing.assert_allclose(coupled_torques(v, J, w), J @ v + np.cross(w, J @ w), rtol=1e-15)
    np.testing.assert_allclose(coupled_torques(np.tile(v, (3, 1)), np.tile(J, (3, 1, 1)), np.zeros((3, 3))),
                               np.tile(J @ v, (3, 1)), rtol=1e-15)  # fmt: skip


def test_an_airframe_with_products_of_inertia_steps_in_yaw_without_tilting():
    """tau = J v + omega x J omega: a 0.5 rad yaw step on a tensor with products of inertia tilts the vehicle by
    3.3e-4 rad at most (measured; eq 27's diagonal torques tilt it by 1.3e-2 rad); the design's rigid body keeps
    the products."""
    body = TILTED.rigid_body()
    assert body.has_products and body.Ixy == 2e-6
    r = simulate(SimulationConfig(airframe=TILTED, duration=3.0), np.array([1.0, 0.0, 0.0, 0.5]))
    assert r.terminated is None and abs(r.y_true[-1, 3] - 0.5) < 1e-3
    assert np.abs(r.euler[:, :2]).max() < 1e-3


@pytest.mark.parametrize("airframe", ["crazyflie2x", "firefly", "firefly_ppnnpn", "hummingbird", TILTED])
def test_the_observers_linear_model_needs_only_mass_inertia_and_drag(airframe):
    """The linear model of u = [T - m g, tau] from the rigid body alone (m, J, drag) is MuJoCo's linearisation of the
    airframe's MJCF at hover (its rotors mapped through B^+): B = [1/m; J^-1] to 1e-9, A to 1e-7."""
    a = Airframe.preset(airframe) if isinstance(airframe, str) else airframe
    A, B, _ = mujoco_linearisation(a)
    A0, B0, _ = continuous_matrices(a.rigid_body())
    np.testing.assert_allclose(B, B0, rtol=0, atol=1e-9 * np.abs(B0).max())
    np.testing.assert_allclose(A, A0, rtol=0, atol=1e-7)
    discrete = linear_model(a.rigid_body(), dt=0.01)
    assert discrete.u_trim[0] == pytest.approx(a.hover_thrust)


# ---------------------------------------------------------------------- configuration
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"airframe": "octo"}, r"SimulationConfig\.airframe: airframe must be a preset"),
        ({"airframe": {"preset": "firefly", "mass": -1}}, r"SimulationConfig\.airframe: Airframe\.mass must be > 0"),
        ({"airframe": 3}, r"SimulationConfig\.airframe: must be an Airframe, a preset name"),
        ({"airframe": "firefly", "params": QuadParams.preset("luukkonen")}, r"SimulationConfig\.params: not with"),
        ({"airframe": "firefly", "plant_params": QuadParams.preset("paper")}, r"SimulationConfig\.plant_params"),
        ({"airframe": "crazyflie2x", "motor_lag": True}, r"SimulationConfig\.motor_lag: airframe 'crazyflie2x' has no"),
        ({"motor_lag": False}, r"SimulationConfig\.motor_lag applies to an airframe"),
        ({"airframe": "firefly", "motor_lag": "yes"}, r"SimulationConfig\.motor_lag must be True, False or None"),
        ({"reallocate": "isolated"}, r"SimulationConfig\.reallocate='isolated' takes the rotor the observer's "
                                     r"estimate isolates: it needs observer=True estimating the four actuator"),
        ({"reallocate": "isolated", "observer": False, "observer_channels": ("T", "tau_phi", "tau_theta", "tau_psi")},
         r"reallocate='isolated' .* miss \['T', 'tau_phi', 'tau_theta', 'tau_psi'\]"),
        ({"reallocate": "always"}, r"SimulationConfig\.reallocate must be one of"),
    ],
)  # fmt: skip
def test_bad_airframe_settings_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SimulationConfig(**kwargs)


def test_an_airframe_from_a_toml_file(tmp_path):
    path = tmp_path / "heavy.toml"
    path.write_text('preset = "firefly"\nname = "heavy-firefly"\nmass = 1.8\n')
    config = SimulationConfig(airframe=path)
    assert config.airframe.name == "heavy-firefly" and config.body.m == 1.8
    assert SimulationConfig(airframe=str(path)).airframe == config.airframe
