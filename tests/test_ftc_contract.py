"""The compensator's contract at its edges (mutants that tests/test_ftc.py let through, ``make mutate``): the
shape check of f_hat on both sides, the pass-through when disabled with sensor channels, and the slice shortcut
of its channel indices."""

from __future__ import annotations

import control
import numpy as np
import pytest

from quadsim.agents.ftc import FaultTolerantCompensator, basic_index
from quadsim.control.augmented import augment
from quadsim.physics.linear_model import DiscreteLinearModel, linear_model

PLANT = linear_model(dt=0.01)


def _stable_system(**channels):
    K0, _, _ = control.dlqr(PLANT.A, PLANT.B, np.eye(8), np.eye(4))
    stable = DiscreteLinearModel(A=PLANT.A - PLANT.B @ K0, B=PLANT.B, C=PLANT.C, dt=PLANT.dt, u_trim=PLANT.u_trim)
    return augment(stable, **channels)


@pytest.mark.parametrize("width", [1, 2, 4])  # the system has three channels: fewer and more are both refused
def test_f_hat_of_the_wrong_width_is_refused_on_both_sides(width):
    ftc = FaultTolerantCompensator(_stable_system(actuator_channels=["T"], sensor_channels=["theta", "psi"]))
    with pytest.raises(ValueError, match=r"f_hat must have shape \(3,\)"):
        ftc.input(np.zeros(4), np.zeros(width))
    with pytest.raises(ValueError, match=r"f_hat must have shape \(3,\)"):
        ftc.output(np.zeros(4), np.zeros(width))


def test_disabled_compensator_passes_both_sides_through():
    ftc = FaultTolerantCompensator(
        _stable_system(actuator_channels=["T"], sensor_channels=["theta", "psi"]), enabled=False
    )
    f_hat = np.array([0.5, 0.15, 0.01])
    y_f, u_cmd = np.array([1.0, 0.0, 0.15, 0.01]), np.array([4.6, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(ftc.output(y_f, f_hat), y_f)
    np.testing.assert_array_equal(ftc.input(u_cmd, f_hat), u_cmd)


def test_basic_index_is_a_slice_only_for_a_consecutive_run():
    assert basic_index(np.array([2, 3, 4])) == slice(2, 5)
    assert basic_index(np.array([0, 1, 2, 3])) == slice(0, 4)
    np.testing.assert_array_equal(basic_index(np.array([1, 3])), [1, 3])
    assert len(basic_index(np.array([], dtype=int))) == 0
    values = np.arange(10.0)
    for index in ([2, 3, 4], [5], [1, 3, 4]):
        np.testing.assert_array_equal(values[basic_index(np.array(index))], values[index])


def test_a_batch_of_vehicles_is_compensated_row_by_row():
    ftc = FaultTolerantCompensator(_stable_system(actuator_channels=["T"], sensor_channels=["theta", "psi"]))
    f_hat = np.array([[0.5, 0.15, 0.01], [-0.5, 0.0, 0.2]])
    u_cmd, y_f = np.tile([4.6, 0.0, 0.0, 0.0], (2, 1)), np.tile([1.0, 0.0, 0.15, 0.01], (2, 1))
    np.testing.assert_allclose(ftc.input(u_cmd, f_hat), [[4.1, 0, 0, 0], [5.1, 0, 0, 0]])
    np.testing.assert_allclose(ftc.output(y_f, f_hat), [[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.15, -0.19]], atol=1e-15)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        ftc.input(u_cmd, f_hat[:, :2])
