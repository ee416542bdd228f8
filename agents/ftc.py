"""Fault-tolerant compensation (paper §III, Fig. 2) and a verification loop on the linear plant.

:class:`FaultTolerantCompensator` feeds the PI observer's fault estimates back:

    u   = u_cmd - f_a_hat    (input side: what is sent to the (faulty) actuators)
    y_c = y_f  - f_s_hat     (output side: what the controllers see)

so that, once f_hat = f, the actuators deliver u_f = u + f_a = u_cmd and the controllers see y_c = y: the faulty
loop behaves as the fault-free one.

The multiplicative part
-----------------------
With s_f = alpha s + beta the fault f = (alpha - 1) s + beta depends on the compensated signal itself, so the
compensation and the fault form a loop. On the input side f_k = (alpha - 1)(u_cmd,k - f_a_hat,k) + beta; the
observer is fed the compensated u_k (:class:`~quadsim.agents.pi_observer.PIObserver` estimates the fault relative to the
input it is told about), so its estimate follows f through the transfer H(z) of the estimation-error dynamics
(DC gain I). At the fixed point f_hat = f gives f = ((alpha - 1) u_cmd + beta) / alpha, which exists for
alpha > 0, and u_f = u_cmd exactly. The loop f_hat -> f has static gain (1 - alpha); it converges when
|1 - alpha| ||H||_inf < 1 (small-gain theorem), i.e. for every alpha in (0, 2) when ||H||_inf <= 1, and at least
for alpha in :func:`guaranteed_alpha_range`. Assumed: alpha constant between onsets, alpha > 0 (alpha = 0 removes
the channel, nothing can compensate it), no actuator saturation (the compensated command stays within the rotor
limits; on the vehicle the compensated thrust is about m g / alpha, beyond the 4 k omega_max^2 = 11.9 N of the
``paper`` preset for alpha < ~0.39), and the fault channels pass the estimability checks of
:mod:`quadsim.control.augmented`.
The default pole-placement design has ||H||_inf = 1.0 (measured), so the small-gain range is the whole of (0, 2);
the loop settles more slowly as alpha -> 0 or 2 (the contraction factor per observer time constant is
|1 - alpha|). The same argument holds on the output side with y in place of u.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadsim.agents.pi_observer import PIObserver, PIObserverDesign
from quadsim.control.augmented import AugmentedSystem
from quadsim.faults import ChannelGroup, FaultSchedule
from quadsim.physics.linear_model import DiscreteLinearModel

__all__ = [
    "FaultTolerantCompensator",
    "LinearLoopResult",
    "basic_index",
    "fault_estimate_gain",
    "guaranteed_alpha_range",
    "nominal_controller",
    "run_linear_loop",
]


class FaultTolerantCompensator:
    """The compensator of Fig. 2 for the fault channels of an augmented system.

    Parameters
    ----------
    system
        Gives the fault channels and the layout of f_hat = [f_a (actuator channels), f_s (sensor channels)].
    enabled
        Compensation on (True) or a pass-through (False); switch with :attr:`enabled` at any time.
    """

    def __init__(self, system: AugmentedSystem, *, enabled: bool = True) -> None:
        self.enabled = bool(enabled)
        self._a_idx = np.array([c.index for c in system.actuator_channels], dtype=int)
        self._s_idx = np.array([c.index for c in system.sensor_channels], dtype=int)
        #: Indices in u and in y of the channels it compensates.
        self.actuator_indices, self.sensor_indices = self._a_idx, self._s_idx
        self._ra = len(self._a_idx)
        self._r = self._ra + len(self._s_idx)
        # The same indices as slices where they are consecutive (e.g. all four actuator channels): an in-place
        # subtraction on a view instead of a gather and a scatter, the same elements and the same arithmetic.
        self._a_sel, self._s_sel = basic_index(self._a_idx), basic_index(self._s_idx)

    def _check(self, f_hat: np.ndarray) -> np.ndarray:
        f_hat = np.asarray(f_hat, dtype=float)
        if f_hat.shape[-1:] != (self._r,):
            raise ValueError(
                f"f_hat must have shape ({self._r},) or (N, {self._r}) (actuator then sensor channels), "
                f"got {f_hat.shape}"
            )
        return f_hat

    def input(self, u_cmd: np.ndarray, f_hat: np.ndarray) -> np.ndarray:
        """u = u_cmd - f_a_hat on the faulty actuator channels (N, N m); u_cmd unchanged when disabled.
        One vehicle (4,) or N vehicles (N, 4) with f_hat (N, r)."""
        u = np.array(u_cmd, dtype=float)
        if self.enabled and self._ra:
            u[..., self._a_sel] -= self._check(f_hat)[..., : self._ra]
        return u

    def output(self, y_f: np.ndarray, f_hat: np.ndarray) -> np.ndarray:
        """y_c = y_f - f_s_hat on the faulty sensor channels (m, rad); y_f unchanged when disabled."""
        y = np.array(y_f, dtype=float)
        if self.enabled and len(self._s_idx):
            y[..., self._s_sel] -= self._check(f_hat)[..., self._ra :]
        return y


def basic_index(index: np.ndarray) -> slice | np.ndarray:
    """``index`` (1-D integers) as a slice when it is a run of consecutive integers, else unchanged: both select the
    same elements, but ``a[..., slice]`` is a view where ``a[..., array]`` is a gather (a microsecond or two per call
    at a few vehicles, in the control loop)."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def fault_estimate_gain(design: PIObserverDesign, *, n_freq: int = 512) -> float:
    """||H||_inf of the transfer from the true fault f to its estimate f_hat (frequency grid on the unit circle).

    With e_{k+1} = Phi e_k + I_bar eps_k, eps_k = f_{k+1} - f_k and f_hat = f - e_f:
    H(z) = I - [0 I] (zI - Phi)^{-1} I_bar (z - 1).
    """
    phi = design.error_matrix
    n_o, r = design.system.n, design.system.r
    i_bar = np.vstack([np.zeros((n_o, r)), np.eye(r)])
    gain = 0.0
    eye = np.eye(phi.shape[0])
    for w in np.linspace(0.0, np.pi, n_freq):
        z = np.exp(1j * w)
        G = np.linalg.solve(z * eye - phi, i_bar)[n_o:] * (z - 1.0)
        gain = max(gain, float(np.linalg.norm(np.eye(r) - G, 2)))
    return gain


def guaranteed_alpha_range(design: PIObserverDesign) -> tuple[float, float]:
    """Range of alpha for which the small-gain argument (module docstring) guarantees a converging loop."""
    g = fault_estimate_gain(design)
    return max(0.0, 1.0 - 1.0 / g), 1.0 + 1.0 / g


@dataclass(frozen=True)
class LinearLoopResult:
    """Time series of :func:`run_linear_loop` (k = 0 .. N-1; f and f_hat in the order of the fault channels)."""

    t: np.ndarray
    y: np.ndarray
    y_ref: np.ndarray
    f: np.ndarray
    f_hat: np.ndarray
    u: np.ndarray

    @property
    def tracking_error(self) -> np.ndarray:
        """r - y with the *true* output y (N x 4)."""
        return self.y_ref - self.y


def nominal_controller(
    plant: DiscreteLinearModel,
    *,
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    observer_poles: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A simple stabilising output-feedback controller for :func:`run_linear_loop`: (K, L).

    K = ``control.dlqr(A, B, Q, R)`` (default Q = diag(10 I_4, I_4), R = diag(1, 100, 100, 100)), and the nominal
    Luenberger gain L = ``place(A^T, C^T, poles)^T`` (default poles 0.60 .. 0.75, distinct).
    """
    import control

    Q = np.diag([10.0] * 4 + [1.0] * 4) if Q is None else Q
    R = np.diag([1.0, 100.0, 100.0, 100.0]) if R is None else R
    poles = np.linspace(0.60, 0.75, plant.n) if observer_poles is None else observer_poles
    K, _, _ = control.dlqr(plant.A, plant.B, Q, R)
    L = np.asarray(control.place(plant.A.T, plant.C.T, poles)).T
    return np.asarray(K), L


def run_linear_loop(
    plant: DiscreteLinearModel,
    *,
    design: PIObserverDesign,
    controller_gain: np.ndarray,
    state_observer_gain: np.ndarray,
    schedule: FaultSchedule | None,
    reference: Callable[[float], np.ndarray],
    t_end: float,
    compensate: bool = True,
) -> LinearLoopResult:
    """Closed loop of Fig. 2 on the linear discrete plant, one iteration per control period.

    The controller is a state feedback u_cmd = u_trim - K (x_c - [r, 0]) on a nominal (fault-unaware) Luenberger
    observer driven by (u_cmd, y_c), so that it sees the faults exactly as a real output-feedback controller would;
    the PI observer is driven by the compensated u and the faulty y_f. Per period k::

        y_f = fault(C x);  y_c = y_f - f_s_hat;  u_cmd = u_trim - K (x_c - x_ref);  u = u_cmd - f_a_hat
        u_f = fault(u);    x <- A x + B (u_f - u_trim);  PI observer.update(u, y_f);  x_c <- nominal(u_cmd, y_c)

    Parameters
    ----------
    plant
        Discrete plant (x = [z, phi, theta, psi, w, p, q, r], physical input u_trim + deviation).
    design
        PI observer design (fault channels included).
    controller_gain
        K (m x n), e.g. from ``control.dlqr``.
    state_observer_gain
        L (n x p) of the nominal observer x_c <- A x_c + B du + L (y_c - C x_c).
    schedule
        Faults (physical signals: total thrust T), or None for the fault-free run.
    reference
        t (s) -> r(t) = [z, phi, theta, psi] set-point (m, rad).
    t_end
        Duration (s).
    compensate
        FTC on or off.
    """
    A, B, C = plant.A, plant.B, plant.C
    K = np.asarray(controller_gain, dtype=float)
    L = np.asarray(state_observer_gain, dtype=float)
    n_steps = round(t_end / plant.dt)
    sys = design.system
    pi = PIObserver(design)
    ftc = FaultTolerantCompensator(sys, enabled=compensate)
    if schedule is not None:
        schedule.reset()
    a_idx = [c.index for c in sys.actuator_channels]
    s_idx = [c.index for c in sys.sensor_channels]
    x = np.zeros(plant.n)
    xc = np.zeros(plant.n)
    out = {k: np.zeros((n_steps, 4)) for k in ("y", "y_ref", "u")}
    f_true = np.zeros((n_steps, sys.r))
    f_est = np.zeros((n_steps, sys.r))
    t_arr = np.arange(n_steps) * plant.dt
    trim = plant.u_trim
    for k in range(n_steps):
        t = k * plant.dt
        y = C @ x
        y_f, f_s = (y, np.zeros(4)) if schedule is None else schedule.apply(t, ChannelGroup.SENSOR, y)
        f_hat = pi.f_hat
        y_c = ftc.output(y_f, f_hat)
        r = np.asarray(reference(t), dtype=float)
        x_ref = np.concatenate([r, np.zeros(4)])
        u_cmd = trim - K @ (xc - x_ref)
        u = ftc.input(u_cmd, f_hat)
        u_f, f_a = (u, np.zeros(4)) if schedule is None else schedule.apply(t, ChannelGroup.ACTUATOR, u)
        out["y"][k], out["y_ref"][k], out["u"][k] = y, r, u_f
        f_true[k] = np.concatenate([f_a[a_idx], f_s[s_idx]])
        f_est[k] = f_hat
        x = A @ x + B @ (u_f - trim)
        pi.update(u, y_f)
        xc = A @ xc + B @ (u_cmd - trim) + L @ (y_c - C @ xc)
    return LinearLoopResult(t=t_arr, y=out["y"], y_ref=out["y_ref"], f=f_true, f_hat=f_est, u=out["u"])
