"""Feedback linearisation, eq (27) with gravity (NOTES erratum 3).

The controllers of every channel (PID, or a learned policy) output a *virtual acceleration*
v = [v_z (m/s^2), v_phi, v_theta, v_psi (rad/s^2)]; eq (27) turns it into the generalised input

    T         = m (g + v_z) / (cos phi cos theta)      (the printed form drops g)
    tau_phi   = Ixx v_phi
    tau_theta = Iyy v_theta
    tau_psi   = Izz v_psi

so that, about hover and with the drag of the linear model, each channel behaves as
``s_ddot = -(A_s / I_s) s_dot + v_s`` (A_s = Az, Ar; I_s = m, Ixx, Iyy, Izz).

A vehicle whose inertia tensor J has products of inertia (an :class:`~quadsim.physics.airframe.Airframe` may) couples
the axes at first order through J: :func:`coupled_torques` gives its torques from Euler's equation,

    tau = J v_eta + omega x (J omega)

(omega the body rates, rad/s), so that J omega_dot = J v_eta + (the drag). With a diagonal J the printed eq (27)
applies (its omega x J omega is second order about hover and the paper leaves it out): every preset's inertia is
diagonal and flies eq (27) as printed.
"""

from __future__ import annotations

import numpy as np

from quadsim import kernels
from quadsim.physics.params import ParamsStack, QuadParams

__all__ = ["MIN_TILT_COSINE", "channel_damping", "coupled_torques", "generalised_input"]

#: cos(phi) cos(theta) below this (tilt beyond about 84 deg) is clamped so T stays finite; the caller sees it
#: through the saturation report of the mixer, which then clips the rotor thrusts.
MIN_TILT_COSINE = 0.1
_MIN_TILT_COSINE = np.array(MIN_TILT_COSINE)  # 0-d: NumPy 2 takes it faster than a Python float, same arithmetic


def generalised_input(v: np.ndarray, eta: np.ndarray, params) -> np.ndarray:
    """u = [T (N), tau_phi, tau_theta, tau_psi (N m)] from virtual accelerations ``v`` (..., 4) at attitude ``eta``
    (..., 3 or more; rad): one vehicle, or N with a :class:`~quadsim.physics.params.ParamsStack` of their parameters."""
    v = np.asarray(v, dtype=float)
    eta = np.asarray(eta, dtype=float)
    if isinstance(params, ParamsStack) and v.shape == (len(params), 4) and eta.ndim == 2 and eta.shape[0] == len(v):
        u = np.empty(v.shape)  # N vehicles: the same arithmetic compiled over the rows
        kernels.generalised_input(v, eta, params.m, params.g, params.inertia, MIN_TILT_COSINE, u)
        return u
    cos = np.cos(eta[..., 0:2])  # cos phi, cos theta in one call
    tilt = np.maximum(cos[..., 0] * cos[..., 1], _MIN_TILT_COSINE)
    shape = (*eta.shape[:-1], 4)
    u = np.empty(shape if v.shape == shape else np.broadcast_shapes(v.shape, shape))
    np.divide(params.m * (params.g + v[..., 0]), tilt, out=u[..., 0])  # written into u: no temporary and copy
    np.multiply(params.inertia, v[..., 1:], out=u[..., 1:])  # (Ixx, Iyy, Izz) v_eta
    return u


def channel_damping(params: QuadParams) -> np.ndarray:
    """Linear damping rate of each channel after linearisation, (Az/m, Ar/Ixx, Ar/Iyy, Ar/Izz) (1/s)."""
    return np.array([params.Az / params.m, params.Ar / params.Ixx, params.Ar / params.Iyy, params.Ar / params.Izz])


def coupled_torques(v_eta: np.ndarray, inertia: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """tau = J v_eta + omega x (J omega) (N m), (..., 3), for angular virtual accelerations ``v_eta`` (..., 3,
    rad/s^2), inertia tensors ``inertia`` (..., 3, 3, kg m^2) and body rates ``omega`` (..., 3, rad/s): the torques of
    eq (27) for an inertia tensor with products of inertia (module docstring)."""
    v_eta, inertia, omega = (np.asarray(a, dtype=float) for a in (v_eta, inertia, omega))
    j_omega = np.einsum("...ij,...j->...i", inertia, omega)
    tau = np.einsum("...ij,...j->...i", inertia, v_eta)
    if omega.ndim != 2 or j_omega.shape != omega.shape:
        return tau + np.cross(omega, j_omega)
    gyroscopic = np.empty(omega.shape)
    kernels.cross(omega, j_omega, gyroscopic)  # (N, 3) rows: np.cross's products and differences, compiled
    return tau + gyroscopic
