"""The discrete PI observer of paper §IV, eq (33), and its fault-augmented form (30)-(31), as one estimator.

On the observer's system (A_o, B_o, E_o, C_o) of :class:`quadsim.control.augmented.AugmentedSystem` (the plant itself
for
actuator faults, eq 32; the filter-augmented system of eq 30 with erratum 4 when sensor faults are present)::

    x_hat_{k+1} = A_o x_hat_k + B_o u_k + E_o f_hat_k + L_P (y_k - C_o x_hat_k)       (33)
    f_hat_{k+1} = f_hat_k + L_I (y_k - C_o x_hat_k)

which is (A_o - L_P C_o) x_hat + L_P y + B_o u + E_o f_hat as printed. The estimation error e = [e_x, e_f] obeys
e_{k+1} = (A_bar - L_bar C_bar) e_k + I_bar eps_k with eps_k = f_{k+1} - f_k, so the gains L_bar = [L_P; L_I] are
chosen to put eig(A_bar - L_bar C_bar) inside the unit circle: :func:`design_pi_observer` does it by pole placement
(python-control ``place``) or by a dual discrete LQR, i.e. the steady-state Kalman predictor (``control.dlqr``).

With the filter, the observer's measurement is the filter state z_k (built from y_0 .. y_{k-1}), so a sensor
fault is seen one period later than an actuator fault's effect.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np

from quadsim.control.augmented import AugmentedSystem
from quadsim.faults import Channel

__all__ = [
    "DEFAULT_FAULT_RATE",
    "FAULT_RATE",
    "NOISE_FLOOR",
    "PIObserver",
    "PIObserverDesign",
    "default_poles",
    "design_pi_observer",
    "kalman_weights",
]


@dataclass(frozen=True, kw_only=True)
class PIObserverDesign:
    """Gains of the PI observer (33) for one :class:`~quadsim.control.augmented.AugmentedSystem`.

    Attributes
    ----------
    system
        The observer's model and fault channels.
    L_P
        Proportional gain (n_o x p).
    L_I
        Integral (fault) gain (r x p).
    method
        ``"place"`` or ``"lqr"``.
    """

    system: AugmentedSystem
    L_P: np.ndarray
    L_I: np.ndarray
    method: str

    @property
    def L_bar(self) -> np.ndarray:
        """[L_P; L_I] ((n_o + r) x p)."""
        return np.vstack([self.L_P, self.L_I])

    @property
    def error_matrix(self) -> np.ndarray:
        """A_bar - L_bar C_bar, the estimation-error dynamics."""
        return self.system.A_bar - self.L_bar @ self.system.C_bar

    @property
    def poles(self) -> np.ndarray:
        """eig(A_bar - L_bar C_bar), sorted by modulus."""
        ev = np.linalg.eigvals(self.error_matrix)
        return ev[np.argsort(np.abs(ev))]

    @property
    def spectral_radius(self) -> float:
        """max |eig(A_bar - L_bar C_bar)| (< 1 for a converging observer)."""
        return float(np.max(np.abs(self.poles)))


def default_poles(order: int, *, fastest: float = 0.50, slowest: float = 0.75) -> np.ndarray:
    """``order`` distinct real poles spread evenly on [fastest, slowest] (z-plane).

    At the 10 ms default period the slowest one, 0.75, is a time constant of -dt / ln(0.75) ~ 35 ms, which meets
    the 2 % / 1 s fault-convergence requirement of the tests with a wide margin. Distinct because python-control's
    ``place`` places a repeated pole at most rank(C) times.
    """
    if order == 1:
        return np.array([slowest])
    return np.linspace(fastest, slowest, order)


#: Floor of the measurement noise of the Kalman design (m, rad): a noise-free output is trusted this much.
NOISE_FLOOR = 1e-3

#: Fault random walk of the Kalman design (channel units per period) on each channel it names; every other channel
#: has :data:`DEFAULT_FAULT_RATE`. The thrust's is fast: a 75-80 % loss of effectiveness on the thrust drops the
#: vehicle at 7-8 m/s^2, and its estimate must reach the lost thrust (about 14-18 N) within a few tenths of a
#: second, before the vehicle falls its metre to the floor. Measured on the MuJoCo plant with 3-cm altitude noise and
#: the altitude filter's estimate as the observer's z (onset at 50 s): 0.01 per period loses a 75 % loss (seed 0),
#: 0.15 an 80 % one (seeds 0-4); 0.2 flies the 80 % loss through with its lowest point 0.23-0.29 m (seeds 0-4), 0.3
#: with 0.42-0.46 m (seeds 0-2); faster, the thrust-fault estimate gets noisier (mean error on paper-3's 5 N bias
#: 1.1 % at 0.01, 2.9-3.3 % at 0.3). The torque channels, seen through the
#: attitude, are fast at 0.01 already (0.16 s to 5 % on roll) and keep it (README, "Altitude noise").
FAULT_RATE: dict[str, float] = {"T": 0.3}
DEFAULT_FAULT_RATE = 1e-2


def kalman_weights(
    system: AugmentedSystem,
    noise_std,
    *,
    state_rate: float = 1e-4,
    fault_rate: float | Mapping[str, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the dual LQR for the sensor noise ``noise_std`` (one per output of the plant, m and rad): the
    steady-state Kalman predictor for white noise of that size (floored at :data:`NOISE_FLOOR`), process noise of
    ``state_rate`` on the states and a fault random walk per period (channel units) on each fault channel.

    ``fault_rate``: one number for every channel, or a mapping from channel names (``"T"``, ``"tau_phi"``, ...,
    ``"theta"``) to rates, the channels it does not name at :data:`DEFAULT_FAULT_RATE`; default :data:`FAULT_RATE`
    (fast on the thrust, slow elsewhere)."""
    sigma = np.maximum(np.asarray(noise_std, dtype=float), NOISE_FLOOR)
    p = system.plant.p
    if sigma.shape != (p,):
        raise ValueError(f"noise_std: need one value per output ({p}), got shape {sigma.shape}")
    if fault_rate is None:
        fault_rate = FAULT_RATE
    if isinstance(fault_rate, Mapping):
        unknown = sorted(set(fault_rate) - {c.value for c in Channel})
        if unknown:
            raise ValueError(f"fault_rate: unknown fault channels {unknown}; channels are {[c.value for c in Channel]}")
        rates = np.array([float(fault_rate.get(c.value, DEFAULT_FAULT_RATE)) for c in system.channels])
    else:
        rates = np.full(system.r, float(fault_rate))
    if not np.all(np.isfinite(rates) & (rates > 0)):
        raise ValueError(f"fault_rate: every rate must be a finite number > 0, got {rates.tolist()}")
    Q = np.diag(np.r_[state_rate**2 * np.ones(system.n), rates**2])
    return Q, np.diag(sigma**2)


def design_pi_observer(
    system: AugmentedSystem,
    *,
    method: Literal["place", "lqr"] = "place",
    poles: np.ndarray | None = None,
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
) -> PIObserverDesign:
    """Gains (L_P, L_I) of the PI observer (33) such that eig(A_bar - L_bar C_bar) lie inside the unit circle.

    Parameters
    ----------
    system
        Observer's model with its fault channels (:func:`quadsim.control.augmented.augment`, which checked the rank and
        observability conditions).
    method
        ``"place"``: pole placement, ``L_bar = place(A_bar^T, C_bar^T, poles)^T`` (python-control, YT algorithm).
        ``"lqr"``: dual discrete LQR, ``L_bar = dlqr(A_bar^T, C_bar^T, Q, R)[0]^T``, the steady-state Kalman
        predictor gain for process noise covariance Q and measurement noise covariance R.
    poles
        Requested poles (``place``), n_o + r distinct values; default :func:`default_poles`.
    Q, R
        Weights of the ``lqr`` design; default Q = I (states), 1e4 I (fault states, they must move fast), R = 1e-4 I.

    Raises
    ------
    ValueError
        Wrong number of poles, repeated poles, or a resulting error matrix that is not Schur stable.
    """
    A_bar, C_bar = system.A_bar, system.C_bar
    order, p = A_bar.shape[0], C_bar.shape[0]
    if method == "place":
        poles = default_poles(order) if poles is None else np.asarray(poles, dtype=complex)
        if poles.shape != (order,):
            raise ValueError(f"poles: need {order} poles (n_o + r), got {poles.shape}")
        if np.any(np.abs(poles) >= 1.0):
            raise ValueError(f"poles must lie inside the unit circle, got max modulus {np.max(np.abs(poles)):.4g}")
        gaps = np.abs(poles[:, None] - poles[None, :]) + np.eye(order)
        if np.min(gaps) < 1e-6:
            raise ValueError("poles must be distinct (python-control place puts a repeated pole at most rank(C) times)")
        if np.all(np.abs(poles.imag) < 1e-15):
            poles = poles.real
        with warnings.catch_warnings():
            # YT cannot improve the robustness of a decoupled MIMO system; the poles are checked below.
            warnings.filterwarnings("ignore", message="Convergence was not reached", category=UserWarning)
            L_bar = np.asarray(control.place(A_bar.T, C_bar.T, poles)).T
        placed = np.linalg.eigvals(A_bar - L_bar @ C_bar)
        mismatch = max(np.min(np.abs(placed - q)) for q in poles)
        if mismatch > 1e-6:
            raise ValueError(f"pole placement missed the requested poles by {mismatch:.3g}")
    elif method == "lqr":
        if Q is None:
            Q = np.diag(np.r_[np.ones(system.n), 1e4 * np.ones(system.r)])
        if R is None:
            R = 1e-4 * np.eye(p)
        K, _, _ = control.dlqr(A_bar.T, C_bar.T, Q, R)
        L_bar = np.asarray(K).T
    else:
        raise ValueError(f"method must be 'place' or 'lqr', got {method!r}")
    design = PIObserverDesign(system=system, L_P=L_bar[: system.n], L_I=L_bar[system.n :], method=method)
    rho = design.spectral_radius
    if not rho < 1.0:
        raise ValueError(f"observer design is unstable: max |eig(A_bar - L_bar C_bar)| = {rho:.6g} >= 1")
    return design


class PIObserver:
    """State and fault estimator (33); satisfies :class:`quadsim.control.protocols.Estimator`.

    Parameters
    ----------
    design
        Gains and model from :func:`design_pi_observer`.
    x0
        Initial plant-state estimate (default: zeros, i.e. the operating point; z is absolute height in the
        linear model, which is invariant to z).
    n
        Number of vehicles estimated side by side with this design: ``update`` then takes and returns arrays with
        a leading (N,) axis. Default: one vehicle, 1-D arrays.

    Notes
    -----
    ``update(u, y)`` takes the *physical* input (u_trim + deviation: total thrust T in N, torques in N m) actually
    sent in period k, i.e. after compensation, and the measured output y_k (m, rad); it returns the a-priori
    estimates for period k + 1, which the compensator uses in that period. ``x_hat``/``f_hat`` hold them between
    calls. The products are :func:`numpy.einsum` sums, the same for every vehicle whatever N.
    """

    def __init__(self, design: PIObserverDesign, *, x0: np.ndarray | None = None, n: int | None = None) -> None:
        self.design = design
        sys = design.system
        self.system = sys
        self.n = n
        self._n = sys.plant.n
        self._no = sys.n
        self._r = sys.r
        self._u_trim = np.asarray(sys.plant.u_trim, dtype=float)
        # One combined update: xi_{k+1} = Phi xi_k + Gamma (u_k - u_trim) + L_bar y_o,k, with xi = [x_hat, f_hat].
        self._phi = np.ascontiguousarray(design.error_matrix)
        self._gamma = np.ascontiguousarray(np.vstack([sys.B_o, np.zeros((self._r, sys.B_o.shape[1]))]))
        self._L = np.ascontiguousarray(design.L_bar)
        #: [Phi | Gamma | L_bar]: the whole update as one product with [xi; u - u_trim; y_o].
        self._update = np.ascontiguousarray(np.hstack([self._phi, self._gamma, self._L]))
        if sys.has_filter:
            M = sys.M
            self._IM = np.eye(M.shape[0]) - M
            self._M = M
        self.reset(x0=x0)

    def reset(self, *, x0: np.ndarray | None = None, ids: np.ndarray | None = None) -> None:
        """Restart at plant state ``x0`` (default zeros), zero fault estimate, filter at rest (z = C x0); with
        ``ids``, only those vehicles."""
        x0 = np.zeros(self._n) if x0 is None else np.asarray(x0, dtype=float)
        if x0.shape != (self._n,):
            raise ValueError(f"x0 must have shape ({self._n},), got {x0.shape}")
        plant = self.system.plant
        xi = np.zeros(self._no + self._r)
        xi[: self._n] = x0
        z = plant.C @ x0
        if self.system.has_filter:
            xi[self._n : self._no] = z
        if self.n is None:
            self._xi, self._z = xi, z
        elif ids is None:
            self._xi, self._z = np.tile(xi, (self.n, 1)), np.tile(z, (self.n, 1))
        else:
            self._xi[ids], self._z[ids] = xi, z

    @property
    def x_hat(self) -> np.ndarray:
        """Estimate of the plant state x (deviation coordinates of the linear model), for the current period."""
        return self._xi[..., : self._n].copy()

    @property
    def f_hat(self) -> np.ndarray:
        """Estimate of f = [f_a, f_s] in the order of ``system.channels`` (N, N m, m, rad)."""
        return self._xi[..., self._no :].copy()

    def update(self, u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One period of (33) with the physical input u_k (N, N m) and measurement y_k (m, rad).

        Returns
        -------
        x_hat, f_hat
            Estimates for period k + 1 (plant state; faults in ``system.channels`` order).
        """
        du = np.asarray(u, dtype=float) - self._u_trim
        y = np.asarray(y, dtype=float)
        if self.system.has_filter:
            y_o = self._z
            self._z = np.einsum("ij,...j->...i", self._IM, self._z) + np.einsum("ij,...j->...i", self._M, y)
        else:
            y_o = y
        self._xi = np.einsum("ij,...j->...i", self._update, np.concatenate([self._xi, du, y_o], axis=-1))
        return self._xi[..., : self._n].copy(), self._xi[..., self._no :].copy()
