"""N quadcopters in one shared MjData: an arena of several vehicles, or the vehicle of a ``dm_control`` Physics.

:class:`ScenePlant` is the plant the closed loop (:class:`quadsim.simulation.ClosedLoop`, keyword ``plant``) steps
when the vehicles live in one MuJoCo scene rather than in a batch of separate simulations: the vehicles of
:func:`quadsim.physics.arena.build_arena` (each attached under a name prefix such as ``quad0/``), or the single
vehicle of the ``dm_control`` suite (:mod:`quadsim.suite`), whose Physics owns the MjData. Each vehicle's state,
commands and body row are live (N, ...) views into the scene's arrays, so every stage of the loop reads them as it
reads :class:`~quadsim.physics.batch_plant.BatchPlant`'s.

What sharing one MjData means
------------------------------
* One clock: every step advances the whole scene. A vehicle the loop has stopped (``step(ids=...)`` leaves it out)
  stays in the scene as a passive body with its rotors at their minimum thrust.
* Vehicles interact physically (contacts). And a state MuJoCo must reset (NaN, inf or huge) resets the whole
  MjData: :meth:`ScenePlant.failed` then reports every vehicle. One vehicle's failure cannot be kept from the
  others here; :class:`~quadsim.physics.batch_plant.BatchPlant` isolates them.
* The vehicles must be laid out alike and one after another (as :func:`~quadsim.physics.arena.build_arena` attaches
  them): same joints, actuators and bodies each, so that row i of every array is vehicle i.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from quadsim.physics.model import ROTOR_ACTUATORS
from quadsim.physics.params import QuadParams, stack_params
from quadsim.physics.vehicle_arrays import VehicleArrays

__all__ = ["ScenePlant"]

_W = mujoco.mjtWarning
_INSTABILITY_WARNINGS = (_W.mjWARN_BADQPOS, _W.mjWARN_BADQVEL, _W.mjWARN_BADQACC)


def _rows(array: np.ndarray, starts: list[int], width: int, what: str) -> np.ndarray:
    """A live (N, width) view of ``array`` whose row i starts at ``starts[i]``: the blocks must be consecutive."""
    first = starts[0]
    if starts != [first + i * width for i in range(len(starts))]:
        raise ValueError(
            f"ScenePlant: the vehicles' {what} must be consecutive blocks of {width} (attach them one after another, "
            f"as quadsim.physics.arena.build_arena does), found blocks at {starts}"
        )
    return array[first : first + len(starts) * width].reshape(len(starts), width, *array.shape[1:])


class ScenePlant(VehicleArrays):
    """N quadcopters in one MuJoCo model and data (module docstring).

    Parameters
    ----------
    model, data
        The scene. ``data`` is stepped in place (a ``dm_control`` Physics's ``physics.data.ptr`` works).
    params
        The vehicles' :class:`~quadsim.physics.params.QuadParams` (one for all, or one per vehicle): the values the
        scene was built with (thrust limits, k).
    prefixes
        The name prefix of each vehicle's elements (``""`` for the plain model of
        :func:`~quadsim.physics.model.build_model`, ``"quad0/"`` ... for an arena's).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        params: QuadParams | Sequence[QuadParams] | None = None,
        *,
        prefixes: Sequence[str] = ("",),
    ) -> None:
        prefixes = list(prefixes)
        if not prefixes:
            raise ValueError("ScenePlant: prefixes must name at least one vehicle")
        n = len(prefixes)
        self.model, self.data = model, data
        try:
            roots = [model.joint(f"{p}root") for p in prefixes]
            rotors = [[model.actuator(f"{p}{a}").id for a in ROTOR_ACTUATORS] for p in prefixes]
            bodies = [model.body(f"{p}quad").id for p in prefixes]
        except KeyError as err:
            raise ValueError(f"ScenePlant: the scene has no vehicle element {err} (prefixes {prefixes})") from None
        flywheel = all(f"{p}flywheel" in {model.joint(j).name for j in range(model.njnt)} for p in prefixes)
        nq, nv = (8, 7) if flywheel else (7, 6)
        for p, r in zip(prefixes, rotors, strict=True):
            if r != list(range(r[0], r[0] + 4)):
                raise ValueError(f"ScenePlant: vehicle {p!r} must list its actuators {ROTOR_ACTUATORS} first, in order")
        nu = rotors[1][0] - rotors[0][0] if n > 1 else model.nu - rotors[0][0]
        nbody = bodies[1] - bodies[0] if n > 1 else 1
        self.qpos = _rows(data.qpos, [int(r.qposadr[0]) for r in roots], nq, "joints (qpos)")
        self.qvel = _rows(data.qvel, [int(r.dofadr[0]) for r in roots], nv, "joints (qvel)")
        self.ctrl = _rows(data.ctrl, [r[0] for r in rotors], nu, "actuators")
        self.xfrc_applied = _rows(data.xfrc_applied, bodies, nbody, "bodies")[:, 0]
        self.act = None
        stacked = stack_params(params or QuadParams.preset("paper"), n)
        if np.any(stacked.motor_tau > 0):
            starts = [int(model.actuator_actadr[r[0]]) for r in rotors]
            self.act = _rows(data.act, starts, starts[1] - starts[0] if n > 1 else 4, "motor states (act)")
        self.prefixes = prefixes
        self._qpos0 = _rows(model.qpos0, [int(r.qposadr[0]) for r in roots], nq, "joints (qpos0)").copy()
        self._init_vehicles(stacked, flywheel=flywheel)
        #: (N, 3) start positions (m, world frame): the vehicles' initial poses in the scene.
        self.home = self._qpos0[:, 0:3].copy()
        self._hover = np.repeat(stacked.hover_thrust[:, None] / 4, 4, axis=1)
        self._warnings = self._warning_count()
        self.reset()

    @property
    def physics_dt(self) -> float:
        """Physics step (s)."""
        return float(self.model.opt.timestep)

    def _warning_count(self) -> int:
        return int(sum(self.data.warning[w].number for w in _INSTABILITY_WARNINGS))

    def failed(self) -> np.ndarray:
        """(N,) bool: all True once MuJoCo has had to reset the scene's state (NaN, inf or huge) since the last full
        reset, for it resets every vehicle at once."""
        return np.full(self.n, self._warning_count() > self._warnings)

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Vehicles ``ids`` (default: all; all of them: the whole scene, its clock and instability count included)
        back to their initial pose at rest, rotors at hover thrust, external forces cleared."""
        if ids is None or np.array_equal(np.unique(np.asarray(ids, dtype=int)), np.arange(self.n)):
            mujoco.mj_resetData(self.model, self.data)  # every vehicle: the whole scene (and its warnings)
            self._warnings = self._warning_count()
            sel = np.arange(self.n)
        else:
            sel = np.asarray(ids, dtype=int)
            self.qpos[sel] = self._qpos0[sel]
            self.qvel[sel] = 0.0
        self.ctrl[sel, :4] = self._hover[sel]
        if self.act is not None:
            self.act[sel, :4] = self._hover[sel]
        self.xfrc_applied[sel] = 0.0
        self._sync_gyroscopic(self.thrusts[sel], sel)
        self._forward(sel)

    def _forward(self, sel: np.ndarray) -> None:
        mujoco.mj_forward(self.model, self.data)

    def step(self, nstep: int = 1, ids: np.ndarray | None = None) -> None:
        """Advance the scene ``nstep`` physics steps; vehicles left out of ``ids`` fly with their rotors at minimum."""
        if ids is not None:
            off = np.ones(self.n, dtype=bool)
            off[np.asarray(ids, dtype=int)] = False
            self.ctrl[off, :4] = self.thrust_min[off]
        if self._lagged:
            for _ in range(nstep):  # the lagged thrusts change within the period: refresh the flywheels each step
                mujoco.mj_step(self.model, self.data)
                self._sync_gyroscopic(self.thrusts, slice(None))
        else:
            mujoco.mj_step(self.model, self.data, nstep)

    # ------------------------------------------------------------------ rendering
    def get_model(self, vehicle: int = 0) -> mujoco.MjModel:
        """The scene's model (every vehicle is in it)."""
        return self.model

    def get_data(self, vehicle: int = 0, data: mujoco.MjData | None = None) -> mujoco.MjData:
        """The scene's MjData itself (``data`` is ignored: nothing needs copying)."""
        return self.data
