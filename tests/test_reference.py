"""The reference model: Newton-Euler against Lagrange, eq (14)-(15) and (19) checked independently."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.physics.reference import (
    body_torque,
    euler_accel_lagrange,
    euler_accel_newton_euler,
    euler_rate_matrix_inv_dot,
    inertia_matrix_J,
    newton_euler_rhs,
)
from quadsim.physics.rotations import (
    euler_from_quat,
    euler_rate_matrix,
    euler_rate_matrix_inv,
    quat_from_euler,
    quat_wxyz_to_xyzw,
    quat_xyzw_to_wxyz,
    rotation_matrix,
)
from quadsim.physics.validation import newton_euler_vs_lagrange


def _central_difference(fn, h=1e-6):
    """d fn / ds at s = 0 by a central difference (error ~ h^2, far below the tolerances used)."""
    return (fn(h) - fn(-h)) / (2 * h)


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        eta = np.array([*rng.uniform(-1.2, 1.2, 2), rng.uniform(-np.pi, np.pi)])
        yield eta, rng.uniform(-4, 4, 3), rng.uniform(-0.2, 0.2, 3), rng.uniform(-300, 300)


def test_newton_euler_and_lagrange_agree(params):
    """Eq (15) and eqs (19)-(22) give the same Euler-angle accelerations (drag and gyroscopic term included)."""
    assert newton_euler_vs_lagrange(200, seed=0, params=params) <= 1e-9
    assert newton_euler_vs_lagrange(200, seed=1, params=params.replace(Ixx=3e-3, Izz=9e-3)) <= 1e-9


def test_lagrange_form_without_the_w_transpose_correction_disagrees(params):
    """Erratum 5c matters: with tau_B in place of W^T tau (eq 21 as printed) the two forms part at a tilt."""
    eta, eta_dot, tau = np.array([0.4, 0.3, 0.1]), np.array([0.5, -0.2, 0.3]), np.array([0.02, -0.01, 0.005])
    J = inertia_matrix_J(eta, params)[0]
    ne = euler_accel_newton_euler(eta, eta_dot, tau, 0.0, params)
    la = euler_accel_lagrange(eta, eta_dot, tau, 0.0, params)
    W = euler_rate_matrix(eta)
    tau_total = body_torque(W @ eta_dot, tau, 0.0, params)
    misprinted = la + np.linalg.solve(J, tau_total - W.T @ tau_total)  # J^-1 (tau - C eta_dot) as printed
    assert np.max(np.abs(ne - la)) <= 1e-12
    assert np.max(np.abs(ne - misprinted)) > 1e-2


def test_inverse_rate_matrix_derivative_by_finite_differences():
    """The corrected dW^-1/dt (NOTES erratum 5) is the time derivative of W^-1(eta(t))."""
    for eta, eta_dot, _, _ in _states(50, seed=1):
        numeric = _central_difference(lambda s, e=eta, d=eta_dot: euler_rate_matrix_inv(e + d * s))
        np.testing.assert_allclose(euler_rate_matrix_inv_dot(eta, eta_dot), numeric, rtol=1e-7, atol=1e-8)


def test_J_is_Wt_I_W_and_its_derivatives(params):
    for eta, _, _, _ in _states(50, seed=2):
        J, dJ_dphi, dJ_dtheta = inertia_matrix_J(eta, params)
        W = euler_rate_matrix(eta)
        np.testing.assert_allclose(J, W.T @ np.diag(params.inertia) @ W, atol=1e-15)
        for axis, dJ in ((0, dJ_dphi), (1, dJ_dtheta)):
            step = np.eye(3)[axis]
            numeric = _central_difference(lambda s, e=eta, step=step: inertia_matrix_J(e + step * s, params)[0])
            np.testing.assert_allclose(dJ, numeric, rtol=1e-7, atol=1e-11)


def test_rate_matrices_are_inverse_and_rotation_is_eq5():
    for eta, _, _, _ in _states(50, seed=3):
        np.testing.assert_allclose(euler_rate_matrix(eta) @ euler_rate_matrix_inv(eta), np.eye(3), atol=1e-12)
        phi, theta, psi = eta
        rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
        ry = np.array([[np.cos(theta), 0, np.sin(theta)], [0, 1, 0], [-np.sin(theta), 0, np.cos(theta)]])
        rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
        np.testing.assert_allclose(rotation_matrix(eta), rz @ ry @ rx, atol=1e-15)
        np.testing.assert_allclose(euler_from_quat(quat_from_euler(eta)), eta, atol=1e-12)


def test_closed_form_euler_matches_scipy():
    from scipy.spatial.transform import Rotation

    q = np.random.default_rng(0).standard_normal((500, 4))  # uniform on SO(3): normalised Gaussian quaternions
    quats = Rotation.from_quat(q / np.linalg.norm(q, axis=1, keepdims=True))
    ours = euler_from_quat(quat_xyzw_to_wxyz(quats.as_quat()))
    reference = quats.as_euler("ZYX")[:, ::-1]
    np.testing.assert_allclose(ours, reference, atol=1e-9)


def test_quaternion_order_conversion():
    q_wxyz = np.array([0.9, 0.1, -0.3, 0.3])
    np.testing.assert_array_equal(quat_wxyz_to_xyzw(q_wxyz), [0.1, -0.3, 0.3, 0.9])
    np.testing.assert_array_equal(quat_xyzw_to_wxyz(quat_wxyz_to_xyzw(q_wxyz)), q_wxyz)
    # A pure rotation about world z by psi has MuJoCo quaternion (cos psi/2, 0, 0, sin psi/2).
    np.testing.assert_allclose(quat_from_euler([0, 0, 0.8]), [np.cos(0.4), 0, 0, np.sin(0.4)], atol=1e-15)


def test_rhs_hover_is_equilibrium_and_drag_opposes_velocity(params):
    x = np.zeros(12)
    u = np.array([params.hover_thrust, 0, 0, 0])
    np.testing.assert_allclose(newton_euler_rhs(0.0, x, u, 0.0, params), 0.0, atol=1e-15)
    x[3:6] = [1.0, -2.0, 0.5]
    x[9:12] = [0.3, 0.0, 0.0]
    dx = newton_euler_rhs(0.0, x, u, 0.0, params)
    np.testing.assert_allclose(dx[3:6], -np.array(params.translational_drag) * x[3:6] / params.m, atol=1e-15)
    assert dx[9] == pytest.approx(-params.Ar * 0.3 / params.Ixx)


def test_wrap_angle_is_congruent_and_in_range():
    from quadsim.physics.rotations import wrap_angle

    angles = np.linspace(-20, 20, 401)
    wrapped = wrap_angle(angles)
    assert np.all((wrapped >= -np.pi) & (wrapped < np.pi))
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)
    assert wrap_angle(0.3) == pytest.approx(0.3)
