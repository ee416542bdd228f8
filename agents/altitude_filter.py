"""A steady-state Kalman filter of the altitude: what the controllers see of z when the altitude is noisy.

A flight controller does not differentiate a noisy altitude: it fuses the altitude sensor with the accelerometer,
which sees a thrust loss or a gust the moment it happens. Over one control period the IMU's delta-velocity gives
the mean vertical acceleration a_k (world frame, gravity removed) with white noise of ``sigma_a``; with
x = [z, w, b] (height, climb rate, accelerometer bias)::

    z_{k+1} = z_k + dt w_k + dt^2 / 2 (a_k - b_k),   w_{k+1} = w_k + dt (a_k - b_k),   b_{k+1} = b_k + n_b
    y_k = z_k + e_k,   e ~ N(0, sigma_z^2),  a_k's noise ~ N(0, sigma_a^2),  n_b ~ N(0, bias_rate^2)

The stationary predictor x_hat_{k+1} = A x_hat_k + B a_k + L (y_k - z_hat_k), L from python-control ``dlqe``,
gives the height estimate z_hat that :class:`quadsim.simulation.ClosedLoop` hands the controllers in place of the
measured z (``SimulationConfig.altitude_filter``, on wherever the altitude noise is > 0). Measured on the MuJoCo
plant with the default sensor noise (3 cm on z, :data:`ACCEL_NOISE_STD` on the accelerometer; 20 s hover at seed 0,
no observer):

====================  ===============  ===============  ==================
controllers see       thrust std (N)   true z std (m)   saturated periods
====================  ===============  ===============  ==================
the measured z        3.05             0.025            204 of 1500
the filter's z_hat    0.21             0.0047           0
... and climb rate    0.049            0.0051           0
====================  ===============  ===============  ==================

The last row gives the z PID its rate term from the filter's climb rate (:meth:`AltitudeFilter.climb_rate`,
``SimulationConfig.altitude_rate``, off by default): a 4x quieter thrust for a slightly noisier height
(docs/explanation/control.md, "Altitude noise").

The PI observer is fed the same estimate (:class:`quadsim.simulation.ClosedLoop`; its Kalman design assumes the
filter's own error on z, :func:`altitude_estimate_std`). A 75 % loss of effectiveness on all four actuator channels
at 5 s (FTC on, pole-placement observer, 25 s, seed 0) saturates the rotors in 4 periods so, and in 428 with
``altitude_filter=False``, where the observer differentiates the raw z and its thrust-fault estimate, not the z PID,
saturates them.
"""

from __future__ import annotations

import functools

import control
import numpy as np

__all__ = [
    "ACCEL_NOISE_STD",
    "AltitudeFilter",
    "altitude_estimate_kick",
    "altitude_estimate_std",
    "altitude_filter_gain",
]

#: White noise of the period-mean vertical acceleration from the IMU's delta-velocity (m/s^2): an MPU-6000-class
#: accelerometer (about 400 ug/sqrt(Hz), 0.04 m/s^2 over 100 Hz) with rotor vibration, taken as 0.1 m/s^2.
ACCEL_NOISE_STD = 0.1


@functools.lru_cache(maxsize=64)
def altitude_filter_gain(
    dt: float, sigma_z: float, sigma_a: float = ACCEL_NOISE_STD, bias_rate: float = 1e-4
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, L) of the filter for period dt (s), altitude noise sigma_z (m), accelerometer noise sigma_a
    (m/s^2) and accelerometer-bias random walk bias_rate (m/s^2 per period)."""
    if not (sigma_z > 0 and sigma_a > 0 and bias_rate > 0 and dt > 0):
        raise ValueError(f"need sigma_z, sigma_a, bias_rate, dt > 0; got {sigma_z}, {sigma_a}, {bias_rate}, {dt}")
    h = dt * dt / 2
    A = np.array([[1.0, dt, -h], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]])
    B = np.array([h, dt, 0.0])
    G = np.array([[h, 0.0], [dt, 0.0], [0.0, 1.0]])  # accelerometer noise, bias walk
    C = np.array([[1.0, 0.0, 0.0]])
    L, _, poles = control.dlqe(A, G, C, np.diag([sigma_a**2, bias_rate**2]), np.array([[sigma_z**2]]))
    if not np.all(np.abs(poles) < 1):
        raise ValueError(f"altitude filter is unstable: poles {poles}")
    return A, B, np.asarray(L)[:, 0]


@functools.lru_cache(maxsize=64)
def altitude_estimate_std(
    dt: float, sigma_z: float, sigma_a: float = ACCEL_NOISE_STD, bias_rate: float = 1e-4
) -> float:
    """Stationary standard deviation (m) of the filter's height error z_hat - z (the estimate of a period, made from
    the earlier ones): sqrt(P_zz) of P = F P F^T + G W G^T + L sigma_z^2 L^T with F = A - L C, the exact error
    covariance of the predictor as implemented. 4.9 mm for 3 cm of altitude noise at 10 ms: the noise the PI
    observer's Kalman design assumes on z when it is fed this estimate (:class:`quadsim.simulation.ClosedLoop`)."""
    import scipy.linalg

    A, _, L = altitude_filter_gain(dt, sigma_z, sigma_a, bias_rate)
    h = dt * dt / 2
    G = np.array([[h, 0.0], [dt, 0.0], [0.0, 1.0]])
    F = A - np.outer(L, [1.0, 0.0, 0.0])
    W = G @ np.diag([sigma_a**2, bias_rate**2]) @ G.T + np.outer(L, L) * sigma_z**2
    P = scipy.linalg.solve_discrete_lyapunov(F, W)
    return float(np.sqrt(P[0, 0]))


@functools.lru_cache(maxsize=64)
def altitude_estimate_kick(
    dt: float, sigma_z: float, sigma_a: float = ACCEL_NOISE_STD, bias_rate: float = 1e-4
) -> np.ndarray:
    """(2, 2) covariance of the kick the filter gives its estimate [z_hat, w_hat] each period (m, m/s): how the
    estimate moves besides the vehicle's own motion, the model of it for an estimator fed z_hat (the PI observer's
    Kalman design, :func:`quadsim.agents.pi_observer.kalman_weights`).

    z_hat and w_hat integrate the measured acceleration, so they move as the vehicle does, plus
    ``L[:2] * innovation + [dt^2 / 2, dt] * accelerometer noise`` each period. The innovation y_k - z_hat_k of the
    stationary predictor is white, of variance sigma_z^2 + P_zz (:func:`altitude_estimate_std`), and independent of
    the period's accelerometer noise, so the kick is white with covariance
    ``(sigma_z^2 + P_zz) L L^T + sigma_a^2 [h, dt] [h, dt]^T``. At 10 ms with 3 cm of altitude noise its standard
    deviations are 0.81 mm and 1.5 mm/s: to an estimator fed z_hat, the height of the vehicle kicked that much,
    not a height measured with 4.9 mm of white noise (its error is slow: 3 cm filtered at the filter's bandwidth).
    """
    _, _, L = altitude_filter_gain(dt, sigma_z, sigma_a, bias_rate)
    innovation = sigma_z**2 + altitude_estimate_std(dt, sigma_z, sigma_a, bias_rate) ** 2
    drive = np.array([dt * dt / 2, dt])
    kick = innovation * np.outer(L[:2], L[:2]) + sigma_a**2 * np.outer(drive, drive)
    kick.flags.writeable = False
    return kick


class AltitudeFilter:
    """The filter of the module docstring for N vehicles (rows with sigma_z = 0 pass the measurement through).

    Parameters
    ----------
    dt
        Control period (s).
    sigma_z
        (N,) standard deviation of the altitude noise (m); 0: no filter for that vehicle.
    sigma_a
        Accelerometer noise (m/s^2).
    """

    def __init__(self, dt: float, sigma_z: np.ndarray, *, sigma_a: float = ACCEL_NOISE_STD) -> None:
        sigma_z = np.asarray(sigma_z, dtype=float)
        self.active = sigma_z > 0
        n = len(sigma_z)
        self.A, self.B, self.L = np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        for i in np.nonzero(self.active)[0]:
            self.A[i], self.B[i], self.L[i] = altitude_filter_gain(float(dt), float(sigma_z[i]), sigma_a)
        self.sigma_a = sigma_a
        self.x = np.zeros((n, 3))
        self._fresh = np.ones(n, dtype=bool)
        self._innovation = np.zeros(n)

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Forget the estimates (of vehicles ``ids``): the next measurement starts them, at rest."""
        self._fresh[slice(None) if ids is None else ids] = True

    def estimate(self, z: np.ndarray) -> np.ndarray:
        """z_hat (N,) for the period of the measurement ``z`` (N,) (m): the prediction made from the earlier
        periods, started at the measurement; vehicles without a filter get z."""
        start = self._fresh & self.active
        if start.any():
            self.x[start] = 0.0
            self.x[start, 0] = z[start]
        self._fresh[:] = False
        self._innovation = z - self.x[:, 0]
        return np.where(self.active, self.x[:, 0], z)

    def climb_rate(self) -> np.ndarray:
        """w_hat (N,) (m/s), the climb rate of the period of the last :meth:`estimate` (predicted with z_hat); NaN
        for vehicles without a filter. What the z PID's derivative term uses in place of the differentiated height
        with ``SimulationConfig.altitude_rate`` (:class:`quadsim.simulation.ClosedLoop`, the ``rates`` of the
        Controller protocol)."""
        return np.where(self.active, self.x[:, 1], np.nan)

    def update(self, a: np.ndarray) -> None:
        """Predict the next period with the measured mean vertical acceleration ``a`` (N,) (m/s^2) of this one."""
        x = np.einsum("nij,nj->ni", self.A, self.x) + self.B * a[:, None] + self.L * self._innovation[:, None]
        self.x = np.where(self.active[:, None], x, self.x)
