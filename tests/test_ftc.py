"""Fault-tolerant compensation (Fig. 2) on the linear plant: the faulty loop behaves as the fault-free one."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from quadsim.agents.ftc import (
    FaultTolerantCompensator,
    LinearLoopResult,
    fault_estimate_gain,
    guaranteed_alpha_range,
    nominal_controller,
    run_linear_loop,
)
from quadsim.agents.pi_observer import PIObserverDesign, design_pi_observer
from quadsim.control.augmented import augment
from quadsim.faults import ChannelGroup, FaultSchedule, FaultSpec, preset
from quadsim.physics.linear_model import linear_model

PLANT = linear_model()
K, L_NOM = nominal_controller(PLANT)
ACT = ("T", "tau_phi", "tau_theta", "tau_psi")
SHIFT = -40.0  # paper onsets 50-80 s -> 10-40 s
T_END = 50.0
#: Tracking is judged from 5 s after the last onset to the end of the run.
SETTLE = 5.0


def reference(t: float) -> np.ndarray:
    """A slow multi-sine set-point on every output (m, rad), so that the fault-free tracking error is not zero."""
    w = 2 * np.pi
    return np.array(
        [
            1.0 + 0.5 * np.sin(w * 0.10 * t),
            0.10 * np.sin(w * 0.13 * t),
            0.10 * np.sin(w * 0.07 * t + 1.0),
            0.20 * np.sin(w * 0.05 * t),
        ]
    )


@cache
def design_for(channels: tuple[str, ...]) -> PIObserverDesign:
    return design_pi_observer(augment(PLANT, actuator_channels=channels))


def run(design: PIObserverDesign, schedule: FaultSchedule | None, *, compensate: bool = True) -> LinearLoopResult:
    return run_linear_loop(
        PLANT,
        design=design,
        controller_gain=K,
        state_observer_gain=L_NOM,
        schedule=schedule,
        reference=reference,
        t_end=T_END,
        compensate=compensate,
    )


def rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(a**2, axis=0))


def tracking_ratios(name: str) -> dict[str, np.ndarray]:
    """RMS tracking error (true output) after the faults, relative to the fault-free run, per output."""
    schedule = preset(name, time_shift=SHIFT)
    # Only the actuator channels are estimable on the sub-model (tests/test_augmented.py); paper-3's sensor
    # faults are injected but not estimated.
    design = design_for(tuple(c.value for c in schedule.channels(ChannelGroup.ACTUATOR)))
    free = run(design, None)
    k = round((max(schedule.onsets) + SETTLE) / PLANT.dt)
    e_free = free.tracking_error[k:]
    out = {}
    for label, comp in (("ftc", True), ("no_ftc", False)):
        e = run(design, preset(name, time_shift=SHIFT), compensate=comp).tracking_error[k:]
        out[label] = rms(e) / rms(e_free)
        out[label + "_diff"] = rms(e - e_free) / rms(e_free)
    return out


# ---------------------------------------------------------------------- the compensator itself
def test_compensator_subtracts_on_fault_channels_only() -> None:
    sys = augment(PLANT, actuator_channels=["T", "tau_psi"])
    ftc = FaultTolerantCompensator(sys)
    u_cmd = np.array([4.6, 0.01, 0.02, 0.03])
    f_hat = np.array([0.5, -0.1])
    np.testing.assert_allclose(ftc.input(u_cmd, f_hat), [4.1, 0.01, 0.02, 0.13])
    y = np.array([1.0, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(ftc.output(y, f_hat), y)  # no sensor channels
    ftc.enabled = False
    np.testing.assert_array_equal(ftc.input(u_cmd, f_hat), u_cmd)
    with pytest.raises(ValueError, match="f_hat"):
        FaultTolerantCompensator(sys).input(u_cmd, np.zeros(3))


def test_compensator_output_side() -> None:
    import control

    from quadsim.physics.linear_model import DiscreteLinearModel

    K0, _, _ = control.dlqr(PLANT.A, PLANT.B, np.eye(8), np.eye(4))
    stable = DiscreteLinearModel(A=PLANT.A - PLANT.B @ K0, B=PLANT.B, C=PLANT.C, dt=PLANT.dt, u_trim=PLANT.u_trim)
    sys = augment(stable, actuator_channels=["T"], sensor_channels=["theta", "psi"])
    ftc = FaultTolerantCompensator(sys)
    f_hat = np.array([0.5, 0.15, 0.01])
    y_f = np.array([1.0, 0.0, 0.15, 0.01])
    np.testing.assert_allclose(ftc.output(y_f, f_hat), [1.0, 0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(ftc.input(np.array([4.6, 0, 0, 0]), f_hat), [4.1, 0, 0, 0])


# ---------------------------------------------------------------------- the paper's claim (Fig. 5)
@pytest.mark.parametrize("name", ["paper-1", "paper-2"])
def test_ftc_restores_fault_free_tracking(name: str) -> None:
    r = tracking_ratios(name)
    # with compensation: within 5 % of the fault-free RMS tracking error on every output
    assert np.all(np.abs(r["ftc"] - 1.0) <= 0.05), r
    # without: far from it on every output (actuator faults on all four channels)
    assert np.all(r["no_ftc"] > 1.05), r


def test_paper3_ftc_restores_actuator_axes_but_not_sensor_faults() -> None:
    """Paper-3's sensor faults (theta, psi) are not estimable on the sub-model, so FTC cannot remove them: the
    actuator-faulted axes (z, phi) recover, theta and psi keep their sensor biases (0.15 and 0.01 rad) as a
    tracking offset against the fault-free run (the paper's claim does not hold there)."""
    r = tracking_ratios("paper-3")
    assert np.all(np.abs(r["ftc"][:2] - 1.0) <= 0.05), r
    assert np.all(r["no_ftc"][:2] > 1.05), r
    assert r["ftc"][2] > 1.05, r
    schedule = preset("paper-3", time_shift=SHIFT)
    biases = {f.target.value: f.beta for f in schedule.faults if f.target.group is ChannelGroup.SENSOR}
    design = design_for(tuple(c.value for c in schedule.channels(ChannelGroup.ACTUATOR)))
    k = round((max(schedule.onsets) + SETTLE) / PLANT.dt)
    offset = run(design, schedule).tracking_error[k:] - run(design, None).tracking_error[k:]
    # the controller tracks the biased measurement: the true output sits the bias away, for the whole window
    np.testing.assert_allclose(offset[:, 2], biases["theta"], atol=1e-3 * biases["theta"])
    np.testing.assert_allclose(offset[:, 3], biases["psi"], atol=1e-3 * biases["psi"])
    np.testing.assert_allclose(offset[:, :2], 0.0, atol=1e-9)  # z and phi: the actuator faults compensated


# ---------------------------------------------------------------------- the multiplicative part
def test_default_design_small_gain_covers_alpha_0_to_2() -> None:
    design = design_for(ACT)
    assert fault_estimate_gain(design) <= 1.0 + 1e-3
    lo, hi = guaranteed_alpha_range(design)
    assert lo <= 1e-3 and hi >= 2.0 - 1e-3


@pytest.mark.parametrize("alpha", [0.1, 0.7, 1.3, 1.9])
def test_compensated_loop_converges_for_alpha_in_0_2(alpha: float) -> None:
    """On the linear plant (no rotor limits: at alpha = 0.1 the compensated thrust is m g / alpha ~ 46 N)."""
    setpoint = np.array([1.5, 0.05, -0.05, 0.1])
    beta = np.array([0.5, 0.05, -0.05, 0.02])
    schedule = FaultSchedule(
        [FaultSpec(target=c, onset=1.0, alpha=alpha, beta=b) for c, b in zip(ACT, beta, strict=True)]
    )
    res = run_linear_loop(
        PLANT,
        design=design_for(ACT),
        controller_gain=K,
        state_observer_gain=L_NOM,
        schedule=schedule,
        reference=lambda t: setpoint,
        t_end=4.0 + 10.0 / alpha,  # the loop f_hat -> f slows down as alpha -> 0
    )
    # the fixed point f = ((alpha - 1) u_cmd + beta) / alpha is reached and u_f = u_cmd: the set-point is held
    u_cmd_ss = PLANT.u_trim
    expected_f = ((alpha - 1.0) * u_cmd_ss + beta) / alpha
    np.testing.assert_allclose(res.f[-1], expected_f, rtol=1e-3, atol=1e-6)
    np.testing.assert_allclose(res.f_hat[-1], res.f[-1], rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(res.y[-1], setpoint, atol=1e-4)
    np.testing.assert_allclose(res.u[-1], u_cmd_ss, rtol=1e-4, atol=1e-5)
