"""Reference model of any :class:`~quadsim.physics.airframe.Airframe`: Newton-Euler for N rotors, without MuJoCo.

The generalisation of :mod:`quadsim.physics.reference` (the paper's quad) to N rotors and a full inertia tensor,
integrated with SciPy to check the MJCF of :mod:`quadsim.physics.airframe_model`. State
``x = [zeta (3), zeta_dot (3), q (4), omega (3)]``: world position (m) and velocity (m/s), attitude quaternion
(w, x, y, z) body to world (a quaternion, not Euler angles: no singularity at theta = +-pi/2), body rates (rad/s).
Input: the N rotor thrusts f (N), held constant over a segment.

    [T, tau] = B f                                             (Airframe.effectiveness)
    h        = I_r sum_i spin_i sqrt(f_i / kf_i)               (Airframe.net_rotor_momentum)
    zeta_ddot = -g e3 + (R(q) T e3 - A zeta_dot) / m           (10), (24)-(25)
    q_dot     = 1/2 q (x) (0, omega)
    omega_dot = I^-1 (tau - omega x (I omega + h e3) - Ar omega)   (12), NOTES erratum 2

For the paper's quad this is :func:`quadsim.physics.reference.newton_euler_rhs` (in quaternions).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.integrate import solve_ivp

from quadsim.physics.airframe import Airframe

__all__ = ["nrotor_rhs", "rotation_from_quat", "simulate_nrotor"]

_E3 = np.array([0.0, 0.0, 1.0])


def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3), body to world, of a quaternion (w, x, y, z) (normalised here)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def nrotor_rhs(
    t: float, x: np.ndarray, wrench: np.ndarray, momentum: float, airframe: Airframe, inertia_inv: np.ndarray
) -> np.ndarray:
    """dx/dt of the state x = [zeta, zeta_dot, q, omega] for a constant ``wrench`` [T, tau] (N, N m) and rotor
    momentum ``momentum`` h (N m s) about body z; ``inertia_inv`` is the inverse of the airframe's tensor."""
    zeta_dot, q, omega = x[3:6], x[6:10], x[10:13]
    inertia = airframe.inertia_matrix
    drag = np.asarray(airframe.linear_drag) * zeta_dot
    zeta_ddot = -airframe.g * _E3 + (rotation_from_quat(q) @ (wrench[0] * _E3) - drag) / airframe.mass
    w, qx, qy, qz = q
    p, qr, r = omega
    q_dot = 0.5 * np.array([-qx * p - qy * qr - qz * r, w * p + qy * r - qz * qr, w * qr + qz * p - qx * r,
                            w * r + qx * qr - qy * p])  # fmt: skip
    torque = wrench[1:] - np.cross(omega, inertia @ omega + momentum * _E3) - airframe.rotational_drag * omega
    return np.concatenate([zeta_dot, zeta_ddot, q_dot, inertia_inv @ torque])


def simulate_nrotor(
    airframe: Airframe,
    x0: np.ndarray,
    segment_thrusts: Sequence[np.ndarray] | np.ndarray,
    segment_duration: float,
    *,
    samples_per_segment: int = 1,
    gyroscopic: bool = True,
    rtol: float = 1e-12,
    atol: float = 1e-13,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the reference through piecewise-constant rotor thrusts (segments, N) with ``solve_ivp`` (DOP853).

    Returns ``(t, x)``: the times (s) at the end of each of ``samples_per_segment`` equal sub-intervals of every
    segment (plus t = 0) and the states there, (n, 13), quaternions normalised.
    """
    thrusts_all = np.asarray(segment_thrusts, dtype=float)
    if thrusts_all.ndim != 2 or thrusts_all.shape[1] != airframe.n_rotors:
        raise ValueError(f"segment_thrusts must be (segments, {airframe.n_rotors}), got {thrusts_all.shape}")
    inertia_inv = np.linalg.inv(airframe.inertia_matrix)
    times, states = [0.0], [np.asarray(x0, dtype=float)]
    t0 = 0.0
    for thrusts in thrusts_all:
        wrench = airframe.wrench(thrusts)
        momentum = float(airframe.net_rotor_momentum(thrusts)) if gyroscopic else 0.0
        t_eval = t0 + segment_duration * np.arange(1, samples_per_segment + 1) / samples_per_segment
        sol = solve_ivp(
            nrotor_rhs, (t0, t0 + segment_duration), states[-1], method="DOP853", t_eval=t_eval,
            args=(wrench, momentum, airframe, inertia_inv), rtol=rtol, atol=atol,
        )  # fmt: skip
        if not sol.success:
            raise RuntimeError(f"reference integration failed at t = {t0:g} s: {sol.message}")
        y = sol.y.T.copy()
        y[:, 6:10] /= np.linalg.norm(y[:, 6:10], axis=1, keepdims=True)
        times.extend(sol.t)
        states.extend(y)
        t0 += segment_duration
    return np.array(times), np.array(states)
