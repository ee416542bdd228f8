"""The fault-augmented system (29)-(31), erratum 4, and the estimability checks of §III-IV."""

from __future__ import annotations

import itertools

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.control.augmented import FaultObservabilityError, augment
from quadsim.faults import Channel, preset
from quadsim.physics.linear_model import DiscreteLinearModel, linear_model

from hypothesis_profiles import examples

ACT = ["T", "tau_phi", "tau_theta", "tau_psi"]
SEN = ["z", "phi", "theta", "psi"]
PLANT = linear_model()


def stable_plant() -> DiscreteLinearModel:
    """The sub-model closed by a state feedback (no eigenvalue at 1): sensor biases become estimable."""
    K, _, _ = control.dlqr(PLANT.A, PLANT.B, np.eye(8), np.eye(4))
    return DiscreteLinearModel(A=PLANT.A - PLANT.B @ K, B=PLANT.B, C=PLANT.C, dt=PLANT.dt, u_trim=PLANT.u_trim)


def test_blocks_of_eq30_with_erratum4() -> None:
    sys = augment(stable_plant(), actuator_channels=["T", "tau_phi"], sensor_channels=["theta", "psi"], filter_gain=0.3)
    n, p = 8, 4
    M = 0.3 * np.eye(p)
    np.testing.assert_array_equal(sys.A_o[:n, :n], sys.plant.A)
    np.testing.assert_array_equal(sys.A_o[:n, n:], np.zeros((n, p)))
    np.testing.assert_allclose(sys.A_o[n:, :n], M @ sys.plant.C)
    np.testing.assert_allclose(sys.A_o[n:, n:], np.eye(p) - M)  # erratum 4: I - M, not -M
    np.testing.assert_array_equal(sys.B_o[n:], np.zeros((p, 4)))
    np.testing.assert_allclose(sys.E_o[:n, :2], sys.plant.B[:, [0, 1]])  # F_a = columns of B
    np.testing.assert_allclose(sys.E_o[n:, 2:], M @ np.eye(p)[:, [2, 3]])  # M F_s, F_s = columns of I
    np.testing.assert_array_equal(sys.C_o, np.hstack([np.zeros((p, n)), np.eye(p)]))
    # (31): A_bar = [[A_a, E_a], [0, I_r]], C_bar = [C_a, 0]
    r = 4
    np.testing.assert_array_equal(sys.A_bar[-r:, -r:], np.eye(r))
    np.testing.assert_array_equal(sys.A_bar[-r:, :-r], np.zeros((r, n + p)))
    np.testing.assert_array_equal(sys.A_bar[: n + p, -r:], sys.E_o)
    np.testing.assert_array_equal(sys.C_bar, np.hstack([sys.C_o, np.zeros((p, r))]))
    assert sys.channels == (Channel.T, Channel.TAU_PHI, Channel.THETA, Channel.PSI)


@pytest.mark.parametrize("m", [0.1, 0.5, 1.5])
def test_filter_has_unit_dc_gain(m: float) -> None:
    """PIObserver's own output filter (eq 29 with erratum 4), z_{k+1} = (I - M) z_k + M y_k, follows a constant y
    exactly (the printed M(y - z) would settle at y M / (1 + M), not y); its first step is that formula."""
    from quadsim.agents.pi_observer import PIObserver, design_pi_observer

    plant = stable_plant()
    sys = augment(plant, sensor_channels=["z", "psi"], filter_gain=m)
    observer = PIObserver(design_pi_observer(sys))
    z0 = observer._z.copy()  # the filter at rest: C x0 = 0
    np.testing.assert_array_equal(z0, np.zeros(4))
    u, y = np.asarray(plant.u_trim, dtype=float), np.array([1.0, -0.2, 0.3, 0.05])
    observer.update(u, y)
    np.testing.assert_allclose(observer._z, (1 - m) * z0 + m * y, rtol=1e-12)
    for _ in range(400):
        observer.update(u, y)
    np.testing.assert_allclose(observer._z, y, atol=1e-9)


def test_actuator_only_uses_eq32() -> None:
    sys = augment(PLANT, actuator_channels=ACT)
    assert not sys.has_filter
    np.testing.assert_array_equal(sys.A_o, PLANT.A)
    np.testing.assert_array_equal(sys.E_o, PLANT.B)
    assert augment(PLANT, actuator_channels=ACT, use_filter=True).has_filter


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_every_actuator_subset_is_estimable(k: int) -> None:
    for subset in itertools.combinations(ACT, k):
        sys = augment(PLANT, actuator_channels=subset)
        n, r = sys.n, sys.r
        rosen = np.block([[sys.A_o - np.eye(n), sys.E_o], [sys.C_o, np.zeros((4, r))]])
        assert np.linalg.matrix_rank(rosen) == n + r
        assert np.linalg.matrix_rank(control.obsv(sys.A_bar, sys.C_bar)) == n + r


@pytest.mark.parametrize("channel", SEN)
def test_sensor_faults_on_integrating_outputs_are_rejected(channel: str) -> None:
    """z, phi, theta, psi are integrals of the velocities: a constant sensor bias is indistinguishable from a
    constant offset of the state, so rank [[A - I, E], [C, 0]] < n + r. The error names the channel."""
    with pytest.raises(FaultObservabilityError, match=rf"\['{channel}'\].*rank") as info:
        augment(PLANT, sensor_channels=[channel])
    assert info.value.channels == (Channel(channel),)


def test_paper3_sensor_channels_named() -> None:
    sched = preset("paper-3")
    with pytest.raises(FaultObservabilityError) as info:
        augment(PLANT, actuator_channels=sched.channels("actuator"), sensor_channels=sched.channels("sensor"))
    assert set(info.value.channels) == {Channel.THETA, Channel.PSI}
    augment(PLANT, actuator_channels=sched.channels("actuator"))  # the actuator part alone is fine


def test_sensor_faults_estimable_on_stable_plant() -> None:
    plant = stable_plant()
    sys = augment(plant, sensor_channels=SEN)
    assert sys.r == 4 and sys.has_filter


def test_actuator_and_sensor_on_one_axis_names_both() -> None:
    with pytest.raises(FaultObservabilityError) as info:
        augment(stable_plant(), actuator_channels=["T", "tau_psi"], sensor_channels=["z"])
    assert set(info.value.channels) == {Channel.T, Channel.Z}
    assert "'T'" in str(info.value) and "'z'" in str(info.value)


def test_more_faults_than_outputs() -> None:
    with pytest.raises(FaultObservabilityError, match=r"r = 5 .* p = 4"):
        augment(stable_plant(), actuator_channels=ACT, sensor_channels=["z"])


def test_invalid_arguments() -> None:
    with pytest.raises(ValueError, match=r"actuator_channels.*sensor channel"):
        augment(PLANT, actuator_channels=["z"])
    with pytest.raises(ValueError, match="sensor_channels: unknown channel"):
        augment(PLANT, sensor_channels=["altitude"])
    with pytest.raises(ValueError, match="listed twice"):
        augment(PLANT, actuator_channels=["T", "T"])
    with pytest.raises(ValueError, match="filter_gain"):
        augment(stable_plant(), sensor_channels=["z"], filter_gain=2.5)
    with pytest.raises(ValueError, match="use_filter"):
        augment(stable_plant(), sensor_channels=["z"], use_filter=False)


@settings(max_examples=examples(40))
@given(
    act=st.lists(st.sampled_from(ACT), unique=True, max_size=4),
    sen=st.lists(st.sampled_from(SEN), unique=True, max_size=4),
)
def test_checks_agree_with_the_rank_conditions(act: list[str], sen: list[str]) -> None:
    """On the stable plant: augment succeeds exactly when r <= p, the Rosenbrock rank is n + r and the pair is
    observable; otherwise it raises with channels drawn from the requested ones."""
    plant = stable_plant()
    r = len(act) + len(sen)
    if r == 0:
        return
    axes_a = {ACT.index(a) for a in act}
    axes_s = {SEN.index(s) for s in sen}
    # decoupled axes with one output each: estimable iff no axis carries two faults
    expected = r <= 4 and not (axes_a & axes_s)
    try:
        sys = augment(plant, actuator_channels=act, sensor_channels=sen)
    except FaultObservabilityError as err:
        assert not expected
        assert err.channels and set(err.channels) <= {Channel(c) for c in act + sen}
    else:
        assert expected
        n = sys.n
        rosen = np.block([[sys.A_o - np.eye(n), sys.E_o], [sys.C_o, np.zeros((4, r))]])
        assert np.linalg.matrix_rank(rosen) == n + r
        assert np.linalg.matrix_rank(control.obsv(sys.A_bar, sys.C_bar)) == n + r  # the pair is observable
