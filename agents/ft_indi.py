"""FT-INDI: fault-tolerant incremental nonlinear dynamic inversion for a complete rotor loss, at the rotor level.

After Sun, Wang, Smeur, de Croon et al. ("Incremental nonlinear fault-tolerant control of a quadrotor with complete
loss of two opposing rotors", IEEE T-RO 2021; "Upset recovery control for quadrotors subjected to a complete rotor
failure from large initial disturbances", ICRA 2020), on the relaxed hover of Mueller and D'Andrea
(:mod:`quadsim.physics.relaxed_hover`): once a rotor is lost the vehicle gives up yaw and spins about the primary
axis n_bar (body axes) of the relaxed-hover equilibrium, and the remaining rotors hold that axis' direction in the
world and the altitude.

The loss is known: the controller is built with the ``failed`` rotors and the ``onset`` (s) of their loss (the
controller of a known loss, as the loop's ``reallocate="oracle"``); before the onset it flies the healthy vehicle
with the same law about n_bar = z_B, with a yaw-rate damping row (all rotors). Each control period, per vehicle,
from the true state (position p, attitude R, velocity v) and the gyro w (rad/s):

1. Outer loop (world frame): ``a_des = Kp (p_ref - p) - Kd v + A v / m + g e3`` (the linear drag A known; p_ref
   the horizontal position at the first period and the reference's z), its horizontal part through a critically
   damped second-order low-pass at ``max(|omega_bar| / 4, 4 w_p)`` (the centre of mass circles at the spin rate in a
   relaxed hover; fed back unfiltered, that circle tilts n_des at the spin rate and the axis never settles: measured
   on the Hummingbird, a 12-degree standing error and 40 cm of altitude lost; a cut-off at 2 w_p left the Firefly in
   a 2 m, 0.2 Hz horizontal limit cycle) and limited to ``tan(max_tilt)`` of the vertical; the wanted direction of
   n is ``n_des = a_des / |a_des|`` and the thrust ``T = m |a_des| / n_bar_z`` (the thrust's mean along n is
   ``T n_bar_z``).
2. Reduced attitude: ``h = R^T n_des`` (body axes) should equal n_bar; the error ``y = E^T h`` (E an orthonormal
   basis normal to n_bar, body axes), its rate ``y' = E^T (h x w)`` (``h' = h x w`` for a world-fixed n_des) and the
   wanted ``y'' = nu = -Kp_a y - Kd_a y'``. Since ``y'' = E^T ((h x w) x w + h x w')``, the angular acceleration
   wanted satisfies ``E^T (h x w'_des) = nu - E^T ((h x w) x w)``.
3. The increment (Smeur et al. 2016's INDI, :mod:`quadsim.agents.indi`): the gyro and the rotor thrusts acting (the
   commands through the airframe's first-order motor lag) pass the same second-order low-pass
   (:meth:`~quadsim.agents.indi.INDIDesign.filter_matrices`), giving w_f, w'_f and f_f, synchronised. The angular
   acceleration after the new command f is predicted as ``w'_p + J^-1 B_tau (f - f_f)`` with ``w'_p = w'_f +
   J^-1 (-(w x J w - w_f x J w_f) - Ar (w - w_f))`` (the rigid body's gyroscopic and drag torques move with w
   between the filtered past and now: the model-aided increment; 0 at the equilibrium). The live rotors' thrusts
   solve::

       sum_i f_i                  = T
       E^T [h]x J^-1 B_tau f      = E^T [h]x J^-1 B_tau f_f + nu - E^T ((h x w) x w) - E^T (h x w'_p)
       a^T J^-1 B_tau f           = a^T J^-1 B_tau f_f + K (w_target - a . w) - a . w'_p       (the spin row)

   The spin row: healthy, about a = z_B to w_target = 0 (gain ``yaw_rate_gain``); after the loss, where the live
   rotors still command yaw (rank 4: a hexacopter's five), about a = n_bar to omega_bar (``spin_rate_gain``); a
   quad's three live rotors have no such row (the yaw is given up). 3 equations in 3 live rotors after a quad's
   single loss (exactly); least-norm about the equilibrium thrusts where there are more rotors, rotors that leave
   their limits fixed there and the others solved again; then clipped to the rotor limits, the lost rotors 0.

On a quad the rotors' yaw torque is not commanded after the loss: the spin settles where the airframe's rotational
drag, inertia and rotors balance it (the equilibrium's omega_bar), if that equilibrium is stable in closed loop
(measured: it is on the rigid-body equations of the Hummingbird, Luukkonen's and the paper's quad, and in MuJoCo
flights of the Hummingbird and the paper's quad, ``tests/test_ft_indi.py``).

Protocol: ``command_level = "rotors"`` and ``command(reference, y, *, gyro=None, state=None,
fault_estimates=None) -> (N, R)`` thrusts (N); ``state`` (N, 13) the true state at the period start (position m,
quaternion wxyz, velocity m/s world, body rates rad/s) is required; ``gyro`` (N, 3) defaults to its body rates;
``reference`` (N, 4) gives z (m) in column 0 (the angles are not used: the law holds n, not an attitude).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete

from quadsim.agents.indi import INDIDesign
from quadsim.physics.airframe import Airframe
from quadsim.physics.relaxed_hover import RelaxedHover, relaxed_hover

__all__ = ["FTINDI", "FTINDIGains", "make", "rotation_matrices"]


@dataclass(frozen=True, kw_only=True)
class FTINDIGains:
    """The constants of :class:`FTINDI` (module docstring).

    Attributes
    ----------
    attitude_bandwidth
        w_a (rad/s) of the reduced-attitude loop: Kp_a = w_a^2, Kd_a = 2 zeta w_a.
    position_bandwidth, altitude_bandwidth
        w (rad/s) of the horizontal and vertical outer loops (Kp = w^2, Kd = 2 zeta w).
    damping
        zeta (1) of every loop.
    yaw_rate_gain
        K_r (1/s) of the healthy vehicle's yaw-rate row.
    spin_rate_gain
        K_s (1/s) of the spin row after the loss, where the live rotors still command yaw (rank 4, a hexacopter):
        the spin about n_bar is driven to omega_bar.
    max_tilt
        Largest angle (rad) of n_des from the vertical, in (0, pi/2).
    filter_frequency, filter_damping
        The INDI low-pass' wn (rad/s) and zeta_f (:class:`~quadsim.agents.indi.INDIDesign`).
    """

    attitude_bandwidth: float = 12.0
    position_bandwidth: float = 1.0
    altitude_bandwidth: float = 2.0
    damping: float = 0.9
    yaw_rate_gain: float = 5.0
    spin_rate_gain: float = 1.0
    max_tilt: float = 0.35
    filter_frequency: float = 60.0
    filter_damping: float = 0.7

    def __post_init__(self) -> None:
        for name in ("attitude_bandwidth", "position_bandwidth", "altitude_bandwidth", "damping", "yaw_rate_gain",
                     "spin_rate_gain", "filter_frequency", "filter_damping"):  # fmt: skip
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"FTINDIGains.{name} must be a finite number > 0, got {value!r}")
        if not 0 < self.max_tilt < np.pi / 2:
            raise ValueError(f"FTINDIGains.max_tilt must be in (0, pi/2) rad, got {self.max_tilt!r}")


def rotation_matrices(quat: np.ndarray) -> np.ndarray:
    """(N, 3, 3) body-to-world rotation matrices of unit quaternions (N, 4) (w, x, y, z)."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def _normal_basis(n: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis of the plane normal to the unit vector n, right-handed with n (e1 x e2 = n)."""
    e1 = np.cross([0.0, 1.0, 0.0], n)
    if np.linalg.norm(e1) < 1e-6:
        e1 = np.cross([1.0, 0.0, 0.0], n)
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(n, e1)])


class FTINDI:
    """FT-INDI for N vehicles of one airframe with the rotors ``failed`` lost at ``onset`` (module docstring).

    Parameters
    ----------
    airframe
        The vehicle (an :class:`~quadsim.physics.airframe.Airframe` or a preset name).
    dt
        Control period (s), > 0.
    n
        Vehicles (rows of every array).
    failed
        The lost rotors (0-based), known to the controller.
    onset
        Time (s) of the loss, >= 0: before it the healthy law flies all rotors.
    hover
        The relaxed-hover equilibrium to fly (default :func:`~quadsim.physics.relaxed_hover.relaxed_hover` of the
        airframe and ``failed``); it must exist (ValueError otherwise, unless ``allow_missing``).
    gains
        :class:`FTINDIGains`.
    allow_missing
        Fly the best member of the family even where the equilibrium does not exist within the limits (to measure
        what happens there).
    """

    command_level = "rotors"

    def __init__(
        self,
        airframe: Airframe | str,
        dt: float = 0.002,
        *,
        n: int = 1,
        failed: Sequence[int] = (0,),
        onset: float = 0.0,
        hover: RelaxedHover | None = None,
        gains: FTINDIGains | None = None,
        allow_missing: bool = False,
    ) -> None:
        self.airframe = Airframe.preset(airframe) if isinstance(airframe, str) else airframe
        a = self.airframe
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f"FTINDI: n must be an integer >= 1 (vehicles), got {n!r}")
        if not (np.isfinite(onset) and onset >= 0):
            raise ValueError(f"FTINDI: onset must be a finite time >= 0 s, got {onset!r}")
        self.gains = FTINDIGains() if gains is None else gains
        design = INDIDesign.for_vehicle(
            a, dt, filter_frequency=self.gains.filter_frequency, filter_damping=self.gains.filter_damping
        )
        self.dt, self.n, self.onset = float(dt), n, float(onset)
        self.hover = relaxed_hover(a, failed=failed) if hover is None else hover
        if tuple(sorted(int(i) for i in failed)) != self.hover.failed:
            raise ValueError(f"FTINDI: hover is the equilibrium of rotors {self.hover.failed} lost, not {failed!r}")
        if not self.hover.solved or (not self.hover.exists and not allow_missing):
            raise ValueError(
                f"FTINDI: no relaxed hover of {a.name!r} with rotors {[i + 1 for i in self.hover.failed]} lost "
                f"within its limits (margin {self.hover.margin:.3g} N, spin {self.hover.spin_rate:.3g} rad/s); "
                "pass allow_missing=True to fly its best member anyway"
            )
        self.failed = self.hover.failed
        self._af, self._bf = design.filter_matrices()
        self._J = a.inertia_matrix
        self._Jinv = np.linalg.inv(self._J)
        self._Btau = a.effectiveness()[1:4]  # (3, R)
        self._JB = self._Jinv @ self._Btau  # (3, R): angular acceleration per newton of each rotor
        self._lo, self._hi = a.thrust_min.copy(), a.thrust_max.copy()
        self._drag = np.array(a.linear_drag)
        # the outer loop's low-pass (critically damped, second order): the centre of mass circles at the spin rate
        cut = max(abs(self.hover.spin_rate) / 4, 4 * self.gains.position_bandwidth)
        lp = cont2discrete(
            (np.array([[0.0, 1.0], [-(cut**2), -2 * cut]]), np.array([[0.0], [cut**2]]), np.eye(2), np.zeros((2, 1))),
            self.dt,
            method="zoh",
        )
        self._al, self._bl = lp[0], lp[1][:, 0]
        # modes: 0 healthy about z_B with the yaw row, 1 the relaxed hover about n_bar
        e3 = np.array([0.0, 0.0, 1.0])
        self._modes = [
            self._mode(e3, np.arange(a.n_rotors), a.hover_thrusts(), spin=0.0, gain=self.gains.yaw_rate_gain)
        ]
        live = np.array([i for i in range(a.n_rotors) if i not in self.failed])
        yaw_left = live.size >= 4 and np.linalg.matrix_rank(a.effectiveness()[:, live]) == 4
        spin = self.hover.spin_rate if yaw_left else None  # rotors that still command yaw hold the spin
        self._modes.append(
            self._mode(self.hover.axis_array, live, self.hover.thrust_array, spin=spin, gain=self.gains.spin_rate_gain)
        )
        self.reset()

    def _mode(self, axis: np.ndarray, live: np.ndarray, trim: np.ndarray, *, spin: float | None, gain: float) -> dict:
        return {"axis": axis, "E": _normal_basis(axis), "live": live, "trim": trim[live], "spin": spin, "gain": gain}

    # ------------------------------------------------------------------ protocol
    def reset(self, ids: np.ndarray | None = None) -> None:
        """Clear the filters, the motor model, the clock and the held position of vehicles ``ids`` (default: all)."""
        sel = slice(None) if ids is None else np.asarray(ids, dtype=int)
        if ids is None:
            r = self.airframe.n_rotors
            self._xw = np.zeros((self.n, 3, 2))  # gyro filter [w_f, w'_f] per axis
            self._xf = np.zeros((self.n, r, 2))  # acting-thrust filter [f_f, f'_f] per rotor
            self._acting = np.tile(self.airframe.hover_thrusts(), (self.n, 1))  # motor-lag model of the thrusts
            self._command = self._acting.copy()
            self._k = np.zeros(self.n, dtype=np.int64)
            self._home = np.full((self.n, 2), np.nan)
            self._xa = np.zeros((self.n, 2, 2))  # the horizontal acceleration command's low-pass
            self._xf[:, :, 0] = self._acting
            return
        self._xw[sel] = 0.0
        self._acting[sel] = self.airframe.hover_thrusts()
        self._command[sel] = self._acting[sel]
        self._xf[sel] = 0.0
        self._xf[sel, :, 0] = self._acting[sel]
        self._k[sel] = 0
        self._home[sel] = np.nan
        self._xa[sel] = 0.0

    def command(
        self,
        reference: np.ndarray,
        y: np.ndarray | None = None,
        *,
        gyro: np.ndarray | None = None,
        state: np.ndarray | None = None,
        fault_estimates: np.ndarray | None = None,
    ) -> np.ndarray:
        """(N, R) rotor thrusts (N) for the set-points ``reference`` (N, 4) (z in column 0, m) and the true
        ``state`` (N, 13); ``gyro`` (N, 3) rad/s (default the state's body rates); ``y`` and ``fault_estimates``
        are not used (the loss is known)."""
        if state is None:
            raise ValueError("FTINDI.command: state (N, 13) is required (position, quaternion, velocity, body rates)")
        state = np.asarray(state, dtype=float).reshape(self.n, 13)
        ref = np.broadcast_to(np.asarray(reference, dtype=float), (self.n, 4))
        w = state[:, 10:13] if gyro is None else np.asarray(gyro, dtype=float).reshape(self.n, 3)
        a, g = self.airframe, self.gains
        p, v, R = state[:, 0:3], state[:, 7:10], rotation_matrices(state[:, 3:7])
        fresh = np.isnan(self._home[:, 0])
        self._home[fresh] = p[fresh, :2]

        # the filters: the gyro and the thrusts acting in the period that just ended (motor lag model)
        self._acting = self._lag(self._acting, self._command)
        self._xw = np.einsum("ij,naj->nai", self._af, self._xw) + self._bf * w[..., None]
        self._xf = np.einsum("ij,naj->nai", self._af, self._xf) + self._bf * self._acting[..., None]
        w_f, dw_f, f_f = self._xw[..., 0], self._xw[..., 1], self._xf[..., 0]

        # outer loop
        kp_p, kd_p = g.position_bandwidth**2, 2 * g.damping * g.position_bandwidth
        kp_z, kd_z = g.altitude_bandwidth**2, 2 * g.damping * g.altitude_bandwidth
        acc = np.empty((self.n, 3))
        acc[:, :2] = kp_p * (self._home - p[:, :2]) - kd_p * v[:, :2]
        acc[:, 2] = kp_z * (ref[:, 0] - p[:, 2]) - kd_z * v[:, 2] + a.g
        acc += self._drag * v / a.mass
        self._xa = np.einsum("ij,naj->nai", self._al, self._xa) + self._bl * acc[:, :2, None]
        acc[:, :2] = self._xa[..., 0]
        acc[:, 2] = np.maximum(acc[:, 2], 0.2 * a.g)
        horizontal = np.linalg.norm(acc[:, :2], axis=1)
        cap = np.tan(g.max_tilt) * acc[:, 2]
        acc[:, :2] *= np.minimum(1.0, cap / np.maximum(horizontal, 1e-12))[:, None]
        n_des = acc / np.linalg.norm(acc, axis=1, keepdims=True)

        t = self._k * self.dt
        self._k += 1
        out = np.zeros((self.n, a.n_rotors))
        for index, mode in enumerate(self._modes):
            rows = np.flatnonzero((t >= self.onset - 1e-9) == bool(index))
            if rows.size:
                out[rows] = self._allocate(mode, rows, R, n_des, acc, w, w_f, dw_f, f_f)
        self._command = out
        return out

    # ------------------------------------------------------------------ pieces
    def _lag(self, acting: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The thrusts acting after one period of the first-order motor lag (tau_up up, tau_down down)."""
        a = self.airframe
        if not a.motor_lagged:
            return command.copy()
        tau = np.where(command > acting, a.tau_up, a.tau_down)
        with np.errstate(divide="ignore"):
            decay = np.exp(-self.dt / tau)
        return command + (acting - command) * decay

    def _allocate(self, mode, rows, R, n_des, acc, w, w_f, dw_f, f_f) -> np.ndarray:
        a, g = self.airframe, self.gains
        axis, E, live = mode["axis"], mode["E"], mode["live"]
        h = np.einsum("nji,nj->ni", R[rows], n_des[rows])  # R^T n_des, body axes
        wr, J = w[rows], self._J
        thrust = a.mass * np.linalg.norm(acc[rows], axis=1) / axis[2]
        y = h @ E
        hxw = np.cross(h, wr)
        y_dot = hxw @ E
        kp, kd = g.attitude_bandwidth**2, 2 * g.damping * g.attitude_bandwidth
        nu = -kp * y - kd * y_dot
        # the prediction's part without the new command: filtered acceleration, model-aided for w's change
        wf = w_f[rows]
        moved = -(np.cross(wr, wr @ J.T) - np.cross(wf, wf @ J.T)) - a.rotational_drag * (wr - wf)
        dw_p = dw_f[rows] + moved @ self._Jinv.T - f_f[rows] @ self._JB.T  # + J^-1 B_tau f (the new command)
        # rows of the system G f_live = rhs
        hx = np.zeros((rows.size, 3, 3))
        hx[:, 0, 1], hx[:, 0, 2], hx[:, 1, 2] = -h[:, 2], h[:, 1], -h[:, 0]
        hx[:, 1, 0], hx[:, 2, 0], hx[:, 2, 1] = h[:, 2], -h[:, 1], h[:, 0]
        M = np.einsum("ia,nab,bj->nij", E.T, hx, self._JB[:, live])  # (n, 2, K)
        att = nu - np.cross(hxw, wr) @ E - np.cross(h, dw_p) @ E
        G = [np.ones((rows.size, 1, live.size)), M]
        rhs = [thrust[:, None], att]
        if mode["spin"] is not None:  # the spin about the axis: w . axis -> the target (0 healthy)
            G.append((axis @ self._JB[:, live])[None, None, :].repeat(rows.size, axis=0))
            rhs.append((mode["gain"] * (mode["spin"] - wr @ axis) - dw_p @ axis)[:, None])
        G, rhs = np.concatenate(G, axis=1), np.concatenate(rhs, axis=1)
        trim = mode["trim"]
        if G.shape[1] == live.size:
            f_live = np.linalg.solve(G, rhs[..., None])[..., 0]
        else:  # least-norm about the equilibrium thrusts; saturated rotors fixed at their limit, the others again
            lo, hi = self._lo[live], self._hi[live]
            f_live = trim + np.einsum("nij,nj->ni", np.linalg.pinv(G), rhs - G @ trim)
            for _ in range(live.size - G.shape[1]):
                fixed = (f_live < lo) | (f_live > hi)
                if not fixed.any():
                    break
                f_live = np.clip(f_live, lo, hi)
                for row in np.flatnonzero(fixed.any(axis=1)):
                    free = ~fixed[row]
                    g_free = G[row][:, free]
                    rest = rhs[row] - G[row][:, ~free] @ f_live[row, ~free]
                    f_live[row, free] = trim[free] + np.linalg.pinv(g_free) @ (rest - g_free @ trim[free])
        out = np.zeros((rows.size, a.n_rotors))
        out[:, live] = np.clip(f_live, self._lo[live], self._hi[live])
        return out


def make(
    *, params: Airframe | Sequence, control_dt: float, n: int, failed: Sequence[int] = (0,), onset: float = 0.0
) -> FTINDI:
    """The campaign factory (``controller = "quadsim.agents.ft_indi:make"``): FT-INDI for ``n`` vehicles of one
    airframe with the known loss of rotors ``failed`` at ``onset`` (s)."""
    if isinstance(params, Sequence) and not isinstance(params, str):
        designs = set(params)
        if len(designs) != 1:
            raise ValueError("quadsim.agents.ft_indi:make: FT-INDI flies one airframe per batch, got several")
        params = designs.pop()
    if not isinstance(params, Airframe | str):
        raise ValueError(f"quadsim.agents.ft_indi:make: params must be an Airframe (rotor level), got {params!r}")
    return FTINDI(params, control_dt, n=n, failed=failed, onset=onset)
