"""What every N-vehicle plant shares: rotor commands in, rigid-body states out, on live (N, ...) state arrays.

:class:`VehicleArrays` is the base of :class:`~quadsim.physics.batch_plant.BatchPlant` (N simulations in one
``mujoco.batch.Batch``) and :class:`~quadsim.physics.scene_plant.ScenePlant` (N vehicles in one shared MjData, e.g.
an arena or a ``dm_control`` Physics). A subclass gives it live row views of each vehicle's state (``qpos``,
``qvel``, ``ctrl``, ``xfrc_applied`` of its body, ``act`` with a motor lag) and its stepping; this class knows the
vehicle's state layout (free joint ``root`` first: world-frame linear velocity, body-frame angular velocity,
quaternion scalar first; then the ``flywheel`` hinge that carries the gyroscopic term, :mod:`quadsim.physics.model`)
and checks every command.

The vehicles are the paper's plus quads (:class:`~quadsim.physics.params.QuadParams`, four rotors, the arithmetic
of :mod:`quadsim.physics.mixer`) or airframes of R rotors each (:class:`~quadsim.physics.airframe.Airframe`, the
MJCF of :mod:`quadsim.physics.airframe_model`), all of one plant with the same R: the rotor commands are the first R
actuators, the gyroscopic momentum I_r sum_i spin_i sqrt(f_i / kf_i) of each airframe's own spins and coefficients.
"""

from __future__ import annotations

import numpy as np

from quadsim import kernels
from quadsim.physics.airframe import Airframe
from quadsim.physics.mixer import ROTOR_SPIN
from quadsim.physics.params import ParamsStack, stack_params
from quadsim.physics.rotations import euler_from_quat, quat_from_euler

__all__ = ["VehicleArrays", "lagged_thrusts", "motor_lag_period"]


def motor_lag_period(
    command: np.ndarray, thrust: np.ndarray, tau_up: np.ndarray, tau_down: np.ndarray, *, physics_dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first-order motor lag's constants for one control period (:mod:`quadsim.physics.batch_plant`, Motor lag).

    Parameters
    ----------
    command, thrust
        The rotor commands c and the thrusts acting at the period's start f_0 (N), any equal shapes.
    tau_up, tau_down
        Time constants (s) towards a higher and a lower command, broadcast to ``command``.
    physics_dt
        Physics step dt (s).

    Returns
    -------
    tau, filter_tau, decay
        tau = tau_up where c > f_0, else tau_down (s); ``filter_tau`` = max(tau, dt / 2) (s), the time constant of
        MuJoCo's ``filter`` dynamics (at least half a step: stable RK4 stages); decay = exp(-dt / tau), 0 where
        tau = 0 (an ideal motor in that direction).
    """
    tau = np.where(command > thrust, tau_up, tau_down)
    with np.errstate(divide="ignore"):
        decay = np.exp(-physics_dt / tau)
    return tau, np.maximum(tau, physics_dt / 2), decay


def lagged_thrusts(command: np.ndarray, start: np.ndarray, decay: np.ndarray) -> np.ndarray:
    """The exact first-order response after one physics step (N): f = c + (f_0 - c) decay, decay = exp(-dt / tau)
    (:func:`motor_lag_period`), from the thrusts ``start`` f_0 before the step towards the commands ``command`` c."""
    return command + (start - command) * decay


class VehicleArrays:
    """Vehicle state and commands of an N-vehicle plant, in the paper's frames (module docstring).

    Subclasses set ``qpos`` (N, 7 [+ 1]), ``qvel`` (N, 6 [+ 1]), ``ctrl`` (N, >= R: the R rotor commands first),
    ``xfrc_applied`` (N, 6: the vehicle body's row), ``act`` (N, R, or None without motor lag) and ``home``
    (N, 3: the start positions, m), call :meth:`_init_vehicles` (plus quads) or :meth:`_init_airframes`, and
    implement ``reset``, ``step``, ``failed`` and ``_forward``.

    Attributes
    ----------
    vehicles
        (N,) what each vehicle is: its :class:`~quadsim.physics.params.QuadParams` or
        :class:`~quadsim.physics.airframe.Airframe`.
    params
        Their :class:`~quadsim.physics.params.ParamsStack`: the QuadParams, or the airframes' rigid bodies
        (:meth:`~quadsim.physics.airframe.Airframe.rigid_body`: mass, inertia, drag, gravity).
    n_rotors
        R, the rotors of each vehicle.
    thrust_min, thrust_max
        Rotor thrust limits (N): (N, 1) for plus quads, (N, R) per rotor for airframes.
    """

    params: ParamsStack
    vehicles: tuple
    n: int
    n_rotors: int
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    xfrc_applied: np.ndarray
    act: np.ndarray | None
    home: np.ndarray

    def _init_vehicles(self, params: ParamsStack, *, flywheel: bool) -> None:
        self.params = params
        self.vehicles = params.items
        self.n = len(params.items)
        self.n_rotors = 4
        self._flywheel_dof: int | None = 6 if flywheel else None  # column of the flywheel hinge in qvel
        self._lagged = bool(np.any(params.motor_tau > 0))
        self._inv_sqrt_k = 1.0 / np.sqrt(params.k)
        #: Omega_Gamma = sum_i sqrt(f_i) spin_i scale: a plus quad's mixer.ROTOR_SPIN and 1 / sqrt(k)
        self._spin, self._spin_scale = np.tile(ROTOR_SPIN.astype(float), (self.n, 1)), self._inv_sqrt_k
        self._rows = np.arange(self.n)
        self.thrust_min = params.thrust_min[:, None]  # (N, 1) N
        self.thrust_max = params.thrust_max[:, None]

    def _init_airframes(self, airframes: tuple[Airframe, ...], *, flywheel: bool) -> None:
        self.vehicles = airframes
        self.params = stack_params([a.rigid_body() for a in airframes], len(airframes))
        self.n = len(airframes)
        rotors = {a.n_rotors for a in airframes}
        if len(rotors) != 1:
            raise ValueError(f"{type(self).__name__}: the vehicles of one plant need the same number of rotors, got "
                             f"{[a.n_rotors for a in airframes]}")  # fmt: skip
        self.n_rotors = rotors.pop()
        self._flywheel_dof = 6 if flywheel else None
        self._lagged = any(a.motor_lagged for a in airframes)
        #: (N, R) spin_i / sqrt(kf_i) (rad/s per sqrt(N)) and 1: Omega_Gamma = sum_i sqrt(f_i) spin_i / sqrt(kf_i)
        self._spin, self._spin_scale = np.array([a.spins / np.sqrt(a.kf_array) for a in airframes]), np.ones(self.n)
        self._rows = np.arange(self.n)
        self.thrust_min = np.array([a.thrust_min for a in airframes])  # (N, R) N
        self.thrust_max = np.array([a.thrust_max for a in airframes])

    # ------------------------------------------------------------------ state (copies, paper frames)
    @property
    def position(self) -> np.ndarray:
        """zeta = (x, y, z) (m), world frame, (N, 3)."""
        return self.qpos[:, 0:3].copy()

    @property
    def quat(self) -> np.ndarray:
        """Attitude quaternions (w, x, y, z), body to world, (N, 4)."""
        return self.qpos[:, 3:7].copy()

    @property
    def euler(self) -> np.ndarray:
        """eta = (phi, theta, psi) (rad), ZYX, (N, 3)."""
        return euler_from_quat(self.qpos[:, 3:7])

    @property
    def velocity(self) -> np.ndarray:
        """zeta_dot (m/s), world frame, (N, 3)."""
        return self.qvel[:, 0:3].copy()

    @property
    def body_rates(self) -> np.ndarray:
        """(p, q, r) (rad/s), body frame, (N, 3)."""
        return self.qvel[:, 3:6].copy()

    @property
    def thrusts(self) -> np.ndarray:
        """Rotor thrusts acting now (N), (N, R): the commands, or the lagged thrusts with a motor lag."""
        r = self.n_rotors
        return (self.act[:, :r] if self._lagged else self.ctrl[:, :r]).copy()

    # ------------------------------------------------------------------ commands
    def set_state(
        self,
        *,
        position: np.ndarray,
        euler: np.ndarray,
        velocity: np.ndarray = (0.0, 0.0, 0.0),
        body_rates: np.ndarray = (0.0, 0.0, 0.0),
        ids: np.ndarray | None = None,
    ) -> None:
        """Set the rigid-body state of vehicles ``ids`` (default: all) in the paper's variables (m, rad, m/s world,
        rad/s body): (3,) for all of them or (len(ids), 3) each."""
        sel = np.arange(self.n) if ids is None else np.asarray(ids, dtype=int)
        values = {"position": position, "euler": euler, "velocity": velocity, "body_rates": body_rates}
        for name, given in values.items():
            value = np.asarray(given, dtype=float)
            if value.shape not in ((3,), (len(sel), 3)) or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"{type(self).__name__}.set_state: {name} must be 3 finite numbers or ({len(sel)}, 3) of them "
                    f"(a row per vehicle), got shape {value.shape}: {given!r}"
                )
            values[name] = np.broadcast_to(value, (len(sel), 3))
        self.qpos[sel, 0:3] = values["position"]
        self.qpos[sel, 3:7] = quat_from_euler(values["euler"])
        self.qvel[sel, 0:3] = values["velocity"]
        self.qvel[sel, 3:6] = values["body_rates"]
        self._sync_gyroscopic(self.thrusts[sel], sel)
        self._forward(sel)

    def apply_thrusts(self, thrusts: np.ndarray, ids: np.ndarray | None = None, *, checked: bool = False) -> None:
        """Command the rotor thrusts (N), (N, R) or (len(ids), R), already within each vehicle's limits.

        Out-of-range or non-finite commands raise ValueError naming the vehicle: MuJoCo would clip them silently.
        ``checked=True`` skips that test, for a caller that has just clipped the thrusts to these limits and stopped
        the vehicles whose thrusts are NaN (the closed loop): an (N, R) or (len(ids), R) float array.
        """
        sel = slice(None) if ids is None else np.asarray(ids, dtype=int)
        f = np.asarray(thrusts, dtype=float)
        if not checked:
            self._check_thrusts(f, sel)
        self.ctrl[sel, : self.n_rotors] = f
        self._sync_gyroscopic(f, sel)

    def _check_thrusts(self, f: np.ndarray, sel) -> None:
        lo, hi = self.thrust_min[sel], self.thrust_max[sel]
        shape = self.ctrl[sel, : self.n_rotors].shape
        ok = (f >= lo) & (f <= hi) if f.shape == shape else None  # False for NaN too
        if ok is None or not ok.all():
            where = "" if ok is None else f" (vehicle {np.arange(self.n)[sel][np.argwhere(~ok)[0, 0]]})"
            raise ValueError(
                f"thrusts must be an array of shape {shape} of finite numbers within each vehicle's "
                f"[thrust_min, thrust_max] N (saturate with Mixer.mix), got shape {f.shape}{where}"
            )

    def set_external_force(self, force: np.ndarray, ids: np.ndarray | None = None) -> None:
        """World-frame forces (N) on the centres of mass, (N, 3), held until changed (e.g. the wind force A w)."""
        sel = slice(None) if ids is None else np.asarray(ids, dtype=int)
        self.xfrc_applied[sel, :3] = force

    def _sync_gyroscopic(self, thrusts: np.ndarray, sel) -> None:
        """Give each flywheel the rotors' net angular momentum h = I_r Omega_Gamma (about body z).

        The flywheel's absolute spin rate is r + its hinge rate; it must equal
        Omega_Gamma = sum(spin_i w_i) = sum(spin_i sqrt f_i) / sqrt(k), the spins of :data:`mixer.ROTOR_SPIN` (an
        airframe's: sum_i spin_i sqrt(f_i / kf_i)), summed in rotor order
        (:func:`quadsim.kernels.gyroscopic_momentum`).
        """
        if self._flywheel_dof is None:
            return
        rows = self._rows if isinstance(sel, slice) and sel == slice(None) else np.arange(self.n)[sel]
        thrusts = np.asarray(thrusts, dtype=float).reshape(len(rows), self.n_rotors)
        kernels.gyroscopic_momentum(thrusts, self._spin, self._spin_scale, rows, self.qvel, self._flywheel_dof)

    def _forward(self, sel: np.ndarray) -> None:
        """Recompute the derived quantities of vehicles ``sel`` after their state was set."""
        raise NotImplementedError
