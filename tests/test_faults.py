"""Fault specs, schedules and the paper presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.faults import (
    Channel,
    ChannelGroup,
    FaultKind,
    FaultSchedule,
    FaultSpec,
    available_presets,
    preset,
)
from quadsim.simulation import SimulationConfig, simulate

from hypothesis_profiles import examples

SIGNAL = np.array([4.6, 0.01, -0.02, 0.003])


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"target": "thrust"}, "target"),
        ({"target": "T", "kind": "explode"}, "kind"),
        ({"target": "T", "alpha": math.nan}, "alpha"),
        ({"target": "T", "alpha": math.inf}, "alpha"),
        ({"target": "T", "alpha": -0.1}, "alpha"),
        ({"target": "T", "beta": math.nan}, "beta"),
        ({"target": "T", "beta": -math.inf}, "beta"),
        ({"target": "T", "onset": -1.0}, "onset"),
        ({"target": "T", "onset": 5.0, "end": 5.0}, "end"),
        ({"target": "T", "onset": 5.0, "end": 4.0}, "end"),
        ({"target": "z", "kind": "noise", "sigma": -1.0}, "sigma"),
        ({"target": "z", "kind": "intermittent", "period": 0.0}, "period"),
        ({"target": "z", "kind": "intermittent", "duty": 1.5}, "duty"),
        ({"target": "rotor1", "kind": "loss_of_effectiveness", "effectiveness": 1.2}, "effectiveness"),
        ({"target": "T", "kind": "rotor_off"}, "kind"),
        ({"target": "rotor2", "kind": "bias_gain"}, "kind"),
        ({"target": "T", "alpha": "0.5"}, "alpha"),
        ({"target": "T", "kind": "delay", "delay": -0.01}, "delay"),
        ({"target": "T", "kind": "delay", "delay": math.inf}, "delay"),
    ],
)
def test_invalid_spec_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"FaultSpec\.{field}"):
        FaultSpec(**kwargs)


def test_range_in_message() -> None:
    with pytest.raises(ValueError, match=r"alpha must lie in \[0, 1000\]"):
        FaultSpec(target="T", alpha=-1.0)
    with pytest.raises(ValueError, match=r"allowed:.*tau_phi"):
        FaultSpec(target="roll")


def test_overlapping_same_kind_same_channel_is_rejected() -> None:
    a = FaultSpec(target="T", onset=1.0, end=3.0, beta=1.0)
    b = FaultSpec(target="T", onset=2.0, beta=0.5)
    with pytest.raises(ValueError, match=r"faults\[0\] and faults\[1\].*'T'"):
        FaultSchedule([a, b])
    # disjoint intervals, other channels or other kinds are fine
    FaultSchedule([a, FaultSpec(target="T", onset=3.0, beta=0.5)])
    FaultSchedule([a, FaultSpec(target="tau_phi", onset=2.0, beta=0.5)])
    FaultSchedule([a, FaultSpec(target="T", kind="noise", onset=2.0, sigma=0.1)])


# ---------------------------------------------------------------------- semantics
@settings(max_examples=examples(60))
@given(
    alpha=st.floats(0.0, 3.0),
    beta=st.floats(-5.0, 5.0),
    s=st.lists(st.floats(-10, 10), min_size=4, max_size=4),
    channel=st.sampled_from([c for c in Channel if c.group is not ChannelGroup.ROTOR and c.index < 4]),
    onset=st.floats(0.0, 10.0),
)
def test_bias_gain_and_true_fault(alpha: float, beta: float, s: list[float], channel: Channel, onset: float) -> None:
    sched = FaultSchedule([FaultSpec(target=channel, onset=onset, end=onset + 1.0, alpha=alpha, beta=beta)])
    s = np.array(s)
    group, j = channel.group, channel.index
    for t, active in ((onset - 0.5, False), (onset, True), (onset + 0.5, True), (onset + 1.0, False)):
        s_f, f = sched.apply(t, group, s)
        np.testing.assert_array_equal(f, s_f - s)
        others = np.arange(4) != j
        np.testing.assert_array_equal(s_f[others], s[others])
        expected = alpha * s[j] + beta if active else s[j]
        assert s_f[j] == pytest.approx(expected, abs=1e-12)
        assert f[j] == pytest.approx((alpha - 1.0) * s[j] + beta if active else 0.0, abs=1e-12)


def test_stuck_drift_intermittent() -> None:
    sched = FaultSchedule(
        [
            FaultSpec(target="z", kind="stuck", onset=1.0),
            FaultSpec(target="phi", kind="stuck", onset=1.0, value=0.2),
            FaultSpec(target="theta", kind="drift", onset=1.0, rate=0.05),
            FaultSpec(target="psi", kind="intermittent", onset=1.0, period=1.0, duty=0.25, beta=0.1),
        ]
    )
    y1 = np.array([1.0, 0.0, 0.0, 0.0])
    y2 = np.array([2.0, 0.5, 0.5, 0.5])
    out1, _ = sched.apply_sensor(1.0, y1)
    out2, _ = sched.apply_sensor(3.1, y2)
    assert out1[0] == 1.0 and out2[0] == 1.0  # held at the value seen at onset
    assert out2[1] == 0.2
    assert out2[2] == pytest.approx(0.5 + 0.05 * 2.1)
    assert out2[3] == pytest.approx(0.6)  # 3.1 s: phase 0.1 < duty
    out3, _ = sched.apply_sensor(3.5, y2)
    assert out3[3] == pytest.approx(0.5)  # phase 0.5 > duty: nominal
    sched.reset()
    out4, _ = sched.apply_sensor(2.0, y2)
    assert out4[0] == 2.0  # reset forgets the held value


def test_noise_is_seeded_and_has_sigma() -> None:
    spec = FaultSpec(target="phi", kind="noise", sigma=0.02)
    a = FaultSchedule([spec], seed=7)
    b = FaultSchedule([spec], seed=7)
    y = np.zeros(4)
    fa = np.array([a.apply_sensor(0.01 * k, y)[1][1] for k in range(20000)])
    fb = np.array([b.apply_sensor(0.01 * k, y)[1][1] for k in range(20000)])
    np.testing.assert_array_equal(fa, fb)
    assert abs(fa.std() / 0.02 - 1.0) < 0.03  # 20000 samples: std error of the std ~0.5 %
    assert abs(fa.mean()) < 4 * 0.02 / math.sqrt(20000)
    a.reset()
    np.testing.assert_array_equal(a.apply_sensor(0.0, y)[1][1], fa[0])
    c = FaultSchedule([spec], seed=8)
    assert c.apply_sensor(0.0, y)[1][1] != fa[0]


def test_rotor_faults_act_on_thrusts() -> None:
    sched = FaultSchedule(
        [
            FaultSpec(target="rotor1", kind="loss_of_effectiveness", effectiveness=0.7, onset=1.0),
            FaultSpec(target="rotor3", kind="rotor_off", onset=2.0),
        ]
    )
    f = np.full(4, 1.2)
    np.testing.assert_allclose(sched.apply_rotor(0.5, f)[0], f)
    np.testing.assert_allclose(sched.apply_rotor(1.5, f)[0], [0.84, 1.2, 1.2, 1.2])
    out, df = sched.apply_rotor(2.5, f)
    np.testing.assert_allclose(out, [0.84, 1.2, 0.0, 1.2])
    np.testing.assert_allclose(df, out - f)
    # rotor faults do not touch u or y
    np.testing.assert_array_equal(sched.apply_actuator(2.5, SIGNAL)[1], np.zeros(4))


def test_delay_carries_the_value_of_delay_seconds_earlier() -> None:
    """s_f(t) = s(t - d), with the history recorded from onset - d: the first delayed value is s(onset - d)."""
    dt, d = 0.01, 0.05
    sched = FaultSchedule([FaultSpec(target="theta", kind="delay", onset=1.0, end=2.0, delay=d)])
    t = np.arange(300) * dt
    s = np.sin(3.0 * t)
    out = np.array([sched.apply_sensor(tk, np.array([0.0, 0.0, sk, 0.0]))[0][2] for tk, sk in zip(t, s, strict=True)])
    on = (t >= 1.0 - 1e-9) & (t < 2.0 - 1e-9)
    np.testing.assert_array_equal(out[~on], s[~on])
    np.testing.assert_array_equal(out[on], s[np.nonzero(on)[0] - 5])
    sched.reset()  # forgets the history: restarted after the onset, it holds its first value until it has d of it
    first = sched.apply_sensor(1.5, np.array([0.0, 0.0, 0.7, 0.0]))[0][2]
    later = sched.apply_sensor(1.51, np.array([0.0, 0.0, 0.9, 0.0]))[0][2]
    assert first == 0.7 and later == 0.7


def test_delay_on_rotors_and_through_the_loop() -> None:
    """A delayed actuator channel in the closed loop: u_applied[k] = u[k - d / dt] from the onset on."""
    sched = FaultSchedule([FaultSpec(target="tau_phi", kind="delay", onset=0.5, delay=0.03)])
    ro = simulate(
        SimulationConfig(duration=1.5, faults=sched, observer=False, ftc=False),
        lambda t: np.array([1.0, 0.1 * np.sin(4.0 * t), 0.0, 0.0]),
    )
    k0 = 50
    assert np.ptp(ro.u[k0:, 1]) > 1e-3  # a varying command, so that the check below can fail
    np.testing.assert_array_equal(ro.u_applied[k0:, 1], ro.u[k0 - 3 : -3, 1])
    np.testing.assert_array_equal(ro.u_applied[:k0, 1], ro.u[:k0, 1])
    rotor = FaultSchedule([FaultSpec(target="rotor2", kind="delay", onset=0.0, delay=0.02)])
    f = [rotor.apply_rotor(0.01 * k, np.full(4, float(k)))[0][1] for k in range(5)]
    assert f == [0.0, 0.0, 0.0, 1.0, 2.0]


def test_faults_on_one_channel_compose_in_order() -> None:
    sched = FaultSchedule(
        [FaultSpec(target="T", alpha=0.5, beta=1.0), FaultSpec(target="T", kind="drift", rate=2.0, onset=0.0)]
    )
    s_f, _ = sched.apply_actuator(1.0, SIGNAL)
    assert s_f[0] == pytest.approx(0.5 * SIGNAL[0] + 1.0 + 2.0)


def test_wrong_signal_shape() -> None:
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        FaultSchedule([]).apply_actuator(0.0, np.zeros(3))


# ---------------------------------------------------------------------- presets (NOTES item 10)
def test_presets_registry() -> None:
    assert set(available_presets()) == {"paper-1", "paper-2", "paper-3"}
    with pytest.raises(ValueError, match="allowed"):
        preset("paper-4")
    for name in available_presets():
        sched = preset(name)
        assert sched.name == name
        assert all(isinstance(f, FaultSpec) and f.kind is FaultKind.BIAS_GAIN for f in sched.faults)
        assert preset(name).__class__ is FaultSchedule


def test_paper_scenarios_match_notes() -> None:
    beta = [2.0, 0.3, 0.15, 0.1]
    act = [Channel.T, Channel.TAU_PHI, Channel.TAU_THETA, Channel.TAU_PSI]
    s1 = preset("paper-1")
    assert [f.target for f in s1.faults] == act
    assert all(f.onset == 50.0 and f.alpha == 0.5 for f in s1.faults)
    assert [f.beta for f in s1.faults] == beta
    s2 = preset("paper-2")
    assert [f.onset for f in s2.faults] == [50.0, 60.0, 70.0, 80.0]
    assert all(f.alpha == 0.75 for f in s2.faults) and [f.beta for f in s2.faults] == beta
    s3 = preset("paper-3")
    assert s3.channels("actuator") == (Channel.T, Channel.TAU_PHI)
    assert s3.channels("sensor") == (Channel.THETA, Channel.PSI)
    assert [f.onset for f in s3.faults] == [50.0, 50.0, 60.0, 70.0]
    assert [f.beta for f in s3.faults] == [5.0, 0.3, 0.15, 0.01]
    assert all(f.alpha == 1.0 for f in s3.faults)
    shifted = preset("paper-2", time_shift=-45.0)
    assert shifted.onsets == (5.0, 15.0, 25.0, 35.0)


def test_scenario_1_thrust_fault_on_physical_thrust() -> None:
    """alpha acts on the total thrust T (not its deviation from m g): f_T = (alpha - 1) T + beta."""
    sched = preset("paper-1")
    u = np.array([4.59, 0.0, 0.0, 0.0])
    _, f = sched.apply_actuator(50.0, u)
    np.testing.assert_allclose(f, [-0.5 * 4.59 + 2.0, 0.3, 0.15, 0.1])
    _, f_before = sched.apply_actuator(49.99, u)
    np.testing.assert_array_equal(f_before, np.zeros(4))


@settings(max_examples=examples(50))
@given(
    st.lists(st.floats(0.1, 1.9), min_size=4, max_size=4),
    st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    st.lists(st.floats(0, 5), min_size=4, max_size=4),
    st.floats(0, 10),
)
def test_vectorised_bias_gain_path_matches_the_fault_model(alphas, betas, onsets, t):
    """s_f = alpha s + beta on every channel whose fault is active at t, s elsewhere (several faults at once)."""
    channels = ("T", "tau_phi", "tau_theta", "tau_psi")
    specs = [
        FaultSpec(target=c, onset=o, end=o + 2.0, alpha=a, beta=b)
        for c, a, b, o in zip(channels, alphas, betas, onsets, strict=True)
    ]
    schedule = FaultSchedule(specs)
    u = np.array([4.6, 0.01, -0.02, 0.003])
    u_f, f = schedule.apply_actuator(t, u)
    for i, spec in enumerate(specs):
        expected = spec.alpha * u[i] + spec.beta if spec.is_active(t) else u[i]
        assert u_f[i] == pytest.approx(expected)
        assert f[i] == pytest.approx(expected - u[i])


def _rich(seed: int) -> FaultSchedule:
    """A sensor schedule with every kind of fault state: a captured stuck value, a noise stream (drawn in blocks of
    256), a delay history and an intermittent bias."""
    return FaultSchedule(
        [
            FaultSpec(target="z", kind="stuck", onset=0.05),
            FaultSpec(target="phi", kind="noise", sigma=0.02),
            FaultSpec(target="theta", kind="delay", onset=0.2, delay=0.05),
            FaultSpec(target="psi", kind="intermittent", onset=0.1, period=0.3, duty=0.5, beta=0.1),
        ],
        seed=seed,
    )


def test_replacing_one_vehicles_faults_leaves_the_others_state_untouched() -> None:
    """FaultBank.set_schedules on vehicle 1: vehicles 0 and 2 carry on exactly as in a bank never touched (their
    held stuck value, the rest of their noise block and the next blocks, their delay history), and vehicle 1 flies
    its new schedule from a fresh state."""
    from quadsim.faults import FaultBank

    new = FaultSchedule(
        [FaultSpec(target="z", kind="bias_gain", beta=0.5), FaultSpec(target="phi", kind="noise", sigma=0.1)], seed=5
    )
    bank, twin = FaultBank([_rich(1), _rich(2), _rich(3)]), FaultBank([_rich(1), _rich(2), _rich(3)])
    fresh = FaultBank([new])
    rng = np.random.default_rng(0)
    switch = 150
    for k in range(600):  # past two noise blocks after the switch
        t, y = np.full(3, 0.01 * k), rng.normal(size=(3, 4))
        if k == switch:
            bank.set_schedules([1], [new])
        out, _ = bank.apply(ChannelGroup.SENSOR, t, y)
        ref, _ = twin.apply(ChannelGroup.SENSOR, t, y)
        np.testing.assert_array_equal(out[[0, 2]], ref[[0, 2]])
        if k >= switch:  # the new schedule from its own seed, as a bank of it alone flies it
            alone, _ = fresh.apply(ChannelGroup.SENSOR, t[:1], y[1:2])
            np.testing.assert_array_equal(out[1], alone[0])


@pytest.mark.parametrize(("onset", "period", "duty"), [(0.7, 0.4, 0.25), (0.35, 0.2, 0.6)])
def test_an_intermittent_fault_is_on_for_the_duty_of_each_period_from_its_onset(onset, period, duty) -> None:
    """Active exactly when t >= onset and ((t - onset) mod period) < duty * period (written out here, on a grid
    that does not start at a whole period)."""
    sched = FaultSchedule([FaultSpec(target="psi", kind="intermittent", onset=onset, period=period, duty=duty,
                                     beta=0.1)])  # fmt: skip
    for t in np.arange(0.0, 3.0, 0.013):
        on = t >= onset and ((t - onset) % period) < duty * period - 1e-6
        off = t < onset or ((t - onset) % period) > duty * period + 1e-6
        _, f = sched.apply_sensor(float(t), np.zeros(4))
        if on:
            assert f[3] == pytest.approx(0.1), t
        elif off:
            assert f[3] == 0.0, t


@pytest.mark.parametrize("order", ["gain_first", "drift_first"])
def test_faults_stacked_on_one_channel_compose_in_list_order(order) -> None:
    """A gain and a drift on T of one vehicle act one after the other in the schedule's order (at 2.5 s,
    s_f = 0.5 s + 0.5 or (s + 0.5) 0.5), each from its own onset; the other vehicle's T and this vehicle's other
    channels are untouched; f = s_f - s."""
    from quadsim.faults import FaultBank

    gain = FaultSpec(target="T", kind="bias_gain", alpha=0.5, onset=1.0)
    drift = FaultSpec(target="T", kind="drift", rate=1.0, onset=2.0)  # 1 N/s
    specs = [gain, drift] if order == "gain_first" else [drift, gain]
    bank = FaultBank([FaultSchedule(specs), FaultSchedule([])])
    u = np.array([[6.0, 0.1, -0.2, 0.3], [6.0, 0.1, -0.2, 0.3]])
    both = 0.5 * 6.0 + 0.5 if order == "gain_first" else (6.0 + 0.5) * 0.5
    for t, want in ((0.5, 6.0), (1.5, 3.0), (2.5, both)):
        out, f = bank.apply(ChannelGroup.ACTUATOR, np.full(2, t), u)
        assert out[0, 0] == pytest.approx(want, abs=1e-12) and f[0, 0] == pytest.approx(want - 6.0, abs=1e-12), t
        np.testing.assert_array_equal(out[0, 1:], u[0, 1:])
        np.testing.assert_array_equal(out[1], u[1])


def test_a_delay_fault_has_the_channel_from_onset_minus_delay() -> None:
    """A 0.3-s delay from 1.0 s on a ramp s(t) = t sampled every 10 ms: from the onset the channel carries
    s(t - 0.3), the history reaching back before the onset (the bank records from onset - delay on)."""
    from quadsim.faults import FaultBank

    bank = FaultBank([FaultSchedule([FaultSpec(target="z", kind="delay", onset=1.0, delay=0.3)])])
    for k in range(200):
        t = round(0.01 * k, 10)
        out, _ = bank.apply(ChannelGroup.SENSOR, np.array([t]), np.array([[t, 0.0, 0.0, 0.0]]))
        want = t if t < 1.0 else round(t - 0.3, 10)
        assert out[0, 0] == pytest.approx(want, abs=1e-9), t


def test_each_signal_carries_only_the_faults_of_its_group() -> None:
    """An actuator bias on T, a sensor bias on phi and a loss on rotor 3 of one vehicle (indices 0, 1, 2 of their
    signals): u gets only the first, y only the second, the rotor thrusts only the third."""
    from quadsim.faults import FaultBank

    bank = FaultBank([FaultSchedule([
        FaultSpec(target="T", kind="bias_gain", beta=1.0),
        FaultSpec(target="phi", kind="bias_gain", beta=0.25),
        FaultSpec(target="rotor3", kind="loss_of_effectiveness", effectiveness=0.5),
    ])])  # fmt: skip
    signal = np.full((1, 4), 2.0)
    for group, want in (
        (ChannelGroup.ACTUATOR, [3.0, 2.0, 2.0, 2.0]),
        (ChannelGroup.SENSOR, [2.0, 2.25, 2.0, 2.0]),
        (ChannelGroup.ROTOR, [2.0, 2.0, 1.0, 2.0]),
    ):
        out, f = bank.apply(group, np.array([1.0]), signal)
        np.testing.assert_array_equal(out[0], want)
        np.testing.assert_array_equal(f[0], np.array(want) - 2.0)
