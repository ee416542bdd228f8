"""Attitude conventions, in one place.

* Euler angles eta = (phi, theta, psi), ZYX order: R_{B->E} = Rz(psi) Ry(theta) Rx(phi), eqs (4)-(5).
  In scipy's notation this is the intrinsic sequence ``"ZYX"`` with angles (psi, theta, phi).
* MuJoCo quaternions are scalar first (w, x, y, z); scipy and Rerun use scalar last (x, y, z, w).
  Every conversion between the two goes through :func:`quat_wxyz_to_xyzw` / :func:`quat_xyzw_to_wxyz`.
* W_eta maps Euler rates to body rates, theta_body = W_eta eta_dot, eq (14).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from quadsim import kernels

__all__ = [
    "attitude_error",
    "euler_from_quat",
    "euler_rate_matrix",
    "euler_rate_matrix_inv",
    "quat_from_euler",
    "quat_wxyz_to_xyzw",
    "quat_xyzw_to_wxyz",
    "rotation_matrix",
    "wrap_angle",
]


#: pi and 2 pi as 0-d float64 arrays, for :func:`wrap_angle` on float64 arrays (the same arithmetic as with the
#: Python floats, which NumPy 2 takes more slowly: about 0.3 us per ufunc call, in the control loop).
_PI, _TWO_PI = np.array(math.pi), np.array(2 * math.pi)


def wrap_angle(angle):
    """Angle(s) (rad) wrapped to [-pi, pi): floats or arrays."""
    if isinstance(angle, np.ndarray) and angle.dtype == np.float64:
        return (angle + _PI) % _TWO_PI - _PI
    return (angle + math.pi) % (2 * math.pi) - math.pi


def quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo (w, x, y, z) -> scipy/Rerun (x, y, z, w)."""
    return np.roll(np.asarray(q, dtype=float), -1, axis=-1)


def quat_xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """scipy/Rerun (x, y, z, w) -> MuJoCo (w, x, y, z)."""
    return np.roll(np.asarray(q, dtype=float), 1, axis=-1)


def euler_from_quat(q_wxyz: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """ZYX Euler angles (phi, theta, psi) (rad) of MuJoCo quaternions (..., 4) (unit norm assumed).

    Closed form of R = Rz(psi) Ry(theta) Rx(phi) (eq 5) in the quaternion's entries::

        phi   = atan2(2 (w x + y z), 1 - 2 (x^2 + y^2))
        theta = asin(clip(2 (w y - z x), -1, 1))
        psi   = atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))

    It runs in the control loop, where scipy's Rotation costs about 20 times more per call; tests check it against
    scipy. ``out`` (shape (..., 3), optional) receives the angles of an array of quaternions (the loop writes them
    straight into its measurement).
    """
    q = np.asarray(q_wxyz, dtype=float)
    if q.shape == (4,):  # one quaternion: plain floats are several times faster
        w, x, y, z = q.tolist()
        angles = np.array(
            [
                math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
                math.asin(min(1.0, max(-1.0, 2.0 * (w * y - z * x)))),
                math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
            ]
        )
        if out is None:
            return angles
        out[...] = angles
        return out
    # The same products, sums and libm calls as the formulas above, compiled over the rows (tests/test_kernels.py:
    # the bits of NumPy's arctan2 and arcsin); NumPy's per-call overhead, not the arithmetic, cost at a few rows.
    if out is None:
        out = np.empty((*q.shape[:-1], 3))
    if q.ndim == 2 and out.ndim == 2:
        kernels.euler_from_quat(q, out)
        return out
    rows = np.empty((math.prod(q.shape[:-1]), 3))
    kernels.euler_from_quat(q.reshape(-1, 4), rows)
    out[...] = rows.reshape(out.shape)
    return out


def quat_from_euler(eta: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of ZYX Euler angles (phi, theta, psi) (rad)."""
    eta = np.asarray(eta, dtype=float)
    return quat_xyzw_to_wxyz(Rotation.from_euler("ZYX", eta[..., ::-1]).as_quat())


def rotation_matrix(eta: np.ndarray) -> np.ndarray:
    """R_{B->E} = Rz(psi) Ry(theta) Rx(phi), eq (5)."""
    phi, theta, psi = eta
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.array(
        [
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


def euler_rate_matrix(eta: np.ndarray) -> np.ndarray:
    """W_eta of eq (14): body rates (p, q, r) = W_eta @ (phi_dot, theta_dot, psi_dot)."""
    phi, theta, _ = eta
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])


def euler_rate_matrix_inv(eta: np.ndarray) -> np.ndarray:
    """W_eta^{-1} of eq (14): Euler rates = W_eta^{-1} @ (p, q, r). Singular at theta = +-pi/2."""
    phi, theta, _ = eta
    cf, sf = np.cos(phi), np.sin(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def attitude_error(q1_wxyz: np.ndarray, q2_wxyz: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between two attitudes (geodesic distance), free of Euler wrapping."""
    r1 = Rotation.from_quat(quat_wxyz_to_xyzw(q1_wxyz))
    r2 = Rotation.from_quat(quat_wxyz_to_xyzw(q2_wxyz))
    return (r1.inv() * r2).magnitude()
