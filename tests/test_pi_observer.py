"""The PI observer (33): design (placement, dual LQR) and fault-estimate convergence on the linear plant."""

from __future__ import annotations

import itertools
from functools import cache

import control
import numpy as np
import pytest
from hypothesis import assume, example, given, settings, target
from hypothesis import strategies as st

from quadsim.agents.ftc import LinearLoopResult, nominal_controller, run_linear_loop
from quadsim.agents.pi_observer import PIObserver, PIObserverDesign, default_poles, design_pi_observer
from quadsim.control.augmented import AugmentedSystem, augment
from quadsim.control.protocols import Estimator
from quadsim.faults import Channel, ChannelGroup, FaultSchedule, FaultSpec, preset
from quadsim.physics.linear_model import DiscreteLinearModel, linear_model

from hypothesis_profiles import examples

PLANT = linear_model()
K, L_NOM = nominal_controller(PLANT)
ACT = ["T", "tau_phi", "tau_theta", "tau_psi"]
SETPOINT = np.array([1.5, 0.05, -0.05, 0.1])
#: Paper scenarios start at 10 s instead of 50 s (time_shift = -40 s): same faults, shorter runs.
SHIFT = -40.0


def setpoint(_t: float) -> np.ndarray:
    return SETPOINT


def convergence_times(
    t: np.ndarray, f: np.ndarray, f_hat: np.ndarray, schedule: FaultSchedule, channels: tuple[Channel, ...]
) -> dict[str, float]:
    """Per fault channel, the worst time after an onset until |f_hat - f| <= 2 % of the channel's fault step
    holds up to the next onset (or the end of the run), over every onset from the channel's own one on.

    The step of a channel is f at the end of the run minus f just before its onset (for a multiplicative fault f
    depends on u, which moves after the onset; the settled value is the step the observer has to capture). Later
    onsets on other channels are included because the MIMO observer couples the channels' transients.
    """
    dt = t[1] - t[0]
    events = [*schedule.onsets, t[-1] + dt]
    out = {}
    for j, ch in enumerate(channels):
        own = min(fs.onset for fs in schedule.faults if fs.target is ch)
        k_own = round(own / dt)
        step = abs(f[-1, j] - f[k_own - 1, j])
        assert step > 1e-6, f"channel {ch.value}: no fault step"
        worst = 0.0
        for t0, t1 in itertools.pairwise(events):
            if t0 < own:
                continue
            k0, k1 = round(t0 / dt), round(t1 / dt)
            bad = np.nonzero(np.abs(f_hat[k0:k1, j] - f[k0:k1, j]) > 0.02 * step)[0]
            worst = max(worst, 0.0 if bad.size == 0 else (bad[-1] + 1) * dt)
        out[ch.value] = worst
    return out


def loop_convergence(res: LinearLoopResult, schedule: FaultSchedule, sys: AugmentedSystem) -> dict[str, float]:
    """:func:`convergence_times` of a closed-loop run."""
    return convergence_times(res.t, res.f, res.f_hat, schedule, sys.channels)


@cache
def design_for(channels: tuple[str, ...]) -> PIObserverDesign:
    """Default pole-placement design for actuator fault channels (cached: YT placement takes ~0.5 s)."""
    return design_pi_observer(augment(PLANT, actuator_channels=channels))


# ---------------------------------------------------------------------- design
@settings(max_examples=examples(6))
@given(
    seeds=st.lists(st.floats(0.05, 0.95), min_size=12, max_size=12, unique=True),
    k=st.integers(1, 4),
)
def test_placed_poles_equal_requested(seeds: list[float], k: int) -> None:
    poles = np.sort(np.array(seeds))
    assume(np.min(np.diff(poles)) > 0.01)
    sys = augment(PLANT, actuator_channels=ACT[:k])
    order = sys.n + sys.r
    poles = poles[:order] if order <= 12 else poles
    design = design_pi_observer(sys, poles=poles)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(design.error_matrix).real), np.sort(poles), atol=1e-6)
    assert np.max(np.abs(np.linalg.eigvals(design.error_matrix).imag)) < 1e-6
    assert design.L_P.shape == (sys.n, 4) and design.L_I.shape == (sys.r, 4)


def test_complex_poles_and_filter_form() -> None:
    K0, _, _ = control.dlqr(PLANT.A, PLANT.B, np.eye(8), np.eye(4))
    stable = DiscreteLinearModel(A=PLANT.A - PLANT.B @ K0, B=PLANT.B, C=PLANT.C, dt=PLANT.dt, u_trim=PLANT.u_trim)
    sys = augment(stable, actuator_channels=["T"], sensor_channels=["phi", "theta"])
    order = sys.n + sys.r  # 8 + 4 + 3
    poles = np.r_[default_poles(order - 2), 0.6 + 0.2j, 0.6 - 0.2j]
    design = design_pi_observer(sys, poles=poles)
    got = np.linalg.eigvals(design.error_matrix)
    for q in poles:
        assert np.min(np.abs(got - q)) < 1e-6


def test_lqr_design_is_stable_kalman_predictor() -> None:
    sys = augment(PLANT, actuator_channels=ACT)
    design = design_pi_observer(sys, method="lqr")
    assert design.spectral_radius < 1.0
    # dual LQR = steady-state Kalman predictor: L = A P C^T (C P C^T + R)^-1 with P the DARE solution
    Q = np.diag(np.r_[np.ones(sys.n), 1e4 * np.ones(sys.r)])
    R = 1e-4 * np.eye(4)
    P = control.dare(sys.A_bar.T, sys.C_bar.T, Q, R)[0]
    L = sys.A_bar @ P @ sys.C_bar.T @ np.linalg.inv(sys.C_bar @ P @ sys.C_bar.T + R)
    np.testing.assert_allclose(design.L_bar, L, rtol=1e-6, atol=1e-8)


def test_design_errors() -> None:
    sys = augment(PLANT, actuator_channels=ACT)
    with pytest.raises(ValueError, match="distinct"):
        design_pi_observer(sys, poles=np.r_[default_poles(11), 0.5])
    with pytest.raises(ValueError, match="unit circle"):
        design_pi_observer(sys, poles=np.r_[default_poles(11), 1.2])
    with pytest.raises(ValueError, match="need 12 poles"):
        design_pi_observer(sys, poles=default_poles(10))
    with pytest.raises(ValueError, match="method"):
        design_pi_observer(sys, method="magic")


def test_observer_satisfies_protocol_and_resets() -> None:
    obs = PIObserver(design_pi_observer(augment(PLANT, actuator_channels=ACT)))
    assert isinstance(obs, Estimator)
    obs.update(PLANT.u_trim + 1.0, np.ones(4))
    assert np.any(obs.x_hat != 0)
    obs.reset()
    np.testing.assert_array_equal(obs.x_hat, np.zeros(8))
    np.testing.assert_array_equal(obs.f_hat, np.zeros(4))
    with pytest.raises(ValueError, match="x0"):
        obs.reset(x0=np.zeros(3))


# ---------------------------------------------------------------------- convergence
@pytest.mark.parametrize("compensate", [True, False], ids=["ftc", "no-ftc"])
@pytest.mark.parametrize("name", ["paper-1", "paper-2"])
def test_paper_scenarios_estimates_converge(name: str, compensate: bool) -> None:
    schedule = preset(name, time_shift=SHIFT)
    design = design_for(tuple(c.value for c in schedule.channels(ChannelGroup.ACTUATOR)))
    sys = design.system
    res = run_linear_loop(
        PLANT,
        design=design,
        controller_gain=K,
        state_observer_gain=L_NOM,
        schedule=schedule,
        reference=setpoint,
        t_end=50.0,
        compensate=compensate,
    )
    times = loop_convergence(res, schedule, sys)
    # With compensation (the paper's scheme) every channel meets 1.0 s (worst: T in paper-1, 0.93 s). Without it
    # the thrust channel of paper-1 takes 0.99 s (the uncompensated z loop keeps moving u_T, hence
    # f_T = (alpha - 1) u_T): too close to 1.0 s for a robust bound, so 1.1 s there.
    limit = 1.0 if compensate else 1.1
    assert max(times.values()) <= limit, times


def test_paper3_actuator_part_converges_sensor_part_not_estimable() -> None:
    schedule = preset("paper-3", time_shift=SHIFT)
    with pytest.raises(ValueError, match="theta"):
        augment(PLANT, actuator_channels=schedule.channels("actuator"), sensor_channels=schedule.channels("sensor"))
    act_only = FaultSchedule([f for f in schedule.faults if f.target.group is ChannelGroup.ACTUATOR])
    design = design_for(tuple(c.value for c in act_only.channels("actuator")))
    sys = design.system
    res = run_linear_loop(
        PLANT,
        design=design,
        controller_gain=K,
        state_observer_gain=L_NOM,
        schedule=act_only,
        reference=setpoint,
        t_end=30.0,
    )
    assert max(loop_convergence(res, act_only, sys).values()) <= 1.0


def test_sensor_faults_estimated_through_the_filter_on_a_stable_plant() -> None:
    """Where the rank condition holds (a plant without integrators), the filter form (30) estimates sensor biases."""
    K0, _, _ = control.dlqr(PLANT.A, PLANT.B, np.eye(8), np.eye(4))
    stable = DiscreteLinearModel(A=PLANT.A - PLANT.B @ K0, B=PLANT.B, C=PLANT.C, dt=PLANT.dt, u_trim=PLANT.u_trim)
    sys = augment(stable, actuator_channels=["T", "tau_phi"], sensor_channels=["theta", "psi"])
    obs = PIObserver(design_pi_observer(sys))
    schedule = preset("paper-3", time_shift=-49.0)  # onsets 1, 1, 11, 21 s
    rng = np.random.default_rng(3)
    x = np.zeros(8)
    f_true, f_est = [], []
    for k in range(2500):
        t = k * stable.dt
        u = stable.u_trim + rng.normal(0.0, [0.05, 0.002, 0.002, 0.002])
        u_f, f_a = schedule.apply_actuator(t, u)
        y_f, f_s = schedule.apply_sensor(t, stable.C @ x)
        f_true.append(np.r_[f_a[[0, 1]], f_s[[2, 3]]])
        f_est.append(obs.f_hat)
        obs.update(u, y_f)
        x = stable.A @ x + stable.B @ (u_f - stable.u_trim)
    t = np.arange(2500) * stable.dt
    times = convergence_times(t, np.array(f_true), np.array(f_est), schedule, sys.channels)
    assert max(times.values()) <= 1.0, times


_BETA_RANGE = {"T": (0.2, 2.0), "tau_phi": (0.02, 0.3), "tau_theta": (0.02, 0.3), "tau_psi": (0.02, 0.1)}
#: Largest ratio of two torque-channel fault steps the strategy draws (0.3 / 0.02): how much a neighbour's step
#: can outweigh a channel's own step in the 2 % band.
_STEP_RATIO = 15.0


@st.composite
def actuator_faults(draw, *, bias_only: bool = False) -> FaultSchedule:
    channels = draw(st.lists(st.sampled_from(ACT), min_size=1, max_size=4, unique=True))
    faults = []
    for ch in channels:
        alpha = 1.0 if bias_only else draw(st.floats(0.3, 1.5))
        lo, hi = _BETA_RANGE[ch]
        beta = draw(st.floats(lo, hi)) * draw(st.sampled_from([-1.0, 1.0]))
        # the initial step (alpha - 1) u + beta must not vanish (u = m g on T, 0 on the torques at rest)
        u0 = PLANT.u_trim[ACT.index(ch)]
        assume(abs((alpha - 1.0) * u0 + beta) >= lo)
        onset = draw(st.floats(0.5, 2.0))
        faults.append(FaultSpec(target=ch, onset=round(onset, 2), alpha=alpha, beta=beta))
    return FaultSchedule(faults)


def _converge(schedule: FaultSchedule, compensate: bool) -> dict[str, float]:
    """Worst 2 % convergence time per faulty channel of a closed-loop run on the linear plant (s)."""
    design = design_for(tuple(c.value for c in schedule.channels("actuator")))
    res = run_linear_loop(
        PLANT,
        design=design,
        controller_gain=K,
        state_observer_gain=L_NOM,
        schedule=schedule,
        reference=setpoint,
        t_end=max(schedule.onsets) + 4.0,
        compensate=compensate,
    )
    times = loop_convergence(res, schedule, design.system)
    for channel, time in times.items():
        target(float(time), label=f"convergence time {channel}, ftc={compensate}")  # lets explore hunt the worst
    return times


def design_bound(design: PIObserverDesign, *, step_ratio: float, band: float = 0.02) -> float:
    """The 2 % convergence time of bias faults that the observer design guarantees (s).

    A pure bias (alpha = 1) does not depend on the loop: the estimation error obeys e_{k+1} = Phi e_k + I_bar
    (f_{k+1} - f_k) exactly (Phi = A_bar - L_bar C_bar), so a step of size s_j on channel j leaves on channel i
    the error s_j G_k[i, j], G_k = [0 I] Phi^k I_bar. Channel i is inside its band once
    |G_k[i, i]| + step_ratio * sum_{j != i} |G_k[i, j]| <= band for every later k (the neighbours' steps at most
    ``step_ratio`` times its own); one period more for the period in which the fault is first seen.
    """
    phi, n_o, r = design.error_matrix, design.system.n, design.system.r
    g = np.vstack([np.zeros((n_o, r)), np.eye(r)])
    worst = []
    for _ in range(1000):  # 10 s: far past the slowest pole (0.75 per period)
        g = phi @ g
        G = np.abs(g[n_o:])
        worst.append(np.max(np.diag(G) + step_ratio * (G.sum(axis=1) - np.diag(G))))
    outside = np.nonzero(np.array(worst) > band)[0]
    assert outside.size and outside[-1] < 900, "the design's error does not settle"
    return (outside[-1] + 2) * design.system.plant.dt


@settings(max_examples=examples(20))
@given(schedule=actuator_faults(bias_only=True), compensate=st.booleans())
def test_random_bias_faults_converge_within_the_design_bound(schedule: FaultSchedule, compensate: bool) -> None:
    """Pure biases on random channel subsets, sizes, signs and onsets, FTC on or off: every estimate enters its
    2 % band within :func:`design_bound` of the four-channel design (its cross-coupling is the largest)."""
    bound = design_bound(design_for(tuple(ACT)), step_ratio=_STEP_RATIO)
    assert 0.1 < bound < 0.5  # about 0.25 s: the slowest pole 0.75 is a 35-ms time constant
    times = _converge(schedule, compensate)
    assert max(times.values()) <= bound + 1e-9, (bound, times)


#: Worst 2 % convergence times of gain faults (alpha != 1) found by exploring (1000 + 2500 examples steered by
#: ``target`` towards the slowest case, as ``make test-explore`` does), by channel and FTC, and the limits with a
#: 25 % margin on them. The worst examples are kept as ``@example`` below.
#: With a gain fault f = (alpha - 1) u + beta follows the loop's own transient (the slow nominal LQR modes, and
#: with FTC the loop f_hat -> f of gain 1 - alpha, agents/ftc.py), and a 2 % band of a small step is crossed by
#: a neighbour channel's much larger transient: these are the loop's times, not the observer's.
GAIN_FAULT_WORST = {("T", True): 1.70, ("T", False): 1.70, ("torque", True): 1.72, ("torque", False): 2.62}
GAIN_FAULT_LIMIT = {key: round(1.25 * worst, 2) for key, worst in GAIN_FAULT_WORST.items()}


@settings(max_examples=examples(20))
@given(schedule=actuator_faults(), compensate=st.booleans())
@example(  # the counterexample of --hypothesis-seed=4 against the former 1.0 s limit (tau_psi took 1.01 s)
    schedule=FaultSchedule(
        [
            FaultSpec(target="T", onset=1.0, alpha=1.0, beta=-1.0),
            FaultSpec(target="tau_phi", onset=1.0, alpha=1.0, beta=-0.25),
            FaultSpec(target="tau_psi", onset=1.0, alpha=0.3125, beta=0.0625),
        ]
    ),
    compensate=False,
)
@example(  # the slowest found with FTC: tau_psi, 1.72 s
    schedule=FaultSchedule(
        [
            FaultSpec(target="tau_psi", onset=0.5, alpha=0.3, beta=-0.02),
            FaultSpec(target="T", onset=0.5, alpha=0.66345788074698, beta=-0.2),
            FaultSpec(target="tau_phi", onset=0.5, alpha=0.3, beta=-0.02),
            FaultSpec(target="tau_theta", onset=0.5, alpha=0.3, beta=-0.02),
        ]
    ),
    compensate=True,
)
@example(  # the slowest found without FTC: tau_theta's small step (0.02) under tau_phi's larger transient, 2.62 s
    schedule=FaultSchedule(
        [
            FaultSpec(target="tau_phi", onset=1.5, alpha=0.3, beta=0.3),
            FaultSpec(target="tau_theta", onset=0.5, alpha=1.3, beta=-0.02),
            FaultSpec(target="T", onset=0.5, alpha=0.5, beta=-0.33333333333333326),
            FaultSpec(target="tau_psi", onset=0.5, alpha=0.6485364737229546, beta=-0.02),
        ]
    ),
    compensate=False,
)
@example(  # the slowest found on the thrust channel: 1.70 s
    schedule=FaultSchedule([FaultSpec(target="T", onset=0.51, alpha=1.3245803423845506, beta=-1.7063848686716618)]),
    compensate=True,
)
def test_random_actuator_faults_converge(schedule: FaultSchedule, compensate: bool) -> None:
    """Random alpha in [0.3, 1.5], beta, onsets and channel subsets: every estimate converges to 2 % of its step
    within :data:`GAIN_FAULT_LIMIT` (measured worst case + 25 %) and stays there to the end of the run."""
    times = _converge(schedule, compensate)
    for spec in schedule.faults:
        kind = "T" if spec.target is Channel.T else "torque"
        assert times[spec.target.value] <= GAIN_FAULT_LIMIT[(kind, compensate)], (spec, times)


@settings(max_examples=examples(15))
@given(
    act=st.lists(st.sampled_from(ACT), unique=True, max_size=3),
    sen=st.lists(st.sampled_from(["z", "phi", "theta", "psi"]), unique=True, min_size=1, max_size=2),
)
def test_random_sensor_subsets_raise_on_the_sub_model(act: list[str], sen: list[str]) -> None:
    """Every sensor channel of the sub-model is an integrated state: the checks raise and name sensor channels."""
    with pytest.raises(ValueError) as info:
        augment(PLANT, actuator_channels=act, sensor_channels=sen)
    named = set(getattr(info.value, "channels", ()))
    assert named and named <= {Channel(s) for s in sen} | {Channel(a) for a in act}
    assert named & {Channel(s) for s in sen}


def test_observer_benchmark_runs_and_reports() -> None:
    """Smoke test of the benchmark record (no wall-clock threshold: the numbers depend on the machine)."""
    from quadsim.benchmarks.observer import run

    record = run(periods=20, rounds=1)
    for key in ("physics_us_per_period", "observer_us_per_update", "fault_injector_us_per_call", "ratio"):
        assert record[key] > 0
    assert record["ratio"] == pytest.approx(
        record["observer_us_per_update"] / record["physics_us_per_period"], rel=0.01
    )
