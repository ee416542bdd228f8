"""The z PID's rate term from the altitude filter's climb rate (``SimulationConfig.altitude_rate``, the optional
``rates`` of the Controller protocol): the design's poles, a quieter thrust, and nothing changed where it is off."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from quadsim.agents.altitude_filter import AltitudeFilter, altitude_filter_gain
from quadsim.agents.pid import DEFAULT_BANDWIDTH, PID, AttitudeAltitudePID, PIDGains, design_pid
from quadsim.control.feedback_linearization import channel_damping
from quadsim.control.protocols import accepts_rates
from quadsim.faults import preset
from quadsim.physics.params import QuadParams
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD
from quadsim.simulation.loop import constant_reference

DT = 0.01
SIGMA_Z = DEFAULT_SENSOR_NOISE_STD[0]


class PlainPID:
    """The PID as a Controller without the optional ``rates`` keyword (a user controller of the old protocol)."""

    def __init__(self, params: QuadParams, dt: float) -> None:
        self.pid = AttitudeAltitudePID(params, dt)

    def reset(self, ids=None) -> None:
        self.pid.reset(ids)

    def virtual_acceleration(self, reference, y):
        return self.pid.virtual_acceleration(reference, y)


def test_rate_replaces_the_differentiated_measurement_where_finite() -> None:
    gains = PIDGains(kp=np.array([2.0, 3.0]), ki=0.0, kd=np.array([5.0, 7.0]), output_min=-1e3, output_max=1e3)
    given, plain = PID(gains, DT), PID(gains, DT)
    for y in (0.1, 0.3, 0.2):
        measurement = np.array([y, y])
        out = given.update(0.0, measurement, rate=np.array([0.4, np.nan]))
        ref = plain.update(0.0, measurement)
    assert out[0] == pytest.approx(-2.0 * 0.2 - 5.0 * 0.4, abs=1e-12)  # Kp e - Kd rate, the given rate
    assert out[1] == ref[1]  # NaN: the differentiated measurement, as without a rate


def test_noise_free_filter_gives_the_true_climb_rate() -> None:
    """Fed the exact height and period-mean acceleration of a flight (piecewise-constant acceleration), the
    predictor's innovation stays zero and its climb rate is the true one, not a differentiated height."""
    f = AltitudeFilter(DT, np.array([SIGMA_Z]))
    z, w = 1.0, 0.0
    worst = 0.0
    for k in range(400):
        f.estimate(np.array([z]))
        worst = max(worst, abs(f.climb_rate()[0] - w))
        a = 2.0 * np.sin(0.05 * k)
        f.update(np.array([a]))
        z, w = z + DT * w + 0.5 * DT * DT * a, w + DT * a
    assert worst < 1e-12
    assert np.isnan(AltitudeFilter(DT, np.array([0.0])).climb_rate()[0])  # no filter: no rate


def _z_loop(rate: str) -> np.ndarray:
    """Closed-loop matrix of the z channel s_ddot = -a s_dot + v (ZOH) under the PID of design_pid, the PID seeing
    the altitude filter's z_hat and taking its rate term from the filter's w_hat ("what") or from the filtered
    difference of z_hat ("diff"); the filter driven by the period-mean acceleration. State: z, w, xi, filter (3),
    and for "diff" the derivative filter's last input and output."""
    params = QuadParams.preset("paper")
    a = float(channel_damping(params)[0])
    kp, ki, kd = design_pid(a, DEFAULT_BANDWIDTH["z"], DT)
    alpha = DT / (PIDGains(kp=1, ki=1, kd=1, output_min=-1, output_max=1).derivative_tau + DT)
    ad, bd, *_ = cont2discrete((np.array([[0, 1.0], [0, -a]]), np.array([[0], [1.0]]), np.eye(2), np.zeros((2, 1))),
                               DT, method="zoh")  # fmt: skip
    A, B, L = altitude_filter_gain(DT, SIGMA_Z)
    n = 8
    e = np.eye(n)
    d = e[4] if rate == "what" else (1 - alpha) * e[7] + alpha * (e[3] - e[6]) / DT
    kv = -kp * e[3] + ki * e[2] - kd * d  # v = kv x (set-point 0)
    m = np.zeros((n, n))
    m[0:2] = ad @ e[0:2] + np.outer(bd[:, 0], kv)
    m[2] = e[2] - DT * e[3]
    accel = (m[1] - e[1]) / DT  # the period's mean acceleration, the filter's input
    m[3:6] = A @ e[3:6] + np.outer(B, accel) + np.outer(L, e[0] - e[3])
    m[6], m[7] = e[3], d
    keep = list(range(6)) if rate == "what" else list(range(n))
    return m[np.ix_(keep, keep)]


def test_rate_from_the_filter_realises_the_designed_poles() -> None:
    """With w_hat the z loop's poles are design_pid's (exp(-3 (1, 1.25, 1.5) dt)) and the filter's error poles (the
    separation principle; the filter's constant-acceleration kinematics miss the drag within a period, so the poles
    move by at most a dt of the damping rate). The differentiated z_hat does not realise the design."""
    params = QuadParams.preset("paper")
    a = float(channel_damping(params)[0])
    design = np.exp(-DEFAULT_BANDWIDTH["z"] * np.array([1.0, 1.25, 1.5]) * DT)
    A, _, L = altitude_filter_gain(DT, SIGMA_Z)
    expected = np.sort_complex(np.concatenate([design, np.linalg.eigvals(A - np.outer(L, [1.0, 0.0, 0.0]))]))
    poles = np.sort_complex(control.ss(_z_loop("what"), np.zeros((6, 1)), np.eye(6), np.zeros((6, 1)), DT).poles())
    tolerance = a * DT * (1 - design.min())  # drag over a period, relative to the pole's distance from 1
    assert np.max(np.abs(poles - expected)) < tolerance
    old = np.linalg.eigvals(_z_loop("diff"))
    assert np.min(np.abs(old[:, None] - design[None, :]), axis=0).max() > 10 * tolerance
    assert np.max(np.abs(old)) < 1 and np.max(np.abs(poles)) < 1


def test_controllers_taking_rates_are_detected() -> None:
    from quadsim.agents.ddpg import PolicyController

    params = QuadParams.preset("paper")
    assert accepts_rates(AttitudeAltitudePID(params, DT))
    assert not accepts_rates(PlainPID(params, DT)) and not accepts_rates(object())

    class Zero:
        def predict(self, obs, deterministic=True):
            return np.zeros((len(obs), 1)), None

    policy = PolicyController(Zero(), axis="psi", params=params, control_dt=DT)
    pid = AttitudeAltitudePID(params, DT)
    assert accepts_rates(policy)
    y, rates = np.array([[1.01, 0.0, 0.0, 0.5]]), np.array([[0.2, np.nan, np.nan, np.nan]])
    reference = np.array([1.0, 0.0, 0.0, 0.5])
    v_policy = policy.virtual_acceleration(reference, y, rates=rates)
    v_pid = pid.virtual_acceleration(reference, y, rates=rates)
    assert v_policy[0, :3] == pytest.approx(v_pid[0, :3], abs=0)  # its inner PID got the rates


def test_altitude_rate_quiets_the_thrust_and_changes_nothing_when_off() -> None:
    """Hover with the default noise (10 s, seed 0): the thrust command's std falls about as the linear z loop of
    the tests above predicts (0.209 N -> 0.050 N for 3 cm on z and 0.1 m/s^2 on the accelerometer; up to twice that
    ratio is allowed), no rotor saturates; a controller without ``rates`` flies as the PID does with it off (the
    default), and a noise-free flight is bit-identical with it on (no filter, no rate: the step responses do not
    move)."""
    base = SimulationConfig(duration=10.0, sensor_noise_std=DEFAULT_SENSOR_NOISE_STD, observer=False, ftc=False)
    reference = constant_reference(psi=0.5)
    off = simulate(base, reference)
    on = simulate(dataclasses.replace(base, altitude_rate=True), reference)
    plain = simulate(dataclasses.replace(base, altitude_rate=True), reference, controller=PlainPID(base.params, DT))
    late = off.t >= 3.0
    std_off, std_on = off.u_cmd[late, 0].std(), on.u_cmd[late, 0].std()
    assert std_on < 2 * (0.050 / 0.209) * std_off
    assert not np.any(on.saturation[late])
    np.testing.assert_array_equal(plain.u_cmd, off.u_cmd)  # no `rates` keyword: called as before
    quiet = dataclasses.replace(base, sensor_noise_std=(0.0, 0.0, 0.0, 0.0), duration=3.0)
    step = lambda t: np.array([1.0 + 0.5 * (t >= 0.5), 0.0, 0.0, 0.0])  # noqa: E731
    np.testing.assert_array_equal(
        simulate(dataclasses.replace(quiet, altitude_rate=True), step).u_cmd, simulate(quiet, step).u_cmd
    )


def test_altitude_rate_lowers_paper_1_thrust_fault_error() -> None:
    """Paper-1 (onsets 45 s early, 15 s, seed 0, Kalman observer, PID on every axis): the multiplicative thrust
    fault follows the thrust command's noise; quieter, the estimate's error falls (measured 0.100 N -> 0.058 N,
    17 % -> 10 % of the fault; the rest is the observer's own noise, docs/explanation/control.md, "Altitude noise")."""
    config = SimulationConfig(
        duration=15.0, faults=preset("paper-1", time_shift=-45.0), sensor_noise_std=DEFAULT_SENSOR_NOISE_STD,
        observer_method="kalman",
    )  # fmt: skip
    errors = []
    for on in (False, True):
        ro = simulate(dataclasses.replace(config, altitude_rate=on), constant_reference(psi=0.5))
        late = ro.t >= 7.0
        errors.append(np.mean(np.abs(ro.f_hat[late, 0] - ro.f_true[late, 0])))
        assert not ro.terminated
    assert errors[1] < 0.75 * errors[0]
