"""PID control of z, phi, theta and psi through the feedback linearisation of eq (27).

Each channel sees, after :func:`quadsim.feedback_linearization.generalised_input`, the plant
``s_ddot = -a s_dot + v`` with a = Az/m, Ar/Ixx, Ar/Iyy, Ar/Izz (1/s). :class:`PID` drives one channel:

    v_k = Kp e_k + Ki I_k - Kd d_k,     e = r - y,     I_{k+1} = I_k + e_k dt

* derivative on measurement: d_k is the filtered rate of the *measurement* (first-order filter, time constant
  ``derivative_tau``), so a set-point step does not kick the output;
* anti-windup by conditional integration: the integral does not grow while the output sits at a limit and
  the error pushes further into it;
* output limits on v (m/s^2 or rad/s^2), chosen inside what the rotors can deliver at hover.

Gains come from pole placement (:func:`design_pid`, python-control ``place``) on the zero-order-hold model of the
channel augmented with the error integral, poles at exp(-w dt), exp(-1.25 w dt), exp(-1.5 w dt) for a chosen
bandwidth w. Defaults (:data:`DEFAULT_BANDWIDTH`): 3 rad/s on z, 12 rad/s on phi and theta, 8 rad/s on psi.
The step responses these give on the MuJoCo plant are measured by ``tests/test_pid.py`` and listed in the README.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.signal import cont2discrete

from quadsim.feedback_linearization import channel_damping, generalised_input
from quadsim.params import QuadParams
from quadsim.rotations import wrap_angle

__all__ = ["AXES", "DEFAULT_BANDWIDTH", "PID", "AttitudeAltitudePID", "PIDGains", "default_limits", "design_pid"]

AXES = ("z", "phi", "theta", "psi")
#: The angle channels (errors and increments wrap at +-pi).
ANGLE_AXES = ("phi", "theta", "psi")
#: Closed-loop bandwidth of each channel (rad/s) for :func:`design_pid`.
DEFAULT_BANDWIDTH = {"z": 3.0, "phi": 12.0, "theta": 12.0, "psi": 8.0}


@dataclass(frozen=True, kw_only=True)
class PIDGains:
    """Gains and limits of one channel. Units: v in m/s^2 (z) or rad/s^2 (angles); e in m or rad."""

    kp: float
    ki: float
    kd: float
    output_min: float
    output_max: float
    derivative_tau: float = 0.02  # s

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "output_min", "output_max", "derivative_tau"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ValueError(f"PIDGains.{name} must be finite, got {value!r}")
        if self.derivative_tau < 0:
            raise ValueError(f"PIDGains.derivative_tau must be >= 0 s, got {self.derivative_tau!r}")
        if not self.output_min < self.output_max:
            raise ValueError(f"PIDGains.output_min must be < output_max, got {self.output_min} >= {self.output_max}")


def design_pid(damping: float, bandwidth: float, dt: float) -> tuple[float, float, float]:
    """(Kp, Ki, Kd) placing the discrete closed loop of ``s_ddot = -damping s_dot + v`` under PID.

    State [s, s_dot, xi] with xi_{k+1} = xi_k - dt s_k (the integral of the error for r = 0) and v = -K x;
    python-control ``place`` puts the poles at exp(-bandwidth * (1, 1.25, 1.5) * dt).
    """
    if not (bandwidth > 0 and dt > 0 and damping >= 0):
        raise ValueError(f"need bandwidth > 0 rad/s, dt > 0 s, damping >= 0 1/s; got {bandwidth}, {dt}, {damping}")
    a_c = np.array([[0.0, 1.0], [0.0, -damping]])
    b_c = np.array([[0.0], [1.0]])
    a_d, b_d, *_ = cont2discrete((a_c, b_c, np.eye(2), np.zeros((2, 1))), dt, method="zoh")
    a_aug = np.block([[a_d, np.zeros((2, 1))], [np.array([[-dt, 0.0]]), np.ones((1, 1))]])
    b_aug = np.vstack([b_d, [[0.0]]])
    poles = np.exp(-bandwidth * np.array([1.0, 1.25, 1.5]) * dt)
    k = np.asarray(control.place(a_aug, b_aug, poles)).ravel()
    return float(k[0]), float(-k[2]), float(k[1])


def default_limits(params: QuadParams) -> dict[str, tuple[float, float]]:
    """Virtual-acceleration limits per channel: half of what the rotors can add to hover on that channel.

    z: total thrust between 0.2 and 1.8 times hover (v_z in [-0.8 g, 0.8 g]); phi, theta: half the torque of one
    rotor pair at full differential thrust; psi: half the yaw torque of all four rotors at full differential.
    """
    hover = params.hover_thrust / 4
    spare = min(hover - params.thrust_min, params.thrust_max - hover)
    roll = 0.5 * params.L * 2 * spare / params.Ixx
    pitch = 0.5 * params.L * 2 * spare / params.Iyy
    yaw = 0.5 * params.yaw_per_thrust * 4 * spare / params.Izz
    return {"z": (-0.8 * params.g, 0.8 * params.g), "phi": (-roll, roll), "theta": (-pitch, pitch), "psi": (-yaw, yaw)}


class PID:
    """Discrete PID of one channel with derivative on measurement, conditional-integration anti-windup and limits.

    ``update(reference, measurement)`` once per control period ``dt`` returns the virtual acceleration.
    ``angle=True`` wraps the error and the measured increment to [-pi, pi) (for yaw across +-pi).
    """

    def __init__(self, gains: PIDGains, dt: float, *, angle: bool = False) -> None:
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        self.gains = gains
        self.dt = float(dt)
        self.angle = angle
        self.reset()

    def _wrap(self, value: float) -> float:
        return wrap_angle(value) if self.angle else value

    def reset(self) -> None:
        """Clear the integral and the derivative filter."""
        self.integral = 0.0
        self.rate = 0.0
        self._last: float | None = None
        self.saturated = False

    def update(self, reference: float, measurement: float) -> float:
        g, dt = self.gains, self.dt
        if self._last is not None:
            raw = self._wrap(measurement - self._last) / dt
            alpha = dt / (g.derivative_tau + dt)
            self.rate += alpha * (raw - self.rate)
        self._last = measurement
        error = self._wrap(reference - measurement)
        unclipped = g.kp * error + g.ki * self.integral - g.kd * self.rate
        out = min(max(unclipped, g.output_min), g.output_max)
        self.saturated = out != unclipped
        # Conditional integration: integrate unless the output is at a limit and the error pushes further.
        if not (self.saturated and (error > 0) == (unclipped > out) and error != 0):
            self.integral += error * dt
        return out


class AttitudeAltitudePID:
    """PID on z, phi, theta, psi with eq (27): reference and measurement y = [z, phi, theta, psi] in, u out.

    Parameters
    ----------
    params
        Vehicle parameters (mass and inertia for eq 27, damping rates and rotor limits for the design).
    dt
        Control period (s).
    bandwidth
        Per-channel closed-loop bandwidth (rad/s) overriding :data:`DEFAULT_BANDWIDTH`.
    """

    def __init__(self, params: QuadParams, dt: float = 0.01, *, bandwidth: dict[str, float] | None = None) -> None:
        bw = DEFAULT_BANDWIDTH | (bandwidth or {})
        unknown = sorted(set(bw) - set(AXES))
        if unknown:
            raise ValueError(f"bandwidth keys must be among {AXES}, got {unknown}")
        self.params = params
        self.dt = dt
        limits = default_limits(params)
        damping = dict(zip(AXES, channel_damping(params), strict=True))
        self.axes: dict[str, PID] = {}
        for axis in AXES:
            kp, ki, kd = design_pid(damping[axis], bw[axis], dt)
            lo, hi = limits[axis]
            gains = PIDGains(kp=kp, ki=ki, kd=kd, output_min=lo, output_max=hi)
            self.axes[axis] = PID(gains, dt, angle=axis == "psi")
        self._pids = tuple(self.axes[a] for a in AXES)

    def reset(self) -> None:
        for pid in self.axes.values():
            pid.reset()

    def virtual_acceleration(self, reference: np.ndarray, y: np.ndarray) -> np.ndarray:
        """v = [v_z, v_phi, v_theta, v_psi] of the four PIDs (m/s^2, rad/s^2)."""
        pids = self._pids
        return np.array(
            [
                pid.update(r, m)
                for pid, r, m in zip(pids, np.asarray(reference).tolist(), np.asarray(y).tolist(), strict=True)
            ]
        )

    def update(self, reference: np.ndarray, y: np.ndarray) -> np.ndarray:
        """u = [T, tau_phi, tau_theta, tau_psi] (N, N m) for set-point ``reference`` and measurement ``y``."""
        return generalised_input(self.virtual_acceleration(reference, y), np.asarray(y)[1:4], self.params)
