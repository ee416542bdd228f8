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

Two rates (:func:`noise_weighted_design`). Under noise one fault walk cannot serve both a quiet estimate of a
settled fault and a fast catch of a large sudden one: the two-rate design runs a slow and a fast observer of the
same model on the same (u, y) and returns the slow one's estimates, except after a jump: where the two fault
estimates differ by more than a threshold (a multiple of the difference's stationary standard deviation under the
design's noise model), the fast one's state is copied into the slow one in every period until the fast one's own
transient has decayed (to 1 %, by its spectral radius) since the last such period. The fast one also serves in
every period where the estimated thrust effectiveness (the estimated applied thrust u_T + f_hat_T over the command
u_T) is below :data:`EFFECTIVENESS_FLOOR`: with a loss of effectiveness alpha the compensated z loop sees the thrust
alpha u_cmd / (1 - (1 - alpha) F) (F the fault estimate's response to the fault), so the smaller alpha, the more of
the loop goes through the estimate, and a slow one destabilises it.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
import scipy.linalg

from quadsim import kernels
from quadsim.agents.altitude_filter import altitude_estimate_kick
from quadsim.cache import cached_array
from quadsim.control.augmented import AugmentedSystem
from quadsim.faults import Channel
from quadsim.physics.linear_model import FULL_STATE_NAMES, STATE_NAMES

__all__ = [
    "DEFAULT_FAULT_RATE",
    "EFFECTIVENESS_FLOOR",
    "FAULT_RATE",
    "JUMP_SIGMAS",
    "NOISE_FLOOR",
    "SLOW_FAULT_RATE",
    "PIObserver",
    "PIObserverDesign",
    "default_poles",
    "design_pi_observer",
    "difference_std",
    "kalman_weights",
    "noise_weighted_design",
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
    fast
        The fast observer of a two-rate design (:func:`noise_weighted_design`), same system; None: one rate. The
        gains and poles above are then the slow observer's.
    jump_threshold
        (r,) per fault channel: a difference |f_hat_fast - f_hat_slow| above it is a jump (inf: not tested).
    jump_hold
        Periods the fast observer serves after the last period of a jump.
    effectiveness_floor
        The fast observer serves wherever the estimated thrust effectiveness (u_T + f_hat_T) / u_T is below it
        (None: no such rule; needs the thrust among the fault channels).
    """

    system: AugmentedSystem
    L_P: np.ndarray
    L_I: np.ndarray
    method: str
    fast: PIObserverDesign | None = None
    jump_threshold: np.ndarray | None = None
    jump_hold: int = 0
    effectiveness_floor: float | None = None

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
#: attitude, are fast at 0.01 already (0.16 s to 5 % on roll) and keep it (docs/explanation/control.md, "Altitude
#: noise").
FAULT_RATE: dict[str, float] = {"T": 0.3}
DEFAULT_FAULT_RATE = 1e-2
#: The slow observer's fault walk in the two-rate design (:func:`noise_weighted_design`), whose fast observer has
#: :data:`FAULT_RATE` (and the measurements above are of a one-rate design, the altitude estimate taken as white
#: noise). Chosen on the linear z loop at hover (plant, altitude filter, the z PID with the filter's climb rate as its
#: rate term, this observer fed the altitude estimate and weighted by its kick, FTC;
#: ``tests/test_altitude_noise_observer.py::z_loop``), whose stationary mean error, by Lyapunov, is within 2 % of
#: MuJoCo runs: on paper-1's multiplicative thrust fault (alpha 0.5) it is 5.7 / 4.7 / 4.1 / 3.9 / 4.1 / 6.9 % of the
#: fault at 0.01 / 0.02 / 0.03 / 0.04 / 0.05 / 0.1 (faster, the estimate's own noise; slower, the lag behind a fault
#: that follows the thrust command), on paper-2's (alpha 0.75) 1.3 / 1.9 / 2.6 / 3.3 / 3.9 / 6.5 %, on paper-3's 5 N
#: bias 0.4 / 0.7 / 0.9 / 1.1 / 1.3 / 2.1 %; the fast walk alone 16, 14 and 4.4 %. With the differentiated altitude
#: estimate as the PID's rate term paper-1 stays above 16 % at any walk: its thrust command is too noisy.
SLOW_FAULT_RATE: dict[str, float] = {"T": 0.03}
#: Jump threshold of the two-rate design in stationary standard deviations of f_hat_fast - f_hat_slow
#: (:func:`difference_std`): 1.6 N on the thrust fed the altitude estimate of 3 cm of noise (a std of 0.32 N; in the
#: linear z loop's time-domain runs 0.27 N, and the largest difference over 32 runs of 55 s 1.34 N).
JUMP_SIGMAS = 5.0
#: Thrust effectiveness below which the two-rate design serves the fast observer (module docstring). The linear z
#: loop with the slow observer is unstable below an effectiveness of 0.27 (0.28 without the climb-rate term), with
#: the fast one below 0.18 (0.21); paper-1's 0.5 and paper-2's 0.75 stay on the slow one.
EFFECTIVENESS_FLOOR = 0.4


def kalman_weights(
    system: AugmentedSystem,
    noise_std,
    *,
    state_rate: float = 1e-4,
    fault_rate: float | Mapping[str, float] | None = None,
    altitude_kick: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the dual LQR for the sensor noise ``noise_std`` (one per output of the plant, m and rad): the
    steady-state Kalman predictor for white noise of that size (floored at :data:`NOISE_FLOOR`), process noise of
    ``state_rate`` on the states and a fault random walk per period (channel units) on each fault channel.

    ``fault_rate``: one number for every channel, or a mapping from channel names (``"T"``, ``"tau_phi"``, ...,
    ``"theta"``) to rates, the channels it does not name at :data:`DEFAULT_FAULT_RATE`; default :data:`FAULT_RATE`
    (fast on the thrust, slow elsewhere).

    ``altitude_kick``: the observer's z is the altitude filter's estimate, which moves as the vehicle does with a
    white kick of this (2, 2) covariance on [z, w] each period
    (:func:`quadsim.agents.altitude_filter.altitude_estimate_kick`): the kick is process noise on the z and w
    states, and z's measurement noise is the floor (the estimate has no white noise of its own; ``noise_std``'s z
    entry is not used)."""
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
    if altitude_kick is not None:
        kick = np.asarray(altitude_kick, dtype=float)
        if kick.shape != (2, 2) or not np.all(np.isfinite(kick)) or np.any(np.linalg.eigvalsh(kick) < 0):
            raise ValueError(f"altitude_kick: need a (2, 2) covariance of the kick on [z, w], got {kick!r}")
        outputs = system.plant.outputs
        if "z" not in outputs:
            raise ValueError(f"altitude_kick: the observer's model does not measure z (outputs {list(outputs)})")
        names = {len(STATE_NAMES): STATE_NAMES, len(FULL_STATE_NAMES): FULL_STATE_NAMES}.get(system.plant.n)
        if names is None:
            raise ValueError(f"altitude_kick: unknown state layout of a {system.plant.n}-state model")
        zw = [names.index("z"), names.index("w")]
        Q[np.ix_(zw, zw)] = kick
        sigma[outputs.index("z")] = NOISE_FLOOR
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
            # 1.5 s of YT iterations for the paper's design: kept on disk across processes, the same bits (cache.py)
            L_bar = cached_array(
                "observer-place", (A_bar, C_bar, poles), lambda: np.asarray(control.place(A_bar.T, C_bar.T, poles)),
                shape=(C_bar.shape[0], A_bar.shape[0]), versions=_DESIGN_LIBRARIES,
            ).T  # fmt: skip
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


def difference_std(slow: PIObserverDesign, fast: PIObserverDesign, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(r,) stationary standard deviation of f_hat_fast - f_hat_slow per fault channel, two observers of one system
    fed the same (u, y), under the noise model of a Kalman design: process noise of covariance Q's state block on
    the states, measurement noise R, constant faults (Q's fault walk is left out: between jumps the faults hold).

    Each error e_i = xi_i - xi obeys e_i+ = Phi_i e_i + L_i v - w (Phi_i = A_bar - L_i C_bar); the joint covariance
    of [e_slow, e_fast] solves a discrete Lyapunov equation."""
    if fast.system is not slow.system:
        raise ValueError("difference_std: the two designs must share one system")
    sys = slow.system
    order = sys.n + sys.r
    W = np.zeros((order, order))
    W[: sys.n, : sys.n] = np.asarray(Q, dtype=float)[: sys.n, : sys.n]
    A = scipy.linalg.block_diag(slow.error_matrix, fast.error_matrix)
    B = np.block([[-np.eye(order), slow.L_bar], [-np.eye(order), fast.L_bar]])
    P = scipy.linalg.solve_discrete_lyapunov(A, B @ scipy.linalg.block_diag(W, R) @ B.T)
    D = np.hstack([-np.eye(order), np.eye(order)])[sys.n :]
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", D, P, D), 0.0))


def noise_weighted_design(
    system: AugmentedSystem,
    noise_std,
    *,
    altitude_std: float | None = None,
    slow_rate: float | Mapping[str, float] | None = None,
    fast_rate: float | Mapping[str, float] | None = None,
    jump_sigmas: float = JUMP_SIGMAS,
    effectiveness_floor: float | None = EFFECTIVENESS_FLOOR,
    state_rate: float = 1e-4,
) -> PIObserverDesign:
    """The two-rate Kalman design for noisy outputs: slow and fast dual-LQR observers (:func:`kalman_weights`)
    that differ in the fault walk, the fast one's state taken over in a jump (module docstring).

    Parameters
    ----------
    system
        Observer's model and fault channels.
    noise_std
        Sensor noise of each output (m, rad).
    altitude_std
        The altitude noise (m) when the observer's z is the altitude filter's estimate of it: its kick
        (:func:`quadsim.agents.altitude_filter.altitude_estimate_kick`) replaces white noise on z. None: z as
        measured.
    slow_rate, fast_rate
        Fault walks (:func:`kalman_weights`'s ``fault_rate``); default :data:`SLOW_FAULT_RATE`, :data:`FAULT_RATE`.
    jump_sigmas
        Threshold in stationary standard deviations of the difference (:func:`difference_std`), on the channels
        whose walks differ.
    effectiveness_floor
        Thrust effectiveness below which the fast observer serves (:data:`EFFECTIVENESS_FLOOR`; None: never
        for that reason). Not used without the thrust among the fault channels.

    Returns
    -------
    PIObserverDesign
        The slow design with ``fast`` and ``jump_threshold`` set, or a plain one-rate design where the two walks
        are equal on every channel.
    """
    if not (np.isfinite(jump_sigmas) and jump_sigmas > 0):
        raise ValueError(f"jump_sigmas must be a finite number > 0, got {jump_sigmas!r}")
    if effectiveness_floor is not None and not (0 < effectiveness_floor < 1):
        raise ValueError(f"effectiveness_floor must be in (0, 1) or None, got {effectiveness_floor!r}")
    kick = None
    if altitude_std is not None:
        if not (np.isfinite(altitude_std) and altitude_std > 0):
            raise ValueError(f"altitude_std must be a finite number > 0 m or None, got {altitude_std!r}")
        kick = altitude_estimate_kick(system.plant.dt, float(altitude_std))
    slow_rate = SLOW_FAULT_RATE if slow_rate is None else slow_rate
    fast_rate = FAULT_RATE if fast_rate is None else fast_rate
    weights = {"state_rate": state_rate, "altitude_kick": kick}
    Q_s, R = kalman_weights(system, noise_std, fault_rate=slow_rate, **weights)
    Q_f, _ = kalman_weights(system, noise_std, fault_rate=fast_rate, **weights)
    slow = design_pi_observer(system, method="lqr", Q=Q_s, R=R)
    jumps = np.diag(Q_s)[system.n :] != np.diag(Q_f)[system.n :]
    if not jumps.any():
        return slow
    fast = design_pi_observer(system, method="lqr", Q=Q_f, R=R)
    threshold = np.where(jumps, jump_sigmas * difference_std(slow, fast, Q_s, R), np.inf)
    threshold.flags.writeable = False
    hold = int(np.ceil(np.log(0.01) / np.log(fast.spectral_radius)))  # the fast transient down to 1 %
    floor = effectiveness_floor if Channel.T in system.actuator_channels else None
    return dataclasses.replace(slow, fast=fast, jump_threshold=threshold, jump_hold=hold, effectiveness_floor=floor)


#: The libraries whose arithmetic a cached pole placement comes from (their versions key it).
_DESIGN_LIBRARIES = (f"numpy {np.__version__}", f"scipy {scipy.__version__}", f"control {control.__version__}")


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
    calls. The products are compiled sums in index order (:func:`quadsim.kernels.observer_update`), the same for
    every vehicle whatever N, on every machine.

    A two-rate design (``design.fast``) runs the fast observer beside it; ``serving_fast`` says, per vehicle,
    whether the last update returned the fast one's estimates (a jump, or a thrust effectiveness below the floor).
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
        self._fast_update = self._threshold = None
        if design.fast is not None:
            fast = design.fast
            if fast.system is not sys or design.jump_threshold is None:
                raise ValueError("PIObserver: a two-rate design needs a fast design of the same system and thresholds")
            self._fast_update = np.ascontiguousarray(np.hstack([fast.error_matrix, self._gamma, fast.L_bar]))
            self._threshold = np.asarray(design.jump_threshold, dtype=float)
        self._floor = design.effectiveness_floor if self._fast_update is not None else None
        if self._floor is not None:
            if Channel.T not in sys.actuator_channels:
                raise ValueError("PIObserver: effectiveness_floor needs the thrust among the fault channels")
            self._thrust = self._no + sys.channels.index(Channel.T)  # f_hat_T in xi; u_T is u[..., 0]
        if sys.has_filter:
            M = sys.M
            self._IM = np.ascontiguousarray(np.eye(M.shape[0]) - M, dtype=float)
            self._M = np.ascontiguousarray(M, dtype=float)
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
            self._xi, self._z, self.serving_fast, self._hold = xi, z, np.False_, np.int64(0)
        elif ids is None:
            self._xi, self._z = np.tile(xi, (self.n, 1)), np.tile(z, (self.n, 1))
            self.serving_fast, self._hold = np.zeros(self.n, dtype=bool), np.zeros(self.n, dtype=np.int64)
        else:
            self._xi[ids], self._z[ids], self.serving_fast[ids], self._hold[ids] = xi, z, False, 0
        if self._fast_update is not None:
            if self.n is None or ids is None:
                self._xi_fast = self._xi.copy()
            else:
                self._xi_fast[ids] = xi

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int] | None:
        """(update matrix [Phi | Gamma | L_bar], the estimates xi (N, n + r), u_trim, n) of :func:`~quadsim.kernels.
        observer_update` for a caller that runs the update inside a larger kernel (the closed loop's
        :func:`~quadsim.kernels.end_chain`) and then gives the new estimates to :meth:`take_estimates`; None where
        the update is more than that kernel (the sensor-fault filter, the fast observer) or the observer is of one
        vehicle's 1-D arrays."""
        if self.system.has_filter or self._fast_update is not None or self.n is None:
            return None
        return self._update, self._xi, self._u_trim, self._no

    def take_estimates(self, xi: np.ndarray) -> None:
        """The estimates xi_{k+1} (N, n + r) of a period updated by :func:`~quadsim.kernels.observer_update` from
        :meth:`kernel_arrays` (what :meth:`update` stores)."""
        self._xi = xi

    def clear_faults(self, ids: np.ndarray | None = None) -> None:
        """Zero the fault estimates f_hat of every vehicle, or of rows ``ids``, keeping the state estimate: after
        the loop reconfigured around an isolated fault (``SimulationConfig.reallocate="isolated"``), what the old
        estimate compensated is no longer there to compensate."""
        rows = ... if ids is None or self.n is None else ids
        self._xi[rows, self._no :] = 0.0
        if self._fast_update is not None:
            self._xi_fast[rows, self._no :] = 0.0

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
        u = np.asarray(u, dtype=float)
        y = np.asarray(y, dtype=float)
        rows = (-1, u.shape[-1])  # one vehicle's 1-D arrays as one row: the kernels take (N, ...) rows
        u2, xi2 = u.reshape(rows), self._xi.reshape(-1, self._xi.shape[-1])
        if self.system.has_filter:
            y_o = self._z
            z = np.empty(y_o.shape)
            kernels.output_filter(self._IM, self._M, y_o.reshape(-1, y_o.shape[-1]), y.reshape(-1, y.shape[-1]),
                                  z.reshape(-1, z.shape[-1]))  # fmt: skip
            self._z = z
        else:
            y_o = y
        y_o2 = y_o.reshape(-1, y_o.shape[-1])
        xi = np.empty(self._xi.shape)
        kernels.observer_update(self._update, xi2, u2, self._u_trim, y_o2, xi.reshape(xi2.shape))
        self._xi = xi
        if self._fast_update is not None:
            fast = np.empty(self._xi_fast.shape)
            kernels.observer_update(self._fast_update, self._xi_fast.reshape(xi2.shape), u2, self._u_trim, y_o2,
                                    fast.reshape(xi2.shape))  # fmt: skip
            self._xi_fast = fast
            gap = np.abs(self._xi_fast[..., self._no :] - self._xi[..., self._no :])
            jump = np.any(gap > self._threshold, axis=-1)
            self._hold = np.where(jump, self.design.jump_hold + 1, np.maximum(self._hold - 1, 0))
            self.serving_fast = self._hold > 0
            if self._floor is not None:  # a large loss of effectiveness: the fast one keeps the loop stable
                thrust = u[..., 0]
                self.serving_fast |= (thrust > 0) & (thrust + self._xi_fast[..., self._thrust] < self._floor * thrust)
            self._xi = np.where(self.serving_fast[..., None], self._xi_fast, self._xi)
        return self._xi[..., : self._n].copy(), self._xi[..., self._no :].copy()
