"""The PI observer under altitude noise: fed the altitude filter's estimate, designed for its error, a fast fault
walk on the thrust only. Properties of the design (stable, rank/observability checks pass, the thrust channel the
fast one, convergence to the injected faults) and, on the MuJoCo plant, paper-3's thrust bias within 5 % with an
80 % loss of effectiveness still flown through."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from quadsim.agents.altitude_filter import ACCEL_NOISE_STD, AltitudeFilter, altitude_estimate_std
from quadsim.agents.ftc import nominal_controller, run_linear_loop
from quadsim.agents.pi_observer import DEFAULT_FAULT_RATE, FAULT_RATE, design_pi_observer, kalman_weights
from quadsim.control.augmented import augment, check_fault_estimability
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.physics.linear_model import linear_model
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
    design = kalman_design()
    K, L = nominal_controller(PLANT)
    schedule = preset("paper-1", time_shift=-40.0)
    res = run_linear_loop(
        PLANT, design=design, controller_gain=K, state_observer_gain=L, schedule=schedule,
        reference=lambda t: np.array([1.2, 0.0, 0.0, 0.1]), t_end=25.0,
    )  # fmt: skip
    late = res.t >= 20.0
    err = np.max(np.abs(res.f_hat[late] - res.f[late]), axis=0)
    assert np.all(err <= 0.02 * np.abs(res.f[-1])), (err, res.f[-1])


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
