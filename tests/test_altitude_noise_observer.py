"""The PI observer under altitude noise: fed the altitude filter's estimate, designed for its error, a fast fault
walk on the thrust only. Properties of the design (stable, rank/observability checks pass, the thrust channel the
fast one, convergence to the injected faults) and, on the MuJoCo plant, paper-3's thrust bias within 5 % with an
80 % loss of effectiveness still flown through.

The two-rate design (:func:`~quadsim.agents.pi_observer.noise_weighted_design`): two stable predictors that differ
on the thrust's walk, the spread of their difference as predicted, no jump in stationary noise, a large step caught
as fast as the fast one, a small one left to the slow one, the fast one serving a large loss of effectiveness, and
convergence to the injected faults in the linear loop, an 80 % loss included."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from quadsim.agents.altitude_filter import (
    ACCEL_NOISE_STD,
    AltitudeFilter,
    altitude_estimate_kick,
    altitude_estimate_std,
    altitude_filter_gain,
)
from quadsim.agents.ftc import nominal_controller, run_linear_loop
from quadsim.agents.pi_observer import (
    DEFAULT_FAULT_RATE,
    EFFECTIVENESS_FLOOR,
    FAULT_RATE,
    NOISE_FLOOR,
    SLOW_FAULT_RATE,
    PIObserver,
    design_pi_observer,
    difference_std,
    kalman_weights,
    noise_weighted_design,
)
from quadsim.agents.pid import DEFAULT_BANDWIDTH, design_pid
from quadsim.control.augmented import augment, check_fault_estimability
from quadsim.control.feedback_linearization import channel_damping
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.physics.linear_model import FULL_STATE_NAMES, STATE_NAMES, linear_model
from quadsim.physics.params import QuadParams
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD
from quadsim.simulation.loop import constant_reference

DT = 0.01
PLANT = linear_model()
ACT = ("T", "tau_phi", "tau_theta", "tau_psi")
#: What the observer is fed: the altitude filter's estimate of z (its error std), the measured attitude.
FED_NOISE = (altitude_estimate_std(DT, DEFAULT_SENSOR_NOISE_STD[0]), *DEFAULT_SENSOR_NOISE_STD[1:])


def kalman_design(channels=ACT):
    system = augment(PLANT, actuator_channels=channels)
    Q, R = kalman_weights(system, FED_NOISE)
    return design_pi_observer(system, method="lqr", Q=Q, R=R)


def test_altitude_estimate_std_is_the_filters_error() -> None:
    """The Lyapunov value against the filter itself: a random vertical acceleration, 3 cm altitude noise."""
    sigma = altitude_estimate_std(DT, 0.03)
    assert 0.003 < sigma < 0.03  # the accelerometer makes the estimate several times better than the sensor
    rng = np.random.default_rng(0)
    f = AltitudeFilter(DT, np.array([0.03]))
    z, w, errors = 1.0, 0.0, []
    for k in range(30000):
        a = 0.5 * np.sin(0.3 * k * DT)  # the true vertical acceleration (m/s^2)
        z_hat = f.estimate(np.array([z + 0.03 * rng.standard_normal()]))[0]
        errors.append(z_hat - z)
        f.update(np.array([a + ACCEL_NOISE_STD * rng.standard_normal()]))
        z, w = z + DT * w + DT * DT / 2 * a, w + DT * a
    assert np.std(errors[2000:]) == pytest.approx(sigma, rel=0.1)


def test_kalman_weights_per_channel_fault_walk() -> None:
    system = augment(PLANT, actuator_channels=ACT)
    Q, R = kalman_weights(system, FED_NOISE)
    walk = np.sqrt(np.diag(Q)[system.n :])
    assert walk[0] == FAULT_RATE["T"] and np.all(walk[1:] == DEFAULT_FAULT_RATE)
    assert FAULT_RATE["T"] > 10 * DEFAULT_FAULT_RATE
    np.testing.assert_allclose(np.sqrt(np.diag(R)), FED_NOISE)
    Q1, _ = kalman_weights(system, FED_NOISE, fault_rate=0.05)  # one number: every channel
    np.testing.assert_allclose(np.sqrt(np.diag(Q1)[system.n :]), 0.05)
    Q2, _ = kalman_weights(system, FED_NOISE, fault_rate={"tau_psi": 0.2})  # the others at the default
    np.testing.assert_allclose(np.sqrt(np.diag(Q2)[system.n :]), [DEFAULT_FAULT_RATE] * 3 + [0.2])
    with pytest.raises(ValueError, match="unknown fault channels"):
        kalman_weights(system, FED_NOISE, fault_rate={"thrust": 0.3})
    with pytest.raises(ValueError, match="finite number > 0"):
        kalman_weights(system, FED_NOISE, fault_rate={"T": 0.0})


def test_design_is_stable_estimable_and_fast_on_the_thrust_only() -> None:
    design = kalman_design()
    check_fault_estimability(PLANT, actuator_channels=ACT)  # the conditions of §III-IV (raises otherwise)
    sys = design.system
    rank = np.linalg.matrix_rank(np.block([[sys.A_o - np.eye(sys.n), sys.E_o], [sys.C_o, np.zeros((4, sys.r))]]))
    assert rank == sys.n + sys.r
    assert np.linalg.matrix_rank(control.obsv(sys.A_bar, sys.C_bar)) == sys.n + sys.r
    assert design.spectral_radius < 1.0
    # an initial fault-estimate error of 1 on each channel in turn decays through A_bar - L_bar C_bar: the fast walk
    # on the thrust makes its estimate three times faster than with the slow walk everywhere, within a quarter of a
    # second, and leaves the torque channels (fast already through the attitude) as they were
    Q, R = kalman_weights(design.system, FED_NOISE, fault_rate=DEFAULT_FAULT_RATE)
    uniform = design_pi_observer(design.system, method="lqr", Q=Q, R=R)
    assert uniform.spectral_radius < 1.0

    def time_to_5_percent(d, j: int) -> float:
        phi, n = d.error_matrix, d.system.n
        e = np.zeros(phi.shape[0])
        e[n + j] = 1.0
        last = 0
        for k in range(1, 3000):
            e = phi @ e
            if abs(e[n + j]) > 0.05:
                last = k
        return (last + 1) * DT

    fast = [time_to_5_percent(design, j) for j in range(4)]
    slow = [time_to_5_percent(uniform, j) for j in range(4)]
    assert fast[0] <= 0.3 and slow[0] > 2.5 * fast[0], (fast, slow)
    np.testing.assert_allclose(fast[1:], slow[1:], atol=0.02)


def test_design_converges_to_the_injected_faults_on_the_linear_plant() -> None:
    """Noise-free linear loop with FTC, paper-1's faults (onsets 10 s): every estimate within 2 % of its fault."""
    err, fault = _settled_errors(kalman_design(), preset("paper-1", time_shift=-40.0))
    assert np.all(err <= 0.02 * np.abs(fault)), (err, fault)


def _settled_errors(design, schedule) -> tuple[np.ndarray, np.ndarray]:
    """(max |f_hat - f| over the last 5 s, the final f) of the noise-free linear loop with FTC under ``schedule``
    (onsets 10 s, 25 s)."""
    K, L = nominal_controller(PLANT)
    res = run_linear_loop(
        PLANT, design=design, controller_gain=K, state_observer_gain=L, schedule=schedule,
        reference=lambda t: np.array([1.2, 0.0, 0.0, 0.1]), t_end=25.0,
    )  # fmt: skip
    late = res.t >= 20.0
    return np.max(np.abs(res.f_hat[late] - res.f[late]), axis=0), res.f[-1]


def _run(config: SimulationConfig):
    return simulate(config, constant_reference(psi=0.5))


def test_thrust_bias_within_5_percent_and_an_80_percent_loss_flown_with_altitude_noise() -> None:
    """The MuJoCo plant, the default noise on every output (3 cm on z): paper-3's 5 N thrust bias (onset 5 s)
    estimated within 5 %, and an 80 % loss of effectiveness on all four actuator channels flown through."""
    bias = SimulationConfig(
        duration=20.0, faults=preset("paper-3", time_shift=-45.0), sensor_noise_std=DEFAULT_SENSOR_NOISE_STD,
        observer_channels=("T", "tau_phi"), observer_method="kalman",
    )  # fmt: skip
    ro = _run(bias)
    late = ro.t >= 10.0
    assert np.mean(np.abs(ro.f_hat[late, 0] - ro.f_true[late, 0])) < 0.05 * 5.0
    assert np.count_nonzero(np.any(ro.saturation != 0, axis=1)) < 0.01 * len(ro.t)
    loss = FaultSchedule([FaultSpec(target=c, onset=2.0, alpha=0.2) for c in ACT], name="loss-0.2")
    ro = _run(dataclasses.replace(bias, duration=6.0, faults=loss, observer_channels=None))
    assert ro.terminated is None and ro.y_true[:, 0].min() > 0.2
    # without the altitude estimate (controllers and observer on the raw z, the design for 3 cm) it is lost
    raw = _run(dataclasses.replace(bias, duration=6.0, faults=loss, observer_channels=None, altitude_filter=False))
    assert raw.terminated is not None and raw.terminated.startswith("crash")


# ---------------------------------------------------------------------- the two-rate design
SYSTEM = augment(PLANT, actuator_channels=ACT)
TWO_RATE = noise_weighted_design(SYSTEM, FED_NOISE, altitude_std=DEFAULT_SENSOR_NOISE_STD[0])


def one_rate(design):
    """The slow observer of a two-rate design on its own."""
    return dataclasses.replace(design, fast=None, jump_threshold=None, effectiveness_floor=None)


def test_kalman_weights_model_the_altitude_estimate_by_its_kick() -> None:
    kick = altitude_estimate_kick(DT, 0.03)
    Q, R = kalman_weights(SYSTEM, FED_NOISE, altitude_kick=kick)
    zw = [STATE_NAMES.index("z"), STATE_NAMES.index("w")]
    np.testing.assert_array_equal(Q[np.ix_(zw, zw)], kick)
    assert R[0, 0] == NOISE_FLOOR**2  # no white noise of its own
    np.testing.assert_allclose(np.sqrt(np.diag(R)[1:]), FED_NOISE[1:])
    full_plant = linear_model(model="full", outputs=("z", "phi", "theta", "psi", "x", "y"))
    full = augment(full_plant, actuator_channels=ACT)
    Qf, Rf = kalman_weights(full, (0.03, 0.003, 0.003, 0.008, 0.02, 0.02), altitude_kick=kick)
    zw = [FULL_STATE_NAMES.index("z"), FULL_STATE_NAMES.index("w")]
    np.testing.assert_array_equal(Qf[np.ix_(zw, zw)], kick)
    assert Rf[0, 0] == NOISE_FLOOR**2 and Rf[4, 4] == 0.02**2
    with pytest.raises(ValueError, match="covariance of the kick"):
        kalman_weights(SYSTEM, FED_NOISE, altitude_kick=-kick)
    baro = augment(
        linear_model(model="full", outputs=("z_baro", "phi", "theta", "psi", "x", "y")), actuator_channels=ACT
    )
    with pytest.raises(ValueError, match="does not measure z"):
        kalman_weights(baro, (0.03, 0.003, 0.003, 0.008, 0.02, 0.02), altitude_kick=kick)


def test_two_rate_design_is_two_stable_predictors_that_differ_on_the_thrust() -> None:
    slow, fast = TWO_RATE, TWO_RATE.fast
    assert slow.spectral_radius < 1.0 and fast.spectral_radius < 1.0
    assert fast.L_I[0, 0] > 5 * slow.L_I[0, 0]  # the thrust's walk: 0.3 against 0.03 per period
    np.testing.assert_allclose(fast.L_I[1:], slow.L_I[1:], atol=1e-9)  # the torques' walks are equal
    np.testing.assert_allclose(fast.L_P[[1, 2, 3, 5, 6, 7]], slow.L_P[[1, 2, 3, 5, 6, 7]], atol=1e-9)
    assert np.isfinite(slow.jump_threshold[0]) and np.all(np.isinf(slow.jump_threshold[1:]))
    assert slow.effectiveness_floor == EFFECTIVENESS_FLOOR
    assert FAULT_RATE["T"] > 5 * SLOW_FAULT_RATE["T"]
    same = noise_weighted_design(SYSTEM, FED_NOISE, altitude_std=0.03, slow_rate=FAULT_RATE)
    assert same.fast is None and same.jump_threshold is None  # equal walks: one observer
    torques = noise_weighted_design(augment(PLANT, actuator_channels=ACT[1:]), FED_NOISE, altitude_std=0.03)
    assert torques.fast is None  # the walks differ on the thrust only
    no_floor = noise_weighted_design(
        augment(PLANT, actuator_channels=ACT[1:]), FED_NOISE, altitude_std=0.03, slow_rate={"tau_phi": 0.001}
    )
    assert no_floor.fast is not None and no_floor.effectiveness_floor is None  # no thrust channel
    for kwargs, message in (
        ({"jump_sigmas": 0.0}, "jump_sigmas"),
        ({"effectiveness_floor": 1.0}, "effectiveness_floor"),
        ({"altitude_std": -1.0}, "altitude_std"),
    ):
        with pytest.raises(ValueError, match=message):
            noise_weighted_design(SYSTEM, FED_NOISE, **kwargs)


def _noisy_linear_plant(design, periods: int, n: int, seed: int = 0):
    """y (periods, n, 4) of the linear plant at rest without faults, driven by the design's noise model (the altitude
    kick on z, w; white noise on every output)."""
    Q, R = kalman_weights(
        design.system, FED_NOISE, fault_rate=SLOW_FAULT_RATE, altitude_kick=altitude_estimate_kick(DT, 0.03)
    )
    rng = np.random.default_rng(seed)
    chol_q = np.linalg.cholesky(Q[: PLANT.n, : PLANT.n])
    x, ys = np.zeros((n, PLANT.n)), np.zeros((periods, n, 4))
    for k in range(periods):
        ys[k] = x @ PLANT.C.T + rng.standard_normal((n, 4)) * np.sqrt(np.diag(R))
        x = x @ PLANT.A.T + rng.standard_normal((n, PLANT.n)) @ chol_q.T
    return ys


def _estimates(design, ys):
    """f_hat_T (periods, n) of a PIObserver of ``design`` fed ys at the trim input, and where it served the fast one."""
    obs = PIObserver(design, n=ys.shape[1])
    u = np.tile(PLANT.u_trim, (ys.shape[1], 1))
    f, fast = np.zeros(ys.shape[:2]), np.zeros(ys.shape[:2], dtype=bool)
    for k, y in enumerate(ys):
        f[k] = obs.update(u, y)[1][:, 0]
        fast[k] = obs.serving_fast
    return f, fast


def test_the_difference_spreads_as_predicted_and_stationary_noise_makes_no_jump() -> None:
    """32 vehicles, 30 s each, the design's noise model, constant faults (seed 0): the std of f_hat_fast -
    f_hat_slow on the thrust is difference_std's (within 10 %), and the two-rate observer never jumps, so it returns
    the slow one's estimate exactly."""
    ys = _noisy_linear_plant(TWO_RATE, 3000, 32)
    slow, _ = _estimates(one_rate(TWO_RATE), ys)
    fast, _ = _estimates(TWO_RATE.fast, ys)
    both, jumps = _estimates(TWO_RATE, ys)
    Q, R = kalman_weights(SYSTEM, FED_NOISE, fault_rate=SLOW_FAULT_RATE, altitude_kick=altitude_estimate_kick(DT, 0.03))
    predicted = difference_std(one_rate(TWO_RATE), TWO_RATE.fast, Q, R)[0]
    assert np.std(fast[500:] - slow[500:]) == pytest.approx(predicted, rel=0.1)
    assert TWO_RATE.jump_threshold[0] == pytest.approx(5 * predicted)
    assert not jumps.any()
    np.testing.assert_array_equal(both, slow)


def _time_to(f_hat: np.ndarray, step: float, onset: int, tolerance: float = 0.05) -> float:
    """Time (s) from the onset until f_hat stays within ``tolerance`` of the step."""
    outside = np.flatnonzero(np.abs(f_hat[onset:] - step) > tolerance * abs(step))
    return 0.0 if outside.size == 0 else (outside[-1] + 1) * DT


def test_a_large_step_is_caught_as_fast_as_the_fast_observer_a_small_one_by_the_slow_one() -> None:
    """Noise-free linear plant, a thrust step at 1 s: 3 N (over the threshold) is estimated to 5 % within the fast
    observer's time (+ 2 periods), the slow one alone taking 2.5 times as long or more; 0.5 N makes no jump."""
    onset = 100
    for step, jump in ((3.0, True), (0.5, False)):
        ys = np.zeros((1000, 1, 4))
        x = np.zeros(PLANT.n)
        for k in range(1000):
            ys[k, 0] = PLANT.C @ x
            x = PLANT.A @ x + PLANT.B[:, 0] * (step if k >= onset else 0.0)
        both, jumps = _estimates(TWO_RATE, ys)
        slow, _ = _estimates(one_rate(TWO_RATE), ys)
        fast, _ = _estimates(TWO_RATE.fast, ys)
        assert jumps.any() == jump
        t_both, t_slow, t_fast = (_time_to(f[:, 0], step, onset) for f in (both, slow, fast))
        if jump:
            assert t_both <= t_fast + 2 * DT and t_slow > 2.5 * t_fast, (t_both, t_fast, t_slow)
        else:
            np.testing.assert_array_equal(both, slow)
            assert t_slow < 3.0


def test_a_large_loss_of_effectiveness_is_served_by_the_fast_observer() -> None:
    """A thrust fault of -(1 - alpha) u at the trim input: at alpha = 0.2 the estimated effectiveness (u + f_hat) / u
    falls below the floor and the two-rate observer returns the fast one's estimate in every period; at alpha = 0.5,
    once the transient has passed, the slow one's."""
    u = PLANT.u_trim[0]
    for alpha, fast_serves in ((0.2, True), (0.5, False)):
        ys = np.zeros((600, 1, 4))
        x = np.zeros(PLANT.n)
        for k in range(600):
            ys[k, 0] = PLANT.C @ x
            x = PLANT.A @ x + PLANT.B[:, 0] * (-(1 - alpha) * u if k >= 100 else 0.0)
        _, jumps = _estimates(TWO_RATE, ys)
        assert np.all(jumps[400:]) == fast_serves and np.any(jumps[400:]) == fast_serves


def test_two_rate_batch_rows_are_independent_and_reset_alone() -> None:
    """Vehicle k of a batch is estimated as alone; reset(ids) restarts both observers of those vehicles."""
    rng = np.random.default_rng(1)
    ys = rng.normal(0.0, [0.01, 0.003, 0.003, 0.008], size=(300, 3, 4)) + np.linspace(0, 0.2, 300)[:, None, None]
    batch, _ = _estimates(TWO_RATE, ys)
    for k in range(3):
        alone, _ = _estimates(TWO_RATE, ys[:, k : k + 1])
        np.testing.assert_allclose(batch[:, k], alone[:, 0], rtol=0, atol=1e-12)
    obs = PIObserver(TWO_RATE, n=3)
    u = np.tile(PLANT.u_trim, (3, 1))
    for y in ys[:100]:
        obs.update(u, y)
    obs.reset(ids=np.array([1]))
    fresh = PIObserver(TWO_RATE, n=1)
    for y in ys[100:150]:
        got = obs.update(u, y)[1][1]
        np.testing.assert_allclose(got, fresh.update(u[:1], y[1:2])[1][0], rtol=0, atol=1e-12)


@pytest.mark.parametrize(("name", "alpha"), [("paper-1", None), ("loss", 0.2)])
def test_two_rate_design_converges_to_the_injected_faults_on_the_linear_plant(name, alpha) -> None:
    """Noise-free linear loop with FTC (onsets 10 s): paper-1's faults, and an 80 % loss of effectiveness on every
    actuator channel: every estimate within 2 % of its fault from 10 s after the onset."""
    if alpha is None:
        schedule = preset(name, time_shift=-40.0)
    else:
        schedule = FaultSchedule([FaultSpec(target=c, onset=10.0, alpha=alpha) for c in ACT], name="loss")
    err, fault = _settled_errors(TWO_RATE, schedule)
    assert np.all(err <= 0.02 * np.abs(fault) + 1e-9), (err, fault)  # a loss of a zero torque is zero


# ---------------------------------------------------------------------- the linear z loop behind the rates
def z_loop(design, alpha: float, *, climb_rate: bool):
    """(A, B, c_e) of the linear z loop at hover: plant (z, w), altitude filter (z_hat, w_hat, bias), z PID (its
    integral, derivative filter and last input; the filter's climb rate as its rate term with ``climb_rate``), the
    PI observer's thrust block (z, w, f_T) fed z_hat, FTC u = u_cmd - f_hat, a loss of effectiveness T = alpha u.
    Noise [altitude, accelerometer]; c_e: the fault-estimate error f_hat - f = f_hat - (alpha - 1) u."""
    params = QuadParams.preset("paper")
    kp, ki, kd = design_pid(channel_damping(params)[0], DEFAULT_BANDWIDTH["z"], DT)
    A_f, B_f, L_f = altitude_filter_gain(DT, DEFAULT_SENSOR_NOISE_STD[0])
    a01, a11, b0, b1 = PLANT.A[0, 4], PLANT.A[4, 4], PLANT.B[0, 0], PLANT.B[4, 0]
    n = design.system.n
    L_o = design.L_bar[[0, 4, n], 0]  # the thrust block: z, w, f_T against the z output
    smooth = DT / (0.02 + DT)  # the PID's derivative filter

    def step(x, noise):
        z, w, zf, wf, bf, integral, rate, last, zo, wo, fo = x
        z_hat, innovation = zf, z + noise[0] - zf
        rate = rate + smooth * ((z_hat - last) / DT - rate)
        u = params.m * (-kp * z_hat + ki * integral - kd * (wf if climb_rate else rate)) - fo
        z1, w1 = z + a01 * w + b0 * alpha * u, a11 * w + b1 * alpha * u
        filt = A_f @ [zf, wf, bf] + B_f * ((w1 - w) / DT + noise[1]) + L_f * innovation
        inn = z_hat - zo
        obs = [zo + a01 * wo + b0 * (u + fo) + L_o[0] * inn, a11 * wo + b1 * (u + fo) + L_o[1] * inn, fo + L_o[2] * inn]
        return np.array([z1, w1, *filt, integral - z_hat * DT, rate, z_hat, *obs]), fo - (alpha - 1) * u

    eye = np.eye(11)
    A = np.column_stack([step(e, (0.0, 0.0))[0] for e in eye])
    B = np.column_stack([step(np.zeros(11), e)[0] for e in np.eye(2)])
    c_e = np.array([step(e, (0.0, 0.0))[1] for e in eye])
    return A, B, c_e


def loop_radius(design, alpha: float, *, climb_rate: bool) -> float:
    """Largest |eigenvalue| of the z loop but the altitude filter's bias pole (0.999, the filter's own)."""
    A_f, _, L_f = altitude_filter_gain(DT, DEFAULT_SENSOR_NOISE_STD[0])
    bias_pole = np.max(np.abs(np.linalg.eigvals(A_f - np.outer(L_f, [1.0, 0.0, 0.0]))))
    ev = np.abs(np.linalg.eigvals(z_loop(design, alpha, climb_rate=climb_rate)[0]))
    return float(np.max(ev[np.abs(ev - bias_pole) > 1e-9]))


def mean_error(design, alpha: float, *, climb_rate: bool = True) -> float:
    """Stationary mean |f_hat - f| (N) of the z loop under the default altitude and accelerometer noise."""
    import scipy.linalg

    A, B, c_e = z_loop(design, alpha, climb_rate=climb_rate)
    P = scipy.linalg.solve_discrete_lyapunov(
        A, B @ np.diag([DEFAULT_SENSOR_NOISE_STD[0] ** 2, ACCEL_NOISE_STD**2]) @ B.T
    )
    return float(np.sqrt(2 / np.pi * c_e @ P @ c_e))


def test_the_z_loop_behind_the_two_rates() -> None:
    """The linear z loop (within 2 % of the MuJoCo runs' thrust-fault errors): fed the altitude estimate, with the
    PID's climb-rate term, the slow observer keeps paper-1's multiplicative thrust fault (alpha 0.5, 0.59 N) within
    4.5 % and paper-2's (alpha 0.75, 1.14 N) within 3 %, the fast one alone not within 10 %; with the differentiated
    estimate as the rate term both miss 10 % on paper-1 (the fault follows the thrust command's noise). The slow
    observer keeps the loop stable down to the effectiveness floor and not at a 75 % loss; the fast one at 80 %."""
    slow, fast = one_rate(TWO_RATE), TWO_RATE.fast
    assert mean_error(slow, 0.5) < 0.045 * 0.591 and mean_error(slow, 0.75) < 0.03 * 1.136
    assert mean_error(fast, 0.5) > 0.10 * 0.591
    for design in (slow, fast):
        assert mean_error(design, 0.5, climb_rate=False) > 0.10 * 0.591
    for climb_rate in (True, False):
        assert all(loop_radius(slow, a, climb_rate=climb_rate) < 1 for a in (EFFECTIVENESS_FLOOR, 0.5, 0.75, 1.0))
        assert loop_radius(slow, 0.25, climb_rate=climb_rate) > 1
    assert loop_radius(fast, 0.2, climb_rate=True) < 1
