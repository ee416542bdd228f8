"""A steady-state Kalman filter of the altitude: what the controllers see of z when the altitude is noisy.

A flight controller does not differentiate a noisy altitude: it estimates the height from a model and the
measurement. After eq (27) the z channel is ``z_ddot = -a z_dot + v + d`` (a = Az/m, v the vertical acceleration
the input commands, T cos(phi) cos(theta) / m - g, d an unknown acceleration: a thrust fault, a gust's drag, a
model error), so with x = [z, w, d] and a zero-order hold at the control period::

    x_{k+1} = A x_k + B v_k + G n_k,   y_k = z_k + e_k,   d a random walk (n ~ N(0, q^2)), e ~ N(0, sigma_z^2)

The stationary predictor x_hat_{k+1} = A x_hat_k + B v_k + L (y_k - z_hat_k), L from python-control ``dlqe``,
gives the height estimate z_hat that :class:`quadsim.simulation.ClosedLoop` hands the controllers in place of the
measured z (``SimulationConfig.altitude_filter``, on wherever the altitude noise is > 0). The disturbance state keeps
the estimate unbiased under a constant fault. ``q`` (m/s^2 per period) sets how fast d may move: the filter's
bandwidth against the noise. Measured on the MuJoCo plant with the default sensor noise (3 cm on z; 20 s hover,
seed 0, no observer) and a -1 N thrust step at 10 s:

=================  ===============  ===============  ==================  =====================
q                  thrust std (N)   true z std (m)   saturated periods   peak z dev. on -1 N
=================  ===============  ===============  ==================  =====================
no filter          3.05             0.025            204 of 1500
0.03 (default)     0.70             0.0085           0                   0.095 m
0.1                1.08             0.010            3                   0.070 m
0.3                1.54             0.011            21                  0.060 m
=================  ===============  ===============  ==================  =====================
"""

from __future__ import annotations

import functools

import control
import numpy as np
from scipy.signal import cont2discrete

__all__ = ["AltitudeFilter", "altitude_filter_gain"]


@functools.lru_cache(maxsize=64)
def altitude_filter_gain(damping: float, dt: float, sigma_z: float, q: float = 0.03) -> tuple[np.ndarray, ...]:
    """(A, B, L) of the filter for channel damping a (1/s), period dt (s), noise sigma_z (m) and disturbance rate q."""
    if not (sigma_z > 0 and q > 0 and dt > 0):
        raise ValueError(f"need sigma_z > 0 m, q > 0, dt > 0 s; got {sigma_z}, {q}, {dt}")
    a_c = np.array([[0.0, 1.0, 0.0], [0.0, -damping, 1.0], [0.0, 0.0, 0.0]])
    b_c = np.array([[0.0], [1.0], [0.0]])
    A, B, *_ = cont2discrete((a_c, b_c, np.eye(3), np.zeros((3, 1))), dt, method="zoh")
    C = np.array([[1.0, 0.0, 0.0]])
    G = np.array([[0.0], [0.0], [1.0]])
    L, _, poles = control.dlqe(A, G, C, np.array([[q**2]]), np.array([[sigma_z**2]]))
    if not np.all(np.abs(poles) < 1):
        raise ValueError(f"altitude filter is unstable: poles {poles}")
    return A, B[:, 0], np.asarray(L)[:, 0]


class AltitudeFilter:
    """The filter of the module docstring for N vehicles (rows with sigma_z = 0 pass the measurement through).

    Parameters
    ----------
    damping
        (N,) channel damping a = Az/m (1/s).
    dt
        Control period (s).
    sigma_z
        (N,) standard deviation of the altitude noise (m); 0: no filter for that vehicle.
    q
        Disturbance random-walk step (m/s^2 per period; default 0.03, module docstring).
    """

    def __init__(self, damping: np.ndarray, dt: float, sigma_z: np.ndarray, *, q: float = 0.03) -> None:
        damping, sigma_z = np.asarray(damping, dtype=float), np.asarray(sigma_z, dtype=float)
        self.active = sigma_z > 0
        n = len(sigma_z)
        self.A, self.B, self.L = np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        for i in np.nonzero(self.active)[0]:
            self.A[i], self.B[i], self.L[i] = altitude_filter_gain(float(damping[i]), float(dt), float(sigma_z[i]), q)
        self.x = None

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Forget the estimates (of vehicles ``ids``): the next measurement starts them, at rest."""
        if ids is None or self.x is None:
            self.x = None
        else:
            self._fresh[ids] = True

    def estimate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z_hat, w_hat) (N,) for the period of the measurement ``z`` (N,) (m): the prediction made from the earlier
        periods, started at the measurement; vehicles without a filter get (z, NaN)."""
        if self.x is None:
            self.x = np.zeros((len(z), 3))
            self._fresh = np.ones(len(z), dtype=bool)
        start = self._fresh & self.active
        if start.any():
            self.x[start] = 0.0
            self.x[start, 0] = z[start]
            self._fresh[start] = False
        self._innovation = z - self.x[:, 0]
        return np.where(self.active, self.x[:, 0], z), np.where(self.active, self.x[:, 1], np.nan)

    def update(self, v: np.ndarray) -> None:
        """Predict the next period with the vertical acceleration ``v`` (N,) (m/s^2) the input commands this period."""
        x = np.einsum("nij,nj->ni", self.A, self.x) + self.B * v[:, None] + self.L * self._innovation[:, None]
        self.x = np.where(self.active[:, None], x, self.x)
