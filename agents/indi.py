"""INDI: incremental nonlinear dynamic inversion of the attitude (Smeur, Chu and de Croon, "Adaptive Incremental
Nonlinear Dynamic Inversion for Attitude Control of Micro Air Vehicles", JGCD 39(3), 2016), as a
:class:`quadsim.control.Controller` of the closed loop.

Its fault tolerance comes from measuring, not modelling, the angular acceleration: what the vehicle lacks of the
wanted acceleration is measured each period and added to the last command, so a loss of effectiveness, a
disturbance torque or the rotational drag is compensated without being in the model. Per body axis i (roll, pitch,
yaw), each control period k of dt s, with the IMU's body rate w_k (rad/s)::

    x_w <- A_f x_w + B_f w_k        the gyro through the low-pass H(s) = wn^2 / (s^2 + 2 zeta_f wn s + wn^2),
                                    x = [w_f, dw_f/dt]: alpha_f = dw_f/dt, the filtered angular acceleration
    x_v <- A_f x_v + B_f v_{k-1}    the last command through the same filter (synchronised with alpha_f: w_k is
                                    what v_{k-1} made)
    nu   = Kp wrap(eta_ref - eta) - Kd w_k            the angular acceleration wanted (rad/s^2)
    v_k  = clip(v_f + nu - alpha_f, v_min, v_max)     the increment (v_f = x_v[0])

(A_f, B_f: H's zero-order-hold discretisation). v is the virtual angular acceleration of eq (27), tau = J v, so the
torque increment is J (nu - alpha_f) as in Smeur et al.'s eq (8), with the control effectiveness G = J^-1 of eq (27)
in place of an identified one. The outer loop is a PD on the attitude error: with the increment ideal (alpha = v,
no filter) each axis is the double integrator s^2 + Kd s + Kp, so Kp = w^2, Kd = 2 zeta w for the bandwidth w of
:data:`INDI_BANDWIDTH`. The altitude is the paper's PID (the z channel of
:class:`~quadsim.agents.pid.AttitudeAltitudePID`). :func:`axis_closed_loop` is one axis' loop, linearised: its
poles, and how they move with the effectiveness, are what the tests check before INDI flies.

The controller takes the gyro through the protocol's optional ``gyro`` keyword (the loop passes the body rates);
called without it, it differentiates the measured angles (``(eta_k - eta_{k-1}) / dt``, yaw unwrapped).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete

from quadsim.agents.pid import AXES, DEFAULT_BANDWIDTH, AttitudeAltitudePID, default_limits
from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import wrap_angle

__all__ = ["INDI_BANDWIDTH", "INDIAttitude", "INDIDesign", "axis_closed_loop", "make"]

#: The gyro filter's natural frequency (rad/s) and damping ratio by default (module docstring): at the 10-ms
#: period and the paper's strong rotational drag (Ar / Ixx = 41 1/s) a lower filter frequency is more robust to a loss
#: of effectiveness and slower (:func:`axis_closed_loop`; ``tests/test_indi.py`` holds the range).
FILTER_FREQUENCY = 100.0
FILTER_DAMPING = 0.7
#: The outer loop's damping ratio and bandwidths (rad/s) by default: roll and pitch faster than the PID's 12 rad/s
#: (the increment loop adds its own lag), yaw the PID's.
OUTER_DAMPING = 0.9
INDI_BANDWIDTH = {"phi": 20.0, "theta": 20.0, "psi": 8.0}


@dataclass(frozen=True)
class INDIDesign:
    """The constants of the INDI attitude law (module docstring) at control period ``dt`` (s).

    ``kp`` (1/s^2) and ``kd`` (1/s) of roll, pitch and yaw; the filter's ``filter_frequency`` wn (rad/s) and
    ``filter_damping`` zeta_f (1); ``v_min``, ``v_max`` the virtual-acceleration limits (rad/s^2).
    """

    dt: float
    kp: tuple[float, float, float]
    kd: tuple[float, float, float]
    filter_frequency: float
    filter_damping: float
    v_min: tuple[float, float, float]
    v_max: tuple[float, float, float]

    @classmethod
    def for_vehicle(
        cls,
        params: QuadParams | Airframe,
        dt: float = 0.01,
        *,
        bandwidth: dict[str, float] | None = None,
        damping: float = OUTER_DAMPING,
        filter_frequency: float = FILTER_FREQUENCY,
        filter_damping: float = FILTER_DAMPING,
    ) -> INDIDesign:
        """Kp = w^2, Kd = 2 ``damping`` w per axis, w of :data:`INDI_BANDWIDTH` (or ``bandwidth``); the limits of
        :func:`quadsim.agents.pid.default_limits`."""
        for name, value, lo, hi in (
            ("dt", dt, 0.0, 1.0), ("damping", damping, 0.0, 10.0),
            ("filter_frequency", filter_frequency, 0.0, np.pi / dt), ("filter_damping", filter_damping, 0.0, 10.0),
        ):  # fmt: skip
            if not (np.isfinite(value) and lo < value <= hi):
                raise ValueError(f"INDIDesign: {name} must be in ({lo:g}, {hi:g}], got {value!r}")
        bw = DEFAULT_BANDWIDTH | INDI_BANDWIDTH | (bandwidth or {})
        unknown = sorted(set(bw) - set(AXES))
        if unknown:
            raise ValueError(f"INDIDesign: bandwidth keys must be among {AXES}, got {unknown}")
        w = np.array([bw[a] for a in AXES[1:]], dtype=float)
        if not np.all(np.isfinite(w) & (w > 0)):
            raise ValueError(
                f"INDIDesign: bandwidths must be finite and > 0 rad/s, got {dict(zip(AXES[1:], w, strict=True))}"
            )
        limits = default_limits(params)
        return cls(
            dt=float(dt), kp=tuple(w**2), kd=tuple(2 * damping * w), filter_frequency=float(filter_frequency),
            filter_damping=float(filter_damping), v_min=tuple(limits[a][0] for a in AXES[1:]),
            v_max=tuple(limits[a][1] for a in AXES[1:]),
        )  # fmt: skip

    def filter_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_f (2, 2), B_f (2,)): the zero-order-hold discretisation of x' = [[0, 1], [-wn^2, -2 zeta_f wn]] x +
        [0, wn^2] u, x = [u_f, du_f/dt]."""
        wn, zeta = self.filter_frequency, self.filter_damping
        a = np.array([[0.0, 1.0], [-(wn**2), -2.0 * zeta * wn]])
        b = np.array([[0.0], [wn**2]])
        ad, bd, *_ = cont2discrete((a, b, np.eye(2), np.zeros((2, 1))), self.dt, method="zoh")
        return ad, bd[:, 0]


def axis_closed_loop(
    design: INDIDesign, axis: int, *, damping_rate: float = 0.0, effectiveness: float = 1.0
) -> np.ndarray:
    """The state matrix of one axis' closed loop, linearised (no limits), with the plant
    w' = ``effectiveness`` v - ``damping_rate`` w, angle' = w held over each period (zero-order hold).

    State [angle, w, x_w (2), x_v (2), v_{k-1}]; the reference enters as an input (not part of the matrix). Its
    eigenvalues are the loop's poles: inside the unit circle for a stable loop. ``axis``: 0, 1, 2 for roll, pitch,
    yaw; ``damping_rate`` (1/s): the channel's rotational drag over inertia (Ar / I); ``effectiveness``: the
    fraction of the commanded acceleration the vehicle makes (1 healthy, 0.5 a half loss).
    """
    ad_f, bd_f = design.filter_matrices()
    d, eta = float(damping_rate), float(effectiveness)
    plant_a = np.array([[0.0, 1.0], [0.0, -d]])
    plant_b = np.array([[0.0], [eta]])
    pa, pb, *_ = cont2discrete((plant_a, plant_b, np.eye(2), np.zeros((2, 1))), design.dt, method="zoh")
    kp, kd = design.kp[axis], design.kd[axis]

    def step(state: np.ndarray) -> np.ndarray:
        angle, w, xw, xv, v_last = state[0], state[1], state[2:4], state[4:6], state[6]
        xw = ad_f @ xw + bd_f * w
        xv = ad_f @ xv + bd_f * v_last
        v = xv[0] + (kp * (0.0 - angle) - kd * w) - xw[1]
        plant = pa @ np.array([angle, w]) + pb[:, 0] * v
        return np.concatenate([plant, xw, xv, [v]])

    return np.column_stack([step(e) for e in np.eye(7)])


class INDIAttitude:
    """INDI on roll, pitch and yaw with the paper's PID on z (module docstring), for N vehicles; satisfies
    :class:`quadsim.control.Controller` (with the optional ``gyro`` keyword).

    Parameters
    ----------
    params
        The vehicle (one :class:`QuadParams` or :class:`~quadsim.physics.airframe.Airframe`, shared by all).
    dt
        Control period (s).
    n
        Vehicles (rows); None: one vehicle, (4,) arrays.
    design
        The INDI constants (default :meth:`INDIDesign.for_vehicle`).
    """

    def __init__(
        self, params: QuadParams | Airframe, dt: float = 0.01, *, n: int | None = None, design: INDIDesign | None = None
    ) -> None:
        self.design = INDIDesign.for_vehicle(params, dt) if design is None else design
        if self.design.dt != dt:
            raise ValueError(f"INDIAttitude: design.dt ({self.design.dt}) must equal dt ({dt})")
        self.n = n
        self.altitude = AttitudeAltitudePID(params, dt, n=n)  # its z channel
        self._a, self._b = self.design.filter_matrices()
        self._kp, self._kd = np.array(self.design.kp), np.array(self.design.kd)
        self._lo, self._hi = np.array(self.design.v_min), np.array(self.design.v_max)
        self._xw = self._xv = self._v = self._eta = None  # the filters, the last command, the last angles
        self.altitude.reset()

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Clear the filters, the last command and the PID of vehicles ``ids`` (default: all)."""
        self.altitude.reset(ids)
        if ids is None or self._xw is None:
            self._xw = self._xv = self._v = self._eta = None  # shaped by the first call
            return
        for state in (self._xw, self._xv, self._v):
            state[ids] = 0.0
        self._eta[ids] = np.nan

    def virtual_acceleration(
        self, reference: np.ndarray, y: np.ndarray, *, rates: np.ndarray | None = None, gyro: np.ndarray | None = None
    ) -> np.ndarray:
        """v = [v_z, v_phi, v_theta, v_psi] (m/s^2, rad/s^2), (4,) or (N, 4), for set-points ``reference`` and
        measurements ``y`` = [z, phi, theta, psi] (m, rad); ``gyro`` (N, 3) the body rates (rad/s), ``rates`` as
        :class:`~quadsim.agents.pid.AttitudeAltitudePID` takes them (for z)."""
        y = np.asarray(y, dtype=float)
        single = y.ndim == 1
        y2 = y.reshape(-1, 4)
        r2 = np.broadcast_to(np.asarray(reference, dtype=float), y.shape).reshape(-1, 4)
        n = len(y2)
        v_z = np.asarray(self.altitude.virtual_acceleration(reference, y, rates=rates), dtype=float).reshape(-1, 4)
        eta = y2[:, 1:4]
        if self._xw is None:
            self._xw, self._xv = np.zeros((n, 3, 2)), np.zeros((n, 3, 2))
            self._v, self._eta = np.zeros((n, 3)), np.full((n, 3), np.nan)
        if gyro is None:  # the angles' difference quotient (zero on a vehicle's first period)
            previous = np.where(np.isnan(self._eta), eta, self._eta)
            w = wrap_angle(eta - previous) / self.design.dt
        else:
            w = np.asarray(gyro, dtype=float).reshape(n, 3)
        self._eta = eta.copy()
        self._xw = np.einsum("ij,naj->nai", self._a, self._xw) + self._b * w[..., None]
        self._xv = np.einsum("ij,naj->nai", self._a, self._xv) + self._b * self._v[..., None]
        error = r2[:, 1:4] - eta
        error[:, 2] = wrap_angle(error[:, 2])
        nu = self._kp * error - self._kd * w
        v = np.clip(self._xv[..., 0] + nu - self._xw[..., 1], self._lo, self._hi)
        self._v = v
        out = np.column_stack([v_z[:, 0], v])
        return out[0] if single else out


def make(*, params: QuadParams | Airframe | Sequence, control_dt: float, n: int) -> INDIAttitude:
    """The campaign factory (``controller = "quadsim.agents.indi:make"``): INDI for ``n`` vehicles of one
    design."""
    if isinstance(params, Sequence) and not isinstance(params, str):
        designs = set(params)
        if len(designs) != 1:
            raise ValueError("quadsim.agents.indi:make: INDI flies one design per batch, got several")
        params = designs.pop()
    return INDIAttitude(params, control_dt, n=n)
