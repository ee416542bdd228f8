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

from quadsim.physics.model import DEFAULT_PHYSICS_DT, ROTOR_ACTUATORS, build_model
from quadsim.physics.params import QuadParams, stack_params
from quadsim.physics.vehicle_arrays import VehicleArrays

__all__ = ["BatchPlant"]

#: MuJoCo's warnings for a state it had to reset (NaN, inf or a huge value in qpos, qvel or qacc): consecutive.
_INSTABILITY_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert _INSTABILITY_WARNINGS.stop - _INSTABILITY_WARNINGS.start == 3


class BatchPlant(VehicleArrays):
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
        stacked = stack_params(params, n)
        models: dict[QuadParams, mujoco.MjModel] = {}
        for p in stacked.items:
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
            self.batch.set_models([models[p] for p in stacked.items])
        self._models = models
        self._key = m.key("hover").id
        b = self.batch
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.xfrc_applied = b.bind("xfrc_applied")[:, m.body("quad").id]  # a live (N, 6) view of the body's row
        self.act = b.bind("act") if m.na else None
        self._init_vehicles(stacked, flywheel=m.njnt > 1)
        #: (N, 3) start positions (m, world frame): the hover keyframe's.
        self.home = np.tile(m.key_qpos[self._key, 0:3], (n, 1))
        self._warnings = np.zeros(n, dtype=np.int64)
        #: A live (N, 3) view of the instability warnings' counters (the batch's warning array lives as long as it).
        self._instability = b.warning[:, _INSTABILITY_WARNINGS, 1]
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def physics_dt(self) -> float:
        """Physics step (s)."""
        return float(self.model.opt.timestep)

    def failed(self) -> np.ndarray:
        """(N,) bool: the vehicles whose state MuJoCo found NaN, infinite or huge since their last reset."""
        return self._instability.sum(axis=1) > self._warnings

    # ------------------------------------------------------------------ commands
    def reset(self, ids: np.ndarray | None = None) -> None:
        """Vehicles ``ids`` (default: all) back to the ``hover`` keyframe, external forces cleared."""
        sel = slice(None) if ids is None else np.asarray(ids, dtype=int)
        self.batch.reset(None if ids is None else sel, keyframe=self._key)
        self.xfrc_applied[sel] = 0.0
        self._warnings[sel] = self._instability[sel].sum(axis=1)
        self._sync_gyroscopic(self.thrusts[sel], sel)

    def _forward(self, sel: np.ndarray) -> None:
        self.batch.forward(sel)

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
