"""N quadcopters in one :class:`mujoco.batch.Batch`: rotor commands in, rigid-body states out, per vehicle.

:class:`BatchPlant` is what the closed loop steps (:class:`quadsim.simulation.ClosedLoop`): every vehicle is one
simulation of the batch, stepped on MuJoCo's C++ thread pool with the GIL released, with live (N, ...) views of
its state (``qpos``, ``qvel``, ``ctrl``, ``xfrc_applied``). It knows the same state layout as
:class:`~quadsim.physics.plant.QuadPlant` (free joint ``root`` first: world-frame linear velocity, body-frame angular
velocity, quaternion scalar first; the ``flywheel`` hinge that carries the gyroscopic term,
:mod:`quadsim.physics.model`).

Per-vehicle physical parameters: vehicles whose :class:`~quadsim.physics.params.QuadParams` differ run on their own
compiled model (``Batch.set_models``), each built by :func:`quadsim.physics.model.build_model` from the same
template, so
every value and every constant MuJoCo derives from them (body masses and inertias, rotor gears and limits, drag
coefficients, arm length, gravity) comes from the one builder; one model is compiled per distinct parameter set.
(``Batch.expand`` would copy a chosen subset of model fields per simulation instead; the builder writes more of them
than a hand-kept list would stay in step with.)

Failures stay per vehicle: MuJoCo resets a simulation whose state turns NaN, infinite or huge (a warning counter
rises); :meth:`BatchPlant.failed` reports those vehicles, and no other simulation is touched.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np

from quadsim.physics.mixer import ROTOR_SPIN
from quadsim.physics.model import DEFAULT_PHYSICS_DT, ROTOR_ACTUATORS, build_model
from quadsim.physics.params import QuadParams, stack_params
from quadsim.physics.rotations import euler_from_quat, quat_from_euler

__all__ = ["BatchPlant"]

#: MuJoCo's warnings for a state it had to reset (NaN, inf or a huge value in qpos, qvel or qacc): consecutive.
_INSTABILITY_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert _INSTABILITY_WARNINGS.stop - _INSTABILITY_WARNINGS.start == 3


class BatchPlant:
    """N quadcopters simulated by one :class:`mujoco.batch.Batch` (persistent: one MjData per vehicle).

    Parameters
    ----------
    params
        One :class:`~quadsim.physics.params.QuadParams` for every vehicle, or one per vehicle.
    n
        Number of vehicles (default: ``len(params)``, or 1 with a single QuadParams).
    physics_dt
        Physics step (s).
    nthread
        Threads of the batch (0: all CPUs).
    **model_kwargs
        Passed to :func:`quadsim.physics.model.build_model` (``integrator``, ``drag``, ``gyroscopic``).
    """

    def __init__(
        self,
        params: QuadParams | Sequence[QuadParams] | None = None,
        *,
        n: int | None = None,
        physics_dt: float = DEFAULT_PHYSICS_DT,
        nthread: int = 0,
        **model_kwargs,
    ) -> None:
        params = params or QuadParams.preset("paper")
        if n is None:
            n = 1 if isinstance(params, QuadParams) else len(params)
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f"BatchPlant: n must be an integer >= 1 (vehicles), got {n!r}")
        if not (isinstance(nthread, int) and nthread >= 0):
            raise ValueError(f"BatchPlant: nthread must be an integer >= 0 (0 = all CPUs), got {nthread!r}")
        self.params = stack_params(params, n)
        self.n = n
        models: dict[QuadParams, mujoco.MjModel] = {}
        for p in self.params.items:
            if p not in models:
                models[p] = build_model(p, timestep=physics_dt, **model_kwargs)
        self.model = next(iter(models.values()))
        m = self.model
        if [m.actuator(name).id for name in ROTOR_ACTUATORS] != [0, 1, 2, 3]:
            raise ValueError(f"the MJCF must list the actuators {ROTOR_ACTUATORS} first, in that order")
        root = m.joint("root")
        if root.id != 0 or root.qposadr[0] != 0:
            raise ValueError("the MJCF must have the free joint 'root' first (the loop reads qpos[0:7] as its state)")
        self.batch = mujoco.batch.Batch(m, n, nthread=nthread, persistent=True)
        if len(models) > 1:
            self.batch.set_models([models[p] for p in self.params.items])
        self._models = models
        self._key = m.key("hover").id
        self._body = m.body("quad").id
        try:
            self._flywheel_dof: int | None = int(m.joint("flywheel").dofadr[0])
        except KeyError:
            self._flywheel_dof = None
        self._lagged = bool(np.any(self.params.motor_tau > 0))
        self._inv_sqrt_k = 1.0 / np.sqrt(self.params.k)
        self.thrust_min = self.params.thrust_min[:, None]  # (N, 1) N
        self.thrust_max = self.params.thrust_max[:, None]
        b = self.batch
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.xfrc_applied = b.bind("xfrc_applied")
        self.act = b.bind("act") if m.na else None
        self._warnings = np.zeros(n, dtype=np.int64)
        self.reset()

    # ------------------------------------------------------------------ state (copies, paper frames)
    @property
    def physics_dt(self) -> float:
        """Physics step (s)."""
        return float(self.model.opt.timestep)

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
        """Rotor thrusts acting now (N), (N, 4): the commands, or the lagged thrusts when ``motor_tau > 0``."""
        return (self.act[:, :4] if self._lagged else self.ctrl[:, :4]).copy()

    def failed(self) -> np.ndarray:
        """(N,) bool: the vehicles whose state MuJoCo found NaN, infinite or huge since their last reset."""
        return self.batch.warning[:, _INSTABILITY_WARNINGS, 1].sum(axis=1) > self._warnings

    # ------------------------------------------------------------------ commands
    def reset(self, ids: np.ndarray | None = None) -> None:
        """Vehicles ``ids`` (default: all) back to the ``hover`` keyframe, external forces cleared."""
        sel = slice(None) if ids is None else np.asarray(ids, dtype=int)
        self.batch.reset(None if ids is None else sel, keyframe=self._key)
        self.xfrc_applied[sel] = 0.0
        self._warnings[sel] = self.batch.warning[sel, _INSTABILITY_WARNINGS, 1].sum(axis=1)
        self._sync_gyroscopic(self.thrusts[sel], sel)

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
                    f"BatchPlant.set_state: {name} must be 3 finite numbers or ({len(sel)}, 3) of them (a row per "
                    f"vehicle), got shape {value.shape}: {given!r}"
                )
            values[name] = np.broadcast_to(value, (len(sel), 3))
        self.qpos[sel, 0:3] = values["position"]
        self.qpos[sel, 3:7] = quat_from_euler(values["euler"])
        self.qvel[sel, 0:3] = values["velocity"]
        self.qvel[sel, 3:6] = values["body_rates"]
        self._sync_gyroscopic(self.thrusts[sel], sel)
        self.batch.forward(sel)

    def apply_thrusts(self, thrusts: np.ndarray, ids: np.ndarray | None = None) -> None:
        """Command the rotor thrusts (N), (N, 4) or (len(ids), 4), already within each vehicle's limits.

        Out-of-range or non-finite commands raise ValueError naming the vehicle: MuJoCo would clip them silently.
        """
        sel = slice(None) if ids is None else np.asarray(ids, dtype=int)
        f = np.asarray(thrusts, dtype=float)
        lo, hi = self.thrust_min[sel], self.thrust_max[sel]
        ok = (f >= lo) & (f <= hi)  # False for NaN too
        if f.shape != self.ctrl[sel, :4].shape or not ok.all():
            bad = np.argwhere(~ok)[0, 0] if f.shape == self.ctrl[sel, :4].shape else None
            where = "" if bad is None else f" (vehicle {np.arange(self.n)[sel][bad]}: {f[bad]})"
            raise ValueError(
                f"thrusts must be an array of shape {self.ctrl[sel, :4].shape} of finite numbers within each "
                f"vehicle's [thrust_min, thrust_max] N (saturate with Mixer.mix), got shape {f.shape}{where}"
            )
        self.ctrl[sel, :4] = f
        self._sync_gyroscopic(f, sel)

    def set_external_force(self, force: np.ndarray, ids: np.ndarray | None = None) -> None:
        """World-frame forces (N) on the centres of mass, (N, 3), held until changed (e.g. the wind force A w)."""
        sel = slice(None) if ids is None else np.asarray(ids, dtype=int)
        self.xfrc_applied[sel, self._body, :3] = force

    def _sync_gyroscopic(self, thrusts: np.ndarray, sel) -> None:
        """Give each flywheel the rotors' net angular momentum h = I_r Omega_Gamma (about body z).

        The flywheel's absolute spin rate is r + its hinge rate; it must equal
        Omega_Gamma = sum(spin_i w_i) = sum(spin_i sqrt f_i) / sqrt(k), the spins of :data:`mixer.ROTOR_SPIN`.
        """
        if self._flywheel_dof is None:
            return
        omega_gamma = np.einsum("ni,i->n", np.sqrt(thrusts), ROTOR_SPIN) * self._inv_sqrt_k[sel]
        self.qvel[sel, self._flywheel_dof] = omega_gamma - self.qvel[sel, 5]

    def step(self, nstep: int = 1, ids: np.ndarray | None = None) -> None:
        """Advance vehicles ``ids`` (default: all) ``nstep`` physics steps with their current commands."""
        ids = None if ids is None else np.asarray(ids, dtype=int)
        if self._lagged:
            # The lagged thrusts change within the period: refresh the gyroscopic momentum after each step.
            sel = slice(None) if ids is None else ids
            for _ in range(nstep):
                self.batch.step(ids, nstep=1)
                self._sync_gyroscopic(self.thrusts[sel], sel)
        else:
            self.batch.step(ids, nstep=nstep)

    # ------------------------------------------------------------------ one vehicle, for rendering
    def get_model(self, vehicle: int = 0) -> mujoco.MjModel:
        """The compiled model of ``vehicle`` (shared by vehicles with equal parameters)."""
        return self._models[self.params.items[vehicle]]

    def get_data(self, vehicle: int = 0, data: mujoco.MjData | None = None) -> mujoco.MjData:
        """``vehicle``'s whole MjData (into ``data`` when given), e.g. for :class:`mujoco.Renderer`."""
        return self.batch.get_data(vehicle, data)
