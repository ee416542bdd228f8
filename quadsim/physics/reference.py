"""Reference model: the paper's equations of motion in NumPy/SciPy, independent of MuJoCo.

State ``x = [zeta (3), zeta_dot (3), eta (3), omega (3)]``: world position (m) and velocity (m/s), ZYX Euler
angles (rad) and body rates (p, q, r) (rad/s). Input: the four rotor thrusts f_i (N), through eq (8) and
Omega_Gamma = w1 - w2 + w3 - w4 with w_i = sqrt(f_i / k).

Newton-Euler form (what :func:`newton_euler_rhs` integrates):

    zeta_ddot = -g e3 + R(eta) T_B / m - A zeta_dot / m                          (10), (24), (25)
    omega_dot = I^-1 (-omega x I omega - I_r omega x e3 Omega_Gamma - Ar omega + tau_B)   (12) + NOTES erratum 2
    eta_dot   = W_eta^-1 omega                                                    (14)

Integrating body rates avoids the misprinted dW_eta^-1/dt (NOTES erratum 5); the Euler-angle accelerations of
eq (15) are still available (:func:`euler_accel_newton_euler`, with the corrected matrix of
:func:`euler_rate_matrix_inv_dot`).

Lagrangian form (16)-(22) (:func:`euler_accel_lagrange`) as an independent cross-check of the rotational part:

    J(eta) = W_eta^T I W_eta                                                       (19)
    J eta_ddot + C(eta, eta_dot) eta_dot = W_eta^T tau_total                       (21), (22), NOTES erratum 5c
    C eta_dot = J_dot eta_dot - 1/2 d/d eta (eta_dot^T J eta_dot)

where tau_total = tau_B - I_r omega x e3 Omega_Gamma - Ar omega is the body torque (generalised forces for the
Euler coordinates are W_eta^T tau, which the paper's eq (21) omits; exact only at phi = theta = 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.integrate import solve_ivp

from quadsim.physics.mixer import Mixer
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import euler_rate_matrix, euler_rate_matrix_inv, rotation_matrix

__all__ = [
    "body_rate_derivative",
    "body_torque",
    "euler_accel_lagrange",
    "euler_accel_newton_euler",
    "euler_rate_matrix_inv_dot",
    "inertia_matrix_J",
    "newton_euler_rhs",
    "simulate_reference",
]

_E3 = np.array([0.0, 0.0, 1.0])


def body_torque(omega: np.ndarray, tau_b: np.ndarray, omega_gamma: float, params: QuadParams) -> np.ndarray:
    """Total body torque (N m): rotor torques tau_B, gyroscopic -I_r omega x e3 Omega_Gamma, drag -Ar omega."""
    return tau_b - params.Ir * omega_gamma * np.cross(omega, _E3) - params.Ar * omega


def body_rate_derivative(omega: np.ndarray, tau_b: np.ndarray, omega_gamma: float, params: QuadParams) -> np.ndarray:
    """omega_dot (rad/s^2) of eq (12) with rotational drag."""
    inertia = np.array(params.inertia)
    return (body_torque(omega, tau_b, omega_gamma, params) - np.cross(omega, inertia * omega)) / inertia


def newton_euler_rhs(t: float, x: np.ndarray, u: np.ndarray, omega_gamma: float, params: QuadParams) -> np.ndarray:
    """dx/dt of the reference state x = [zeta, zeta_dot, eta, omega].

    ``u = [T, tau_phi, tau_theta, tau_psi]`` (N, N m) and ``omega_gamma`` (rad/s) are held constant.
    """
    zeta_dot, eta, omega = x[3:6], x[6:9], x[9:12]
    drag = np.array(params.translational_drag) * zeta_dot
    zeta_ddot = -params.g * _E3 + (rotation_matrix(eta) @ (u[0] * _E3) - drag) / params.m
    eta_dot = euler_rate_matrix_inv(eta) @ omega
    omega_dot = body_rate_derivative(omega, u[1:], omega_gamma, params)
    return np.concatenate([zeta_dot, zeta_ddot, eta_dot, omega_dot])


def euler_rate_matrix_inv_dot(eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """d/dt W_eta^{-1} (eq 15), with entries (1,3) and (3,2) corrected (NOTES erratum 5)."""
    phi, theta, _ = eta
    dphi, dtheta, _ = eta_dot
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st, tt = np.cos(theta), np.sin(theta), np.tan(theta)
    return np.array(
        [
            [0.0, dphi * cf * tt + dtheta * sf / ct**2, -dphi * sf * tt + dtheta * cf / ct**2],
            [0.0, -dphi * sf, -dphi * cf],
            [0.0, dphi * cf / ct + dtheta * sf * st / ct**2, -dphi * sf / ct + dtheta * cf * st / ct**2],
        ]
    )


def euler_accel_newton_euler(
    eta: np.ndarray, eta_dot: np.ndarray, tau_b: np.ndarray, omega_gamma: float, params: QuadParams
) -> np.ndarray:
    """eta_ddot = d/dt(W^-1) omega + W^-1 omega_dot, eq (15), with omega = W eta_dot."""
    omega = euler_rate_matrix(eta) @ eta_dot
    omega_dot = body_rate_derivative(omega, tau_b, omega_gamma, params)
    return euler_rate_matrix_inv_dot(eta, eta_dot) @ omega + euler_rate_matrix_inv(eta) @ omega_dot


def inertia_matrix_J(eta: np.ndarray, params: QuadParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """J(eta) of eq (19) and its partial derivatives dJ/dphi, dJ/dtheta (J does not depend on psi)."""
    phi, theta, _ = eta
    Ixx, Iyy, Izz = params.inertia
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    xi1 = (Iyy - Izz) * cf * sf * ct
    xi2 = Ixx * st**2 + Iyy * sf**2 * ct**2 + Izz * cf**2 * ct**2
    J = np.array(
        [
            [Ixx, 0.0, -Ixx * st],
            [0.0, Iyy * cf**2 + Izz * sf**2, xi1],
            [-Ixx * st, xi1, xi2],
        ]
    )
    c2f, s2f = np.cos(2 * phi), np.sin(2 * phi)
    dxi1_dphi = (Iyy - Izz) * c2f * ct
    dxi2_dphi = (Iyy - Izz) * s2f * ct**2
    dJ_dphi = np.array(
        [
            [0.0, 0.0, 0.0],
            [0.0, (Izz - Iyy) * s2f, dxi1_dphi],
            [0.0, dxi1_dphi, dxi2_dphi],
        ]
    )
    dxi1_dtheta = -(Iyy - Izz) * cf * sf * st
    dxi2_dtheta = 2 * st * ct * (Ixx - Iyy * sf**2 - Izz * cf**2)
    dJ_dtheta = np.array(
        [
            [0.0, 0.0, -Ixx * ct],
            [0.0, 0.0, dxi1_dtheta],
            [-Ixx * ct, dxi1_dtheta, dxi2_dtheta],
        ]
    )
    return J, dJ_dphi, dJ_dtheta


def euler_accel_lagrange(
    eta: np.ndarray, eta_dot: np.ndarray, tau_b: np.ndarray, omega_gamma: float, params: QuadParams
) -> np.ndarray:
    """eta_ddot = J^-1 (W^T tau_total - C(eta, eta_dot) eta_dot), eqs (19)-(22) with NOTES erratum 5c."""
    J, dJ_dphi, dJ_dtheta = inertia_matrix_J(eta, params)
    J_dot = dJ_dphi * eta_dot[0] + dJ_dtheta * eta_dot[1]
    grad_energy = 0.5 * np.array([eta_dot @ dJ_dphi @ eta_dot, eta_dot @ dJ_dtheta @ eta_dot, 0.0])
    coriolis = J_dot @ eta_dot - grad_energy
    W = euler_rate_matrix(eta)
    tau_total = body_torque(W @ eta_dot, tau_b, omega_gamma, params)
    return np.linalg.solve(J, W.T @ tau_total - coriolis)


def simulate_reference(
    x0: np.ndarray,
    segment_thrusts: Sequence[np.ndarray] | np.ndarray,
    segment_duration: float,
    params: QuadParams,
    *,
    samples_per_segment: int = 1,
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the Newton-Euler reference through piecewise-constant rotor thrusts with ``solve_ivp`` (DOP853).

    Returns ``(t, x)``: the times (s) at the end of each of ``samples_per_segment`` equal sub-intervals of every
    segment (plus t = 0) and the states there, shape (n, 12).
    """
    times = [0.0]
    states = [np.asarray(x0, dtype=float)]
    t0 = 0.0
    mixer = Mixer(params)
    for thrusts in np.asarray(segment_thrusts, dtype=float):
        u, omega_gamma = mixer.wrench(thrusts), float(mixer.omega_gamma(thrusts))
        t_eval = t0 + segment_duration * np.arange(1, samples_per_segment + 1) / samples_per_segment
        sol = solve_ivp(
            newton_euler_rhs,
            (t0, t0 + segment_duration),
            states[-1],
            method="DOP853",
            t_eval=t_eval,
            args=(u, omega_gamma, params),
            rtol=rtol,
            atol=atol,
        )
        if not sol.success:
            raise RuntimeError(f"reference integration failed at t = {t0:g} s: {sol.message}")
        times.extend(sol.t)
        states.extend(sol.y.T)
        t0 = t0 + segment_duration
    return np.array(times), np.array(states)
