"""Horizontal position hold: the outer loop that turns a measured position into roll and pitch set-points.

In the heading-aligned frame (:mod:`quadsim.physics.linear_model`, full model) a tilt accelerates the vehicle
sideways, u_h_dot = g theta - (Ax/m) u_h and v_h_dot = -g phi - (Ay/m) v_h, so each horizontal axis is the channel
``s_ddot = -a s_dot + v`` of :mod:`quadsim.agents.pid` with a = Ax/m (Ay/m) and v the horizontal acceleration.
A :class:`~quadsim.agents.pid.PID` per axis (gains by :func:`~quadsim.agents.pid.design_pid`, bandwidth
:data:`DEFAULT_POSITION_BANDWIDTH` = 1.2 rad/s, a tenth of the attitude loops' 12 rad/s so that the inner loop
looks instantaneous; derivative on the measured position filtered over 0.1 s) gives the acceleration, and

    theta_ref = a_x / g,   phi_ref = -a_y / g,   each within +-``max_tilt`` (0.3 rad: |a| <= 2.9 m/s^2)

The integral rejects a steady wind. Step responses on the MuJoCo plant: ``quadsim steps`` (docs/explanation/control.md).
"""

from __future__ import annotations

import numpy as np

from quadsim.agents.pid import PID, PIDGains, design_pid
from quadsim.physics.params import ParamsStack

__all__ = ["DEFAULT_POSITION_BANDWIDTH", "PositionHold"]

#: Closed-loop bandwidth of the position loops (rad/s).
DEFAULT_POSITION_BANDWIDTH = 1.2


class PositionHold:
    """Roll and pitch set-points that hold the horizontal position of N vehicles (module docstring).

    Parameters
    ----------
    params
        The vehicles' parameters (:class:`~quadsim.physics.params.ParamsStack`: m, Ax, Ay, g).
    dt
        Control period (s).
    bandwidth
        Closed-loop bandwidth of each horizontal axis (rad/s).
    max_tilt
        Limit of the roll and pitch set-points (rad).
    """

    def __init__(
        self, params: ParamsStack, dt: float, *, bandwidth: float = DEFAULT_POSITION_BANDWIDTH, max_tilt: float = 0.3
    ) -> None:
        if not 0 < max_tilt < np.pi / 2:
            raise ValueError(f"PositionHold.max_tilt must lie in (0, pi/2) rad, got {max_tilt!r}")
        self.g = np.asarray(params.g, dtype=float)[:, None]
        damping = np.stack([params.Ax / params.m, params.Ay / params.m], axis=1)  # (N, 2) 1/s
        gains = np.array([[design_pid(a, bandwidth, dt) for a in row] for row in damping])  # (N, 2, 3)
        limit = self.g * np.tan(max_tilt) * np.ones((1, 2))
        self.pid = PID(
            PIDGains(kp=gains[..., 0], ki=gains[..., 1], kd=gains[..., 2], output_min=-limit, output_max=limit,
                     derivative_tau=0.1),
            dt,
        )  # fmt: skip
        self.gains = gains

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Clear the integrals and derivative filters of vehicles ``ids`` (default: all)."""
        self.pid.reset(ids)

    def tilt_reference(self, setpoint: np.ndarray, position: np.ndarray) -> np.ndarray:
        """[phi_ref, theta_ref] (N, 2) (rad) for the set-points and measured positions [x_h, y_h] (N, 2) (m), both in
        the heading frame."""
        a = self.pid.update(setpoint, position)  # (N, 2) m/s^2
        return np.stack([-a[:, 1] / self.g[:, 0], a[:, 0] / self.g[:, 0]], axis=1)
