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


def _h_infinity(design) -> tuple[float, float]:
    """(sup over the unit circle of sigma_max H, the frequency of it) of the fault-estimate transfer, from its
    state-space form H(z) = -[0 I] (zI - Phi)^-1 (Phi - I) I_bar (the module's (z - 1) form rewritten), on a grid
    eight times finer than fault_estimate_gain's and refined by a bounded scalar search around the grid's best."""
    from scipy.optimize import minimize_scalar

    phi = design.error_matrix
    n_o, r = design.system.n, design.system.r
    i_bar = np.vstack([np.zeros((n_o, r)), np.eye(r)])
    b = (phi - np.eye(len(phi))) @ i_bar

    def sigma(w: float) -> float:
        h = -np.linalg.solve(np.exp(1j * w) * np.eye(len(phi)) - phi, b)[n_o:]
        return float(np.linalg.svd(h, compute_uv=False)[0])

    grid = np.linspace(0.0, np.pi, 4097)
    values = np.array([sigma(w) for w in grid])
    k = int(np.argmax(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    best = minimize_scalar(lambda w: -sigma(w), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    return max(values[k], -best.fun), float(best.x)


@pytest.mark.parametrize("method", ["place", "lqr"])
def test_fault_estimate_gain_is_the_h_infinity_norm_and_sets_the_alpha_range(method):
    """||H||_inf of f -> f_hat on 512 frequencies agrees with an independent computation (another formula of H, a
    finer grid, a refined peak) to 1e-3 and never exceeds it; the small-gain range is (max(0, 1 - 1/g), 1 + 1/g)."""
    from quadsim.agents.ftc import fault_estimate_gain, guaranteed_alpha_range
    from quadsim.agents.pi_observer import design_pi_observer

    system = augment(PLANT, actuator_channels=["T", "tau_phi", "tau_theta", "tau_psi"])
    design = design_pi_observer(system, method=method)
    gain = fault_estimate_gain(design)
    true, _ = _h_infinity(design)
    assert true * (1 - 1e-3) <= gain <= true * (1 + 1e-12)
    lo, hi = guaranteed_alpha_range(design)
    assert lo == pytest.approx(max(0.0, 1.0 - 1.0 / gain), abs=0, rel=1e-15)
    assert hi == pytest.approx(1.0 + 1.0 / gain, abs=0, rel=1e-15)
    assert 0.0 <= lo < 1.0 < hi
