"""PID control of z, phi, theta and psi through the feedback linearisation of eq (27).

Each channel sees, after :func:`quadsim.control.feedback_linearization.generalised_input`, the plant
``s_ddot = -a s_dot + v`` with a = Az/m, Ar/Ixx, Ar/Iyy, Ar/Izz (1/s). :class:`PID` drives one channel:

    v_k = Kp e_k + Ki I_k - Kd d_k,     e = r - y,     I_{k+1} = I_k + e_k dt

* derivative on measurement: d_k is the filtered rate of the *measurement* (first-order filter, time constant
  ``derivative_tau``), so a set-point step does not kick the output; or, where the caller has an estimate of the
  rate (``update(..., rate=)``, e.g. the climb rate of :class:`~quadsim.agents.altitude_filter.AltitudeFilter`),
  that estimate, as a flight controller takes its rate term from its estimator rather than from a differentiated
  noisy output. :func:`design_pid` places the poles of state feedback on [s, s_dot, xi], so a rate that equals the
  true one realises the design exactly; the differentiated measurement only approximates it (a lag of about
  ``derivative_tau`` + dt / 2);
* anti-windup by conditional integration: the integral does not grow while the output sits at a limit and
  the error pushes further into it;
* output limits on v (m/s^2 or rad/s^2), chosen inside what the rotors can deliver at hover.

Gains come from pole placement (:func:`design_pid`, python-control ``place``) on the zero-order-hold model of the
channel augmented with the error integral, poles at exp(-w dt), exp(-1.25 w dt), exp(-1.5 w dt) for a chosen
bandwidth w. Defaults (:data:`DEFAULT_BANDWIDTH`): 3 rad/s on z, 12 rad/s on phi and theta, 8 rad/s on psi.
The step responses these give on the MuJoCo plant are measured by ``tests/test_pid.py`` and listed in the README.

Airframes: what the design leaves out, the loop has
-------------------------------------------------------
The placement sees the channel alone; the loop also has the derivative filter (``derivative_tau``) and, on an
airframe with motor dynamics, the rotors' first-order lag (``tau = max(tau_up, tau_down)``, the slower way). With
them the poles move: :func:`channel_poles` gives the discrete closed loop as it is flown (ZOH channel with the lag,
the PID exactly as :class:`PID` runs it; python-control's ``feedback``), and :func:`damping_ratio` its least
damping ratio. For an :class:`~quadsim.physics.airframe.Airframe` each channel's bandwidth is the largest of
w, 0.98 w, 0.98^2 w, ... whose closed loop has every pole damped by at least :data:`MIN_DAMPING_RATIO`
(:func:`damped_bandwidth`). Measured: the Firefly and Hummingbird (25 ms down) at the defaults have roll poles
outside the unit circle (zeta -0.15: a limit cycle that only the output limits bound), and fly at 4.3 rad/s on the
angles; the Crazyflie X (no lag, light rigid-body damping) at 9.0 rad/s on roll and pitch. The plus quad of
:class:`QuadParams` (the paper's, Luukkonen's) keeps the defaults, so that every published number stays as it is.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np
from scipy.signal import cont2discrete

from quadsim import kernels
from quadsim.control.feedback_linearization import channel_damping, generalised_input
from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams, RigidBodyParams, stack_params

__all__ = [
    "AXES",
    "DEFAULT_BANDWIDTH",
    "MIN_DAMPING_RATIO",
    "PID",
    "AttitudeAltitudePID",
    "PIDGains",
    "airframe_authority",
    "channel_poles",
    "damped_bandwidth",
    "damping_ratio",
    "default_limits",
    "design_pid",
]

AXES = ("z", "phi", "theta", "psi")
#: The angle channels (errors and increments wrap at +-pi).
ANGLE_AXES = ("phi", "theta", "psi")
#: Closed-loop bandwidth of each channel (rad/s) for :func:`design_pid`.
DEFAULT_BANDWIDTH = {"z": 3.0, "phi": 12.0, "theta": 12.0, "psi": 8.0}
#: The least damping ratio an airframe's channel loop may have, motor lag and derivative filter included.
MIN_DAMPING_RATIO = 0.3
#: The derivative filter's time constant (s) of :class:`PIDGains` by default.
DERIVATIVE_TAU = 0.02


@dataclass(frozen=True, kw_only=True)
class PIDGains:
    """Gains and limits of one channel, or arrays of them (one per channel or vehicle). Units: v in m/s^2 (z) or
    rad/s^2 (angles); e in m or rad."""

    kp: float | np.ndarray
    ki: float | np.ndarray
    kd: float | np.ndarray
    output_min: float | np.ndarray
    output_max: float | np.ndarray
    derivative_tau: float | np.ndarray = DERIVATIVE_TAU  # s

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "output_min", "output_max", "derivative_tau"):
            value = getattr(self, name)
            if not np.all(np.isfinite(value)):
                raise ValueError(f"PIDGains.{name} must be finite, got {value!r}")
        if np.any(np.asarray(self.derivative_tau) < 0):
            raise ValueError(f"PIDGains.derivative_tau must be >= 0 s, got {self.derivative_tau!r}")
        if not np.all(np.asarray(self.output_min) < self.output_max):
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


def channel_poles(
    kp: float, ki: float, kd: float, *, damping: float, dt: float, motor_tau: float = 0.0,
    derivative_tau: float = DERIVATIVE_TAU,
) -> np.ndarray:  # fmt: skip
    """Poles (z-plane) of one channel's closed loop as it is flown: the channel ``s_ddot = -damping s_dot + f``
    with the rotors' lag ``tau f_dot = v - f`` (none for ``motor_tau = 0``), zero-order hold over ``dt``, under
    :class:`PID` with r = 0:

        v_k = -(Kp + Ki dt / (z - 1) + Kd (alpha / dt) (z - 1) / (z - 1 + alpha)) y_k,   alpha = dt / (tau_d + dt)

    (the integral of the errors before k, the first-order filtered difference of the measurement).
    """
    if motor_tau > 0:
        a = [[0.0, 1.0, 0.0], [0.0, -damping, 1.0], [0.0, 0.0, -1.0 / motor_tau]]
        b = [[0.0], [0.0], [1.0 / motor_tau]]
        c = [[1.0, 0.0, 0.0]]
    else:
        a, b, c = [[0.0, 1.0], [0.0, -damping]], [[0.0], [1.0]], [[1.0, 0.0]]
    channel = control.c2d(control.ss(a, b, c, 0.0), dt, method="zoh")
    alpha = dt / (derivative_tau + dt)
    z = control.tf([1.0, 0.0], [1.0], dt)
    pid = kp + ki * dt / (z - 1) + kd * (alpha / dt) * (z - 1) / (z - 1 + alpha)
    return np.asarray(control.feedback(channel, pid).poles())


def damping_ratio(poles: np.ndarray, dt: float) -> float:
    """The least damping ratio zeta = -Re(s) / |s| of discrete poles p, s = ln(p) / dt (poles at z = 0, which
    settle in one step, are left out); negative for a pole outside the unit circle."""
    p = np.asarray(poles, dtype=complex)
    s = np.log(p[np.abs(p) > 1e-12]) / dt
    return float(np.min(-s.real / np.abs(s))) if s.size else 1.0


def damped_bandwidth(
    damping: float, bandwidth: float, dt: float, *, motor_tau: float = 0.0, derivative_tau: float = DERIVATIVE_TAU,
    min_damping: float = MIN_DAMPING_RATIO,
) -> float:  # fmt: skip
    """The largest of ``bandwidth`` * 0.98^k (k = 0, 1, ...) whose :func:`design_pid` gains give a closed loop
    (:func:`channel_poles`, with the lag and the derivative filter) damped by at least ``min_damping``.

    Raises ValueError when none down to a hundredth of ``bandwidth`` is (a lag too slow for the control period).
    """
    w = float(bandwidth)
    while w >= bandwidth / 100:
        gains = design_pid(damping, w, dt)
        poles = channel_poles(*gains, damping=damping, dt=dt, motor_tau=motor_tau, derivative_tau=derivative_tau)
        if damping_ratio(poles, dt) >= min_damping:
            return w
        w *= 0.98
    raise ValueError(
        f"no bandwidth in [{bandwidth / 100:g}, {bandwidth:g}] rad/s damps the channel (damping {damping:g} 1/s, motor "
        f"tau {motor_tau:g} s, derivative tau {derivative_tau:g} s, dt {dt:g} s) by zeta >= {min_damping:g}"
    )


def default_limits(params: QuadParams | Airframe) -> dict[str, tuple[float, float]]:
    """Virtual-acceleration limits per channel: half of what the rotors can add to hover on that channel.

    Plus quad (:class:`QuadParams`): z: total thrust between 0.2 and 1.8 times hover (v_z in [-0.8 g, 0.8 g]);
    phi, theta: half the torque of one rotor pair at full differential thrust; psi: half the yaw torque of all four
    rotors at full differential, each divided by the axis' moment of inertia (rad/s^2).

    Any airframe (:class:`~quadsim.physics.airframe.Airframe`, :func:`airframe_authority`): half the largest torque
    its rotors make about each axis at hover thrust with the other torques zero, within the rotor limits (from the
    effectiveness matrix B, not from L and b/k), over the axis' moment of inertia; v_z within [-0.8 g, 0.8 g] and
    within what the rotors' summed limits allow. For the paper's quad these are the plus-quad numbers above (to
    round-off: ``tests/test_airframe_loop.py``).
    """
    if isinstance(params, Airframe):
        return _airframe_limits(params)
    hover = params.hover_thrust / 4
    spare = min(hover - params.thrust_min, params.thrust_max - hover)
    roll = 0.5 * params.L * 2 * spare / params.Ixx
    pitch = 0.5 * params.L * 2 * spare / params.Iyy
    yaw = 0.5 * params.yaw_per_thrust * 4 * spare / params.Izz
    return {"z": (-0.8 * params.g, 0.8 * params.g), "phi": (-roll, roll), "theta": (-pitch, pitch), "psi": (-yaw, yaw)}


@functools.lru_cache(maxsize=64)
def airframe_authority(airframe: Airframe) -> tuple[float, float, float]:
    """The largest torque (tau_x, tau_y, tau_z) (N m) the airframe's rotors make about each body axis, alone, at
    hover thrust: for axis j, ``min(max tau_j, -min tau_j)`` over rotor thrusts f with ``B f = [m g, tau_j e_j]``
    and ``thrust_min <= f <= thrust_max`` (a linear programme on the effectiveness matrix B, scipy ``linprog``).

    For the plus quad this is today's ``2 L spare`` (roll, pitch) and ``4 (b/k) spare`` (yaw), spare = min(m g / 4
    - f_min, f_max - m g / 4): the pair (or the four rotors) moved apart by the spare thrust each.
    """
    from scipy.optimize import linprog

    B, n = airframe.effectiveness(), airframe.n_rotors
    bounds = [(lo, hi) for lo, hi in zip(airframe.thrust_min, airframe.thrust_max, strict=True)] + [(None, None)]
    out = []
    for j in (1, 2, 3):
        a_eq = np.zeros((4, n + 1))
        a_eq[:, :n] = B
        a_eq[j, n] = -1.0  # B_j f - t = 0: t is the torque about axis j
        b_eq = airframe.hover_wrench
        reach = []
        for sign in (-1.0, 1.0):  # maximise t, then -t
            cost = np.zeros(n + 1)
            cost[n] = -sign
            res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
            if res.status != 0:
                raise ValueError(f"airframe {airframe.name!r}: no rotor thrusts hold hover ({res.message})")
            reach.append(float(sign * res.x[n]))
        out.append(max(0.0, min(reach)))
    return tuple(out)


def _airframe_limits(airframe: Airframe) -> dict[str, tuple[float, float]]:
    """:func:`default_limits` of an airframe (its docstring)."""
    moments = np.diag(airframe.inertia_matrix)
    roll, pitch, yaw = (
        float(0.5 * tau / moment) for tau, moment in zip(airframe_authority(airframe), moments, strict=True)
    )
    m, g = airframe.mass, airframe.g
    up = min(0.8 * g, float(airframe.thrust_max.sum()) / m - g)
    down = max(-0.8 * g, float(airframe.thrust_min.sum()) / m - g)
    return {"z": (down, up), "phi": (-roll, roll), "theta": (-pitch, pitch), "psi": (-yaw, yaw)}


class PID:
    """Discrete PID with derivative on measurement, conditional-integration anti-windup and limits.

    ``update(reference, measurement, rate=None)`` once per control period ``dt`` returns the virtual acceleration.
    ``rate`` (same shape as the measurement, or None) replaces the differentiated measurement in the derivative term
    where it is finite (NaN: no estimate there, the differentiated measurement is used). Gains,
    limits, references and measurements may be numbers (one channel) or arrays of one shape (many channels or
    vehicles, e.g. (N, 4)): every operation is elementwise, so each element follows the scalar law exactly.
    ``angle`` (a bool, or a bool array broadcasting to that shape; fixed at construction) wraps the error and the
    measured increment to [-pi, pi) (for yaw across +-pi).
    """

    def __init__(self, gains: PIDGains, dt: float, *, angle: bool | np.ndarray = False) -> None:
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        self.gains = gains
        self.dt = float(dt)
        self.angle = np.asarray(angle, dtype=bool)
        self._alpha = dt / (np.asarray(gains.derivative_tau, dtype=float) + dt)
        self.reset()

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Clear the integral and the derivative filter: of every element, or of rows ``ids`` of the leading axis.

        The state takes the shape of the first measurement after a full reset (gains broadcast against it).
        """
        if ids is None or self.integral is None:
            self.integral = self.rate = self._last = self._started = None
            self.saturated = np.zeros((), dtype=bool)
            return
        for state in (self.integral, self.rate, self._last, self._started, self.saturated):
            state[ids] = 0

    def update(self, reference, measurement, rate=None):
        """One control period: v = Kp e + Ki I - Kd d, clipped to the limits (class docstring; the arithmetic,
        compiled over the elements, is :func:`quadsim.kernels.pid_update`)."""
        measurement = np.asarray(measurement, dtype=float)
        if self.integral is None:
            self._allocate(measurement.shape)
        shape = self.integral.shape
        has_rate = rate is not None
        out, saturated = np.empty(shape), np.empty(shape, dtype=bool)
        kernels.pid_update(
            _flat(reference, shape),
            _flat(measurement, shape),
            _flat(rate, shape) if has_rate else _NO_RATE,
            has_rate,
            *self._flat_gains,
            self.dt,
            self.integral.reshape(-1),
            self.rate.reshape(-1),
            self._last.reshape(-1),
            self._started.reshape(-1),
            out.reshape(-1),
            saturated.reshape(-1),
        )  # fmt: skip (the state's flat views, taken here: a copied PID's state stays its own)
        self.saturated = saturated
        return out if out.ndim else float(out)

    def kernel_arrays(self, shape: tuple[int, ...]) -> tuple | None:
        """What :func:`quadsim.kernels.pid_update` takes of this PID for measurements of ``shape``, after the
        measurement and before ``out``: (angle, kp, ki, kd, v_min, v_max, alpha) flat, dt, and flat views of the
        state (integral, filtered rate, last measurement, started), the state allocated on first use; None when the
        state has another shape. For a caller that runs the PID inside a larger kernel (the closed loop's
        :func:`~quadsim.kernels.control_chain`), which then sets :attr:`saturated`."""
        if self.integral is None:
            self._allocate(shape)
        if self.integral.shape != shape:
            return None
        state = (self.integral, self.rate, self._last, self._started)
        views = self.__dict__.get("_kernel_views")
        # the views of last time while they are views of this state (a reset or a copy of the PID makes new arrays,
        # and a copied view is no view: both take new ones)
        if views is None or any(v.base is not a for v, a in zip(views[-4:], state, strict=True)):
            views = (*self._flat_gains, self.dt, *(a.reshape(-1) for a in state))
            self._kernel_views = views
        return views

    def _allocate(self, measurement_shape: tuple[int, ...]) -> None:
        """The state (zeros, not started; C-contiguous, updated in place through flat views) in the shape of
        measurements, gains and the angle mask broadcast, and the mask, gains, limits and filter constants broadcast
        to it, flat, as the kernel takes them."""
        g = self.gains
        shape = np.broadcast_shapes(measurement_shape, np.shape(g.kp), self.angle.shape)
        self.integral, self.rate, self._last = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self._started = np.zeros(shape, dtype=bool)
        self._flat_gains = tuple(
            np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=dtype), shape)).reshape(-1)
            for x, dtype in (
                (self.angle, bool), (g.kp, float), (g.ki, float), (g.kd, float), (g.output_min, float),
                (g.output_max, float), (self._alpha, float),
            )
        )  # fmt: skip


#: The kernel's ``rate`` where the caller gives none (not read).
_NO_RATE = np.empty(0)


def _flat(value, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` (float64) broadcast to ``shape``, as a flat array (a view where it already has that shape and is
    contiguous)."""
    if type(value) is np.ndarray and value.shape == shape and value.dtype == np.float64 and value.flags.c_contiguous:
        return value.reshape(-1)  # the loop's (N, 4) rows: a view, without the conversions below
    value = np.asarray(value, dtype=float)
    if value.shape != shape:
        value = np.broadcast_to(value, shape)
    return np.ascontiguousarray(value).reshape(-1)


class AttitudeAltitudePID:
    """PID on z, phi, theta, psi with eq (27): reference and measurement y = [z, phi, theta, psi] in, u out.

    One vehicle takes and returns (4,) arrays, N vehicles (N, 4), each with its own state (shaped by the first
    measurement after a reset); with a sequence of ``params``, each vehicle has its own gains, limits and eq-(27)
    constants.

    Parameters
    ----------
    params
        Vehicle parameters (mass and inertia for eq 27, damping rates and rotor limits for the design): one
        :class:`QuadParams` or :class:`~quadsim.physics.airframe.Airframe`, or one per vehicle (eq 27 and the gains
        from the airframe's rigid body, :meth:`~quadsim.physics.airframe.Airframe.rigid_body`; the limits from its
        rotors, :func:`default_limits`).
    dt
        Control period (s).
    bandwidth
        Per-channel closed-loop bandwidth (rad/s) overriding :data:`DEFAULT_BANDWIDTH`.
    n
        Number of vehicles when ``params`` is one QuadParams shared by all (default: gains of one vehicle,
        broadcast over however many rows the measurements have; ``len(params)`` for a sequence).
    """

    def __init__(
        self,
        params: QuadParams | Sequence[QuadParams],
        dt: float = 0.01,
        *,
        bandwidth: dict[str, float] | None = None,
        n: int | None = None,
    ) -> None:
        bw = DEFAULT_BANDWIDTH | (bandwidth or {})
        unknown = sorted(set(bw) - set(AXES))
        if unknown:
            raise ValueError(f"bandwidth keys must be among {AXES}, got {unknown}")
        single = isinstance(params, QuadParams | Airframe)
        if n is None and not single:
            n = len(params)
        self.n = n
        vehicles = (params,) * (n or 1) if single else tuple(params)
        bodies = [_body(p) for p in vehicles]
        self.stack = stack_params(bodies, n or 1)
        self.params = self.stack if n is not None else bodies[0]
        self.dt = dt
        rows = np.array([_channel_gains(p, dt, tuple(sorted(bw.items()))) for p in vehicles])  # (N, 5, 4)
        table = rows if n is not None else rows[0]
        kp, ki, kd, lo, hi = np.moveaxis(table, -2, 0)
        gains = PIDGains(kp=kp, ki=ki, kd=kd, output_min=lo, output_max=hi)
        self.pid = PID(gains, dt, angle=np.array([a == "psi" for a in AXES]))

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Clear the state of vehicles ``ids`` (default: all)."""
        self.pid.reset(ids)

    def virtual_acceleration(
        self, reference: np.ndarray, y: np.ndarray, *, rates: np.ndarray | None = None
    ) -> np.ndarray:
        """v = [v_z, v_phi, v_theta, v_psi] of the four PIDs (m/s^2, rad/s^2), (4,) or (N, 4).

        ``rates`` (shape of ``y``, optional): estimated rates [z_dot, phi_dot, theta_dot, psi_dot] (m/s, rad/s) for
        the derivative terms, NaN where there is none (that channel differentiates its measurement). The closed loop
        passes the altitude filter's climb rate on z where the altitude is noisy and ``SimulationConfig.altitude_rate``
        is set (the Controller protocol).
        """
        return self.pid.update(reference, y, rate=rates)

    def update(self, reference: np.ndarray, y: np.ndarray, *, rates: np.ndarray | None = None) -> np.ndarray:
        """u = [T, tau_phi, tau_theta, tau_psi] (N, N m) for set-point ``reference`` and measurement ``y``."""
        v = self.virtual_acceleration(reference, y, rates=rates)
        return generalised_input(v, np.asarray(y)[..., 1:4], self.params)


def _body(params: QuadParams | Airframe) -> QuadParams | RigidBodyParams:
    """What eq (27) needs of a vehicle: the QuadParams themselves, or an airframe's rigid body."""
    if isinstance(params, Airframe):
        return params.rigid_body()
    if not isinstance(params, QuadParams):
        raise ValueError(f"AttitudeAltitudePID: params must be QuadParams or Airframe, got {type(params).__name__}")
    return params


@functools.lru_cache(maxsize=256)
def _channel_gains(params: QuadParams | Airframe, dt: float, bandwidth: tuple[tuple[str, float], ...]) -> np.ndarray:
    """(5, 4) rows kp, ki, kd, output_min, output_max of the four channels (design once per parameter set); an
    airframe's bandwidths as :func:`damped_bandwidth` lowers them (module docstring)."""
    bw = dict(bandwidth)
    limits = default_limits(params)
    damping = dict(zip(AXES, channel_damping(_body(params)), strict=True))
    table = np.zeros((5, 4))
    for j, axis in enumerate(AXES):
        w = bw[axis]
        if isinstance(params, Airframe):
            tau = max(params.tau_up, params.tau_down)
            w = damped_bandwidth(damping[axis], w, dt, motor_tau=tau)
        table[:3, j] = design_pid(damping[axis], w, dt)
        table[3:, j] = limits[axis]
    return table
