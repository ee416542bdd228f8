"""N vehicles in one shared MjData: an arena of several vehicles, or the vehicle of a ``dm_control`` Physics.

:class:`ScenePlant` is the plant the closed loop (:class:`quadsim.simulation.ClosedLoop`, keyword ``plant``) steps
when the vehicles live in one MuJoCo scene rather than in a batch of separate simulations: the vehicles of
:func:`quadsim.physics.arena.build_arena` (each attached under a name prefix such as ``quad0/``), or the single
vehicle of the ``dm_control`` suite (:mod:`quadsim.suite`), whose Physics owns the MjData. Each vehicle's state,
commands and body row are live (N, ...) views into the scene's arrays, so every stage of the loop reads them as it
reads :class:`~quadsim.physics.batch_plant.BatchPlant`'s.

The vehicles are the paper's plus quads (:class:`~quadsim.physics.params.QuadParams`, the model of
:func:`~quadsim.physics.model.build_model`, actuators ``rotor1..4``) or airframes of R rotors each
(:class:`~quadsim.physics.airframe.Airframe`, the model of :func:`~quadsim.physics.batch_plant.build_plant_model`,
actuators ``rotor1..rotorR``): what :attr:`quadsim.simulation.SimulationConfig.plant` names.

What sharing one MjData means
------------------------------
* One clock: every step advances the whole scene. A vehicle the loop has stopped (``step(ids=...)`` leaves it out)
  stays in the scene as a passive body with its rotors at their minimum thrust.
* Vehicles interact physically (contacts). And a state MuJoCo must reset (NaN, inf or huge) resets the whole
  MjData: :meth:`ScenePlant.failed` then reports every vehicle. One vehicle's failure cannot be kept from the
  others here; :class:`~quadsim.physics.batch_plant.BatchPlant` isolates them.
* The vehicles of one plant must be laid out alike and one after another (as
  :func:`~quadsim.physics.arena.build_arena` attaches them): same joints, actuators and bodies each, so that row i
  of every array is vehicle i. Vehicles of different layouts (a plus quad and a Crazyflie, a quad and a hexacopter)
  share a scene as several plants, one per layout (:meth:`quadsim.physics.arena.Arena.plants`), each built with
  ``owns_scene=False`` and stepped together by :func:`step_scene` (one clock for all).

Motor lag
---------
Plus quads with ``QuadParams.motor_tau > 0`` keep their ``filterexact`` actuators, the flywheel refreshed after
every physics step. Airframes with a motor time constant run the lag of
:class:`~quadsim.physics.batch_plant.BatchPlant` (its module docstring), with the same functions
(:func:`~quadsim.physics.vehicle_arrays.motor_lag_period`,
:func:`~quadsim.physics.vehicle_arrays.lagged_thrusts`): at the start of each period a time constant per vehicle and
rotor, tau_up where the command c exceeds the acting thrust f_0, else tau_down (with tau_up != tau_down it is written
into the model's ``actuator_dynprm``, at least half a physics step, as MuJoCo's ``filter`` needs), and after every
physics step the exact first-order response ``f = c + (f_0 - c) exp(-dt / tau)``, then the flywheel's momentum of
those thrusts.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.physics.airframe_model import rotor_actuator_names
from quadsim.physics.model import ROTOR_ACTUATORS
from quadsim.physics.params import QuadParams, stack_params
from quadsim.physics.vehicle_arrays import VehicleArrays, lagged_thrusts, motor_lag_period

__all__ = ["ScenePlant", "step_scene"]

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


def _vehicles(params, n: int) -> tuple:
    """One QuadParams or Airframe per vehicle from ``params`` (one for all, or a sequence of n), all of one kind."""
    params = params or QuadParams.preset("paper")
    items = (params,) * n if isinstance(params, QuadParams | Airframe) else tuple(params)
    if len(items) != n:
        raise ValueError(
            f"ScenePlant: params: need one QuadParams or Airframe, or {n} of them (one per prefix), got {len(items)}"
        )
    kinds = {type(p) for p in items}
    if not kinds <= {QuadParams, Airframe}:
        raise ValueError(f"ScenePlant: params must be QuadParams or Airframes, got {sorted(k.__name__ for k in kinds)}")
    if len(kinds) > 1:
        raise ValueError(
            "ScenePlant: params mixes QuadParams (the plus-quad MJCF) and Airframes (the airframe MJCF), vehicles of "
            "different layouts: give each layout its own plant over the scene (quadsim.physics.arena.Arena.plants)"
        )
    return items


class ScenePlant(VehicleArrays):
    """N vehicles in one MuJoCo model and data (module docstring).

    Parameters
    ----------
    model, data
        The scene. ``data`` is stepped in place (a ``dm_control`` Physics's ``physics.data.ptr`` works).
    params
        The vehicles: one :class:`~quadsim.physics.params.QuadParams` or
        :class:`~quadsim.physics.airframe.Airframe` for all, or one per vehicle (all of one model layout,
        :func:`~quadsim.physics.batch_plant.model_layout`): the values the scene was built with (thrust limits,
        spins, motor time constants). Default: the ``paper`` QuadParams.
    prefixes
        The name prefix of each vehicle's elements (``""`` for the plain model of
        :func:`~quadsim.physics.model.build_model`, ``"quad0/"`` ... for an arena's).
    owns_scene
        Whether this plant's vehicles are the whole scene's business: a full :meth:`reset` resets the whole MjData
        (its clock, every body, the instability count). False for one of several plants over one scene
        (:meth:`quadsim.physics.arena.Arena.plants`): a full reset puts back only its own vehicles.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        params: QuadParams | Airframe | Sequence[QuadParams | Airframe] | None = None,
        *,
        prefixes: Sequence[str] = ("",),
        owns_scene: bool = True,
    ) -> None:
        prefixes = list(prefixes)
        if not prefixes:
            raise ValueError("ScenePlant: prefixes must name at least one vehicle")
        if not isinstance(owns_scene, bool):
            raise ValueError(f"ScenePlant: owns_scene must be True or False, got {owns_scene!r}")
        n = len(prefixes)
        items = _vehicles(params, n)
        airframes = isinstance(items[0], Airframe)
        if airframes and len({a.n_rotors for a in items}) > 1:
            raise ValueError(f"ScenePlant: the vehicles of one plant need the same number of rotors, got "
                             f"{[a.n_rotors for a in items]}")  # fmt: skip
        if airframes and len({a.motor_lagged for a in items}) > 1:
            raise ValueError(
                "ScenePlant: the airframes of one plant must all have a motor lag or all none (different model "
                f"layouts), got motor_lagged {[a.motor_lagged for a in items]}"
            )
        rotor_names = rotor_actuator_names(items[0].n_rotors) if airframes else ROTOR_ACTUATORS
        r = len(rotor_names)
        self.model, self.data = model, data
        try:
            roots = [model.joint(f"{p}root") for p in prefixes]
            rotors = [[model.actuator(f"{p}{a}").id for a in rotor_names] for p in prefixes]
            bodies = [model.body(f"{p}quad").id for p in prefixes]
        except KeyError as err:
            raise ValueError(f"ScenePlant: the scene has no vehicle element {err} (prefixes {prefixes})") from None
        flywheel = all(f"{p}flywheel" in {model.joint(j).name for j in range(model.njnt)} for p in prefixes)
        nq, nv = (8, 7) if flywheel else (7, 6)
        for p, ids in zip(prefixes, rotors, strict=True):
            if ids != list(range(ids[0], ids[0] + r)):
                raise ValueError(f"ScenePlant: vehicle {p!r} must list its actuators {rotor_names} first, in order")
        nu = rotors[1][0] - rotors[0][0] if n > 1 else model.nu - rotors[0][0]
        nbody = bodies[1] - bodies[0] if n > 1 else 1
        self.qpos = _rows(data.qpos, [int(j.qposadr[0]) for j in roots], nq, "joints (qpos)")
        self.qvel = _rows(data.qvel, [int(j.dofadr[0]) for j in roots], nv, "joints (qvel)")
        self.ctrl = _rows(data.ctrl, [ids[0] for ids in rotors], nu, "actuators")
        self.xfrc_applied = _rows(data.xfrc_applied, bodies, nbody, "bodies")[:, 0]
        if airframes:
            self._init_airframes(items, flywheel=flywheel)
            self._hover = np.array([a.hover_thrusts() for a in items])  # (N, R) N: the hover keyframe's
        else:
            stacked = stack_params(list(items), n)
            self._init_vehicles(stacked, flywheel=flywheel)
            self._hover = np.repeat(stacked.hover_thrust[:, None] / 4, 4, axis=1)
        self.act = None
        if self._lagged:
            starts = [int(model.actuator_actadr[ids[0]]) for ids in rotors]
            self.act = _rows(data.act, starts, starts[1] - starts[0] if n > 1 else r, "motor states (act)")
        #: Whether the airframes' lag runs here (module docstring, Motor lag); plus quads keep ``filterexact``.
        self._exact_lag = airframes and self._lagged
        #: A live (N, R) view of the rotors' filter time constants in the model, when they change each period.
        self._filter_tau = None
        if self._exact_lag:
            self._tau_up = np.array([[a.tau_up] * r for a in items])
            self._tau_down = np.array([[a.tau_down] * r for a in items])
            if any(a.tau_up != a.tau_down for a in items):
                self._filter_tau = _rows(model.actuator_dynprm, [ids[0] for ids in rotors], nu, "actuators")[:, :r, 0]
        self._period: tuple[np.ndarray, np.ndarray] | None = None  # (commands, decay) of the period being stepped
        self.prefixes = prefixes
        self.owns_scene = owns_scene
        self._qpos0 = _rows(model.qpos0, [int(j.qposadr[0]) for j in roots], nq, "joints (qpos0)").copy()
        #: (N, 3) start positions (m, world frame): the vehicles' initial poses in the scene.
        self.home = self._qpos0[:, 0:3].copy()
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
        """Vehicles ``ids`` (default: all) back to their initial pose at rest, rotors at hover thrust, external
        forces cleared. All of them (a full reset): with ``owns_scene`` the whole scene, its clock and instability
        count included; without it only this plant's vehicles, and :meth:`failed` counts from now."""
        whole = ids is None or np.array_equal(np.unique(np.asarray(ids, dtype=int)), np.arange(self.n))
        if whole and self.owns_scene:
            mujoco.mj_resetData(self.model, self.data)  # every vehicle: the whole scene (and its warnings)
            self._warnings = self._warning_count()
            sel = np.arange(self.n)
        else:
            sel = np.arange(self.n) if ids is None else np.asarray(ids, dtype=int)
            self.qpos[sel] = self._qpos0[sel]
            self.qvel[sel] = 0.0
            if whole:
                self._warnings = self._warning_count()
        r = self.n_rotors
        self.ctrl[sel, :r] = self._hover[sel]
        if self.act is not None:
            self.act[sel, :r] = self._hover[sel]
        self.xfrc_applied[sel] = 0.0
        self._sync_gyroscopic(self.thrusts[sel], sel)
        self._forward(sel)

    def _forward(self, sel: np.ndarray) -> None:
        mujoco.mj_forward(self.model, self.data)

    def step(self, nstep: int = 1, ids: np.ndarray | None = None) -> None:
        """Advance the scene ``nstep`` physics steps; vehicles left out of ``ids`` fly with their rotors at minimum.

        Other plants over the same scene hold their commands; step them together with :func:`step_scene`."""
        step_scene([self], nstep, [ids])

    def _begin_physics(self, ids: np.ndarray | None) -> None:
        """Before a period's physics: the stopped vehicles' rotors at minimum; the period's motor lag constants."""
        r = self.n_rotors
        if ids is not None:
            off = np.ones(self.n, dtype=bool)
            off[np.asarray(ids, dtype=int)] = False
            self.ctrl[off, :r] = self.thrust_min[off]
        if self._exact_lag:
            command = self.ctrl[:, :r].copy()
            _, filter_tau, decay = motor_lag_period(
                command, self.act[:, :r], self._tau_up, self._tau_down, physics_dt=self.physics_dt
            )
            if self._filter_tau is not None:
                self._filter_tau[...] = filter_tau
            self._period = (command, decay)

    def _end_physics_step(self, start: np.ndarray | None) -> None:
        """After one physics step (lagged vehicles): the exact lagged thrusts (airframes, from the thrusts ``start``
        before the step), then the flywheels' momentum of the thrusts acting now."""
        if self._exact_lag:
            r = self.n_rotors
            command, decay = self._period
            self.act[:, :r] = lagged_thrusts(command, start, decay)
            self._sync_gyroscopic(self.act[:, :r].copy(), slice(None))
        else:
            self._sync_gyroscopic(self.thrusts, slice(None))

    # ------------------------------------------------------------------ rendering
    def get_model(self, vehicle: int = 0) -> mujoco.MjModel:
        """The scene's model (every vehicle is in it)."""
        return self.model

    def get_data(self, vehicle: int = 0, data: mujoco.MjData | None = None) -> mujoco.MjData:
        """The scene's MjData itself (``data`` is ignored: nothing needs copying)."""
        return self.data


def step_scene(plants: Sequence[ScenePlant], nstep: int = 1, ids: Sequence[np.ndarray | None] | None = None) -> None:
    """Advance a scene shared by several plants ``nstep`` physics steps: one clock for all of them.

    Parameters
    ----------
    plants
        Plants over one MjData (e.g. :meth:`quadsim.physics.arena.Arena.plants`), each at most once.
    nstep
        Physics steps, >= 1.
    ids
        Per plant, the vehicles flying (the others' rotors at their minimum thrust), or None for all of them.
        Default: every vehicle of every plant flies.
    """
    plants = list(plants)
    if not plants or not all(isinstance(p, ScenePlant) for p in plants):
        raise ValueError("step_scene: plants must be one or more ScenePlants")
    if len({id(p) for p in plants}) != len(plants):
        raise ValueError("step_scene: plants must name each plant once")
    model, data = plants[0].model, plants[0].data
    if any(p.data is not data or p.model is not model for p in plants):
        raise ValueError("step_scene: the plants must share one model and MjData (one scene)")
    if not (isinstance(nstep, int | np.integer) and nstep >= 1):
        raise ValueError(f"step_scene: nstep must be an integer >= 1 (physics steps), got {nstep!r}")
    ids = [None] * len(plants) if ids is None else list(ids)
    if len(ids) != len(plants):
        raise ValueError(f"step_scene: ids must give one entry per plant ({len(plants)}), got {len(ids)}")
    for plant, flying in zip(plants, ids, strict=True):
        plant._begin_physics(flying)
    lagged = [p for p in plants if p._lagged]
    if not lagged:
        mujoco.mj_step(model, data, nstep)
        return
    for _ in range(nstep):  # the lagged thrusts change within the period: corrected and synced after each step
        starts = [p.act[:, : p.n_rotors].copy() if p._exact_lag else None for p in lagged]
        mujoco.mj_step(model, data)
        for plant, start in zip(lagged, starts, strict=True):
            plant._end_physics_step(start)
