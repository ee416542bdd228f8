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

Airframes
---------
The vehicles may instead be :class:`~quadsim.physics.airframe.Airframe` s (any number R >= 4 of rotors), each model
built by :func:`quadsim.physics.airframe_model.build_airframe_spec`; again one compiled model per distinct airframe.
One Batch holds models of one MjData layout only (``Batch.set_models`` refuses others: "model 1 does not give mjData
the batch model's layout"): the same number of rotors, with or without a flywheel (rotor inertia > 0) and a motor
lag, all plus quads or all airframes (their MJCFs differ in geoms). A plant of vehicles of different layouts is a
ValueError; :func:`quadsim.simulation.simulate_batch` flies such configs as one batch per layout.

Motor lag (airframes with tau_up or tau_down > 0): each rotor's thrust f follows its command c through a first-order
lag, ``f(t) = c + (f_0 - c) exp(-t / tau)`` over a control period (the command is constant within it, so f
approaches it monotonically and one time constant holds for the whole period: ``tau_up`` where c > f_0, else
``tau_down``). The plant sets that time constant per vehicle and rotor at the start of each :meth:`BatchPlant.step`,
as per-simulation model values (``Batch.expand("actuator_dynprm")``; ``actuator_dynprm`` is not an input of
``mj_setConst``, so no ``set_const()`` is needed), or in each vehicle's own copy of its model when the batch holds
several models (``set_models`` forbids ``expand``). The rotor actuators use MuJoCo's ``filter`` dynamics (act_dot =
(c - act) / tau), integrated by the rigid body's RK4 with the state, and after every physics step the plant sets
each lagged thrust to its exact value above. MuJoCo's ``filterexact`` is not used: under RK4 it applies its exact
discount to the RK4-averaged act_dot, i.e. twice (measured: a 0.5 N step at tau = 12.5 ms is 0.075 N short of the
exact response after 30 ms at a 10-ms step, 0.0046 N at 1 ms; ``filter`` is 7e-4 N off at 10 ms, 4e-8 N at 1 ms, and
the correction makes it exact). The rigid body sees the lagged thrust to RK4's order within each step: take a
physics step well below the time constant (``tests/test_airframe_loop.py`` measures it). MuJoCo's filter time
constant is at least half the physics step (a motor with tau = 0 one way is ideal in that direction: its thrust is
set to the command after the step).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.physics.airframe_model import build_airframe_spec, rotor_actuator_names
from quadsim.physics.model import DEFAULT_PHYSICS_DT, ROTOR_ACTUATORS, build_model
from quadsim.physics.params import QuadParams, stack_params
from quadsim.physics.vehicle_arrays import VehicleArrays, lagged_thrusts, motor_lag_period

__all__ = ["BatchPlant", "build_plant_model", "model_layout"]

#: MuJoCo's warnings for a state it had to reset (NaN, inf or a huge value in qpos, qvel or qacc): consecutive.
_INSTABILITY_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert _INSTABILITY_WARNINGS.stop - _INSTABILITY_WARNINGS.start == 3


def model_layout(vehicle: QuadParams | Airframe, **model_kwargs) -> tuple:
    """What decides the MjData layout of a vehicle's model: its kind (plus quad or airframe), rotors, flywheel and
    motor lag (and the model options ``drag`` and ``gyroscopic``). Vehicles of equal layouts share a Batch."""
    drag, gyro = model_kwargs.get("drag", True), model_kwargs.get("gyroscopic", True)
    if isinstance(vehicle, Airframe):
        return ("airframe", vehicle.n_rotors, gyro and vehicle.rotor_inertia > 0, vehicle.motor_lagged, drag)
    return ("quad", 4, gyro and vehicle.Ir > 0, vehicle.motor_tau > 0, drag)


def build_plant_model(vehicle: QuadParams | Airframe, *, physics_dt: float = DEFAULT_PHYSICS_DT, **model_kwargs):
    """The compiled model a plant flies: :func:`~quadsim.physics.model.build_model` of a QuadParams, or
    :func:`~quadsim.physics.airframe_model.build_airframe_spec` of an Airframe with its motor lag as the plant runs
    it (``filter`` dynamics at tau_up, or tau_down when tau_up = 0; module docstring)."""
    if not isinstance(vehicle, Airframe):
        return build_model(vehicle, timestep=physics_dt, **model_kwargs)
    lag = "none" if not vehicle.motor_lagged else ("up" if vehicle.tau_up > 0 else "down")
    spec = build_airframe_spec(vehicle, timestep=physics_dt, motor_lag=lag, **model_kwargs)
    if lag != "none":
        tau = vehicle.tau_up if lag == "up" else vehicle.tau_down
        for name in rotor_actuator_names(vehicle.n_rotors):
            act = spec.actuator(name)
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTER
            act.dynprm = [max(tau, physics_dt / 2)] + [0.0] * 9
    return spec.compile()


class BatchPlant(VehicleArrays):
    """N quadcopters simulated by one :class:`mujoco.batch.Batch` (persistent: one MjData per vehicle).

    Parameters
    ----------
    params
        One :class:`~quadsim.physics.params.QuadParams` or :class:`~quadsim.physics.airframe.Airframe` for every
        vehicle, or one per vehicle (all of one model layout: :func:`model_layout`).
    n
        Number of vehicles (default: ``len(params)``, or 1 with a single QuadParams or Airframe).
    physics_dt
        Physics step (s).
    nthread
        Threads of the batch (0: all CPUs).
    **model_kwargs
        Passed to :func:`quadsim.physics.model.build_model` (``integrator``, ``drag``, ``gyroscopic``).
    """

    def __init__(
        self,
        params: QuadParams | Airframe | Sequence[QuadParams | Airframe] | None = None,
        *,
        n: int | None = None,
        physics_dt: float = DEFAULT_PHYSICS_DT,
        nthread: int = 0,
        **model_kwargs,
    ) -> None:
        params = params or QuadParams.preset("paper")
        single = isinstance(params, QuadParams | Airframe)
        if n is None:
            n = 1 if single else len(params)
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f"BatchPlant: n must be an integer >= 1 (vehicles), got {n!r}")
        if not (isinstance(nthread, int) and nthread >= 0):
            raise ValueError(f"BatchPlant: nthread must be an integer >= 0 (0 = all CPUs), got {nthread!r}")
        items = (params,) * n if single else tuple(params)
        kinds = {isinstance(p, Airframe) for p in items}
        if len(kinds) > 1:
            raise ValueError(
                "BatchPlant: params mixes QuadParams (the plus-quad MJCF) and Airframes (the airframe MJCF), models of "
                "different layouts, which one mujoco.batch.Batch cannot hold; fly them in separate plants "
                "(simulate_batch does)"
            )
        airframes = kinds == {True}
        if airframes:
            if len(items) != n:
                raise ValueError(
                    f"BatchPlant: params: need one Airframe or {n} of them (one per vehicle), got {len(items)}"
                )
        else:
            stacked = stack_params(params, n)
            items = stacked.items
        layouts = [model_layout(p, **model_kwargs) for p in items]
        for i, layout in enumerate(layouts):
            if layout != layouts[0]:
                raise ValueError(
                    f"BatchPlant: vehicle {i} ({_label(items[i])}: {_describe(layout)}) and vehicle 0 "
                    f"({_label(items[0])}: {_describe(layouts[0])}) have MuJoCo models of different layouts, which "
                    "one mujoco.batch.Batch cannot hold; fly them in separate plants (simulate_batch does)"
                )
        models: dict[QuadParams | Airframe, mujoco.MjModel] = {}
        for p in items:
            if p not in models:
                models[p] = build_plant_model(p, physics_dt=physics_dt, **model_kwargs)
        self.model = next(iter(models.values()))
        m = self.model
        rotor_names = rotor_actuator_names(items[0].n_rotors) if airframes else ROTOR_ACTUATORS
        if [m.actuator(name).id for name in rotor_names] != list(range(len(rotor_names))):
            raise ValueError(f"the MJCF must list the actuators {rotor_names} first, in that order")
        root = m.joint("root")
        if root.id != 0 or root.qposadr[0] != 0:
            raise ValueError("the MJCF must have the free joint 'root' first (the loop reads qpos[0:7] as its state)")
        self.batch = mujoco.batch.Batch(m, n, nthread=nthread, persistent=True)
        #: Per-vehicle copies of the models, when each vehicle's motor time constants must be set in its own model.
        self._vehicle_models: list[mujoco.MjModel] | None = None
        self._dynprm: np.ndarray | None = None
        asymmetric = airframes and any(a.motor_lagged and a.tau_up != a.tau_down for a in items)
        if asymmetric and len(models) > 1:
            self._vehicle_models = [copy.copy(models[p]) for p in items]
            self.batch.set_models(self._vehicle_models)
        elif len(models) > 1:
            self.batch.set_models([models[p] for p in items])
        elif asymmetric:
            self._dynprm = self.batch.expand("actuator_dynprm")  # (N, nu, 10), per simulation
        self._models = models
        self._key = m.key("hover").id
        b = self.batch
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.xfrc_applied = b.bind("xfrc_applied")[:, m.body("quad").id]  # a live (N, 6) view of the body's row
        self.act = b.bind("act") if m.na else None
        if airframes:
            self._init_airframes(items, flywheel=m.njnt > 1)
            up = np.array([[a.tau_up] * a.n_rotors for a in items])
            down = np.array([[a.tau_down] * a.n_rotors for a in items])
            self._tau_up, self._tau_down = up, down
            self._asymmetric = bool(asymmetric)
            self._exact_lag = self._lagged
        else:
            self._init_vehicles(stacked, flywheel=m.njnt > 1)
            self._exact_lag = False  # QuadParams.motor_tau keeps today's filterexact actuators (reproducibility)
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
        if self._exact_lag:
            self._step_lagged(nstep, ids)
        elif self._lagged:
            # The lagged thrusts change within the period: refresh the gyroscopic momentum after each step.
            sel = slice(None) if ids is None else ids
            for _ in range(nstep):
                self.batch.step(ids, nstep=1)
                self._sync_gyroscopic(self.thrusts[sel], sel)
        else:
            self.batch.step(ids, nstep=nstep)

    def _step_lagged(self, nstep: int, ids: np.ndarray | None) -> None:
        """Airframes with a motor lag: one time constant per vehicle and rotor for the period (up or down towards
        the command), then ``nstep`` physics steps, each followed by the exact lagged thrust and the gyroscopic
        momentum (module docstring)."""
        sel = slice(None) if ids is None else ids
        r = self.n_rotors
        command = self.ctrl[sel, :r].copy()
        _, filter_tau, decay = motor_lag_period(
            command, self.act[sel, :r], self._tau_up[sel], self._tau_down[sel], physics_dt=self.physics_dt
        )
        if self._asymmetric:
            if self._dynprm is not None:
                self._dynprm[sel, :r, 0] = filter_tau
            else:
                rows = np.arange(self.n)[sel]
                for row, value in zip(rows.tolist(), filter_tau, strict=True):
                    self._vehicle_models[row].actuator_dynprm[:r, 0] = value
                self.batch.set_models(self._vehicle_models)
        for _ in range(nstep):
            start = self.act[sel, :r].copy()
            self.batch.step(ids, nstep=1)
            self.act[sel, :r] = lagged_thrusts(command, start, decay)
            self._sync_gyroscopic(self.act[sel, :r].copy(), sel)

    # ------------------------------------------------------------------ one vehicle, for rendering
    def get_model(self, vehicle: int = 0) -> mujoco.MjModel:
        """The compiled model of ``vehicle`` (shared by vehicles with equal parameters)."""
        return self._models[self.vehicles[vehicle]]

    def get_data(self, vehicle: int = 0, data: mujoco.MjData | None = None) -> mujoco.MjData:
        """``vehicle``'s whole MjData (into ``data`` when given), e.g. for :class:`mujoco.Renderer`."""
        return self.batch.get_data(vehicle, data)


def _label(vehicle: QuadParams | Airframe) -> str:
    return f"airframe {vehicle.name!r}" if isinstance(vehicle, Airframe) else "QuadParams"


def _describe(layout: tuple) -> str:
    kind, rotors, flywheel, lag, drag = layout
    return (
        f"{'airframe MJCF' if kind == 'airframe' else 'plus-quad MJCF'}, {rotors} rotors, "
        f"{'a' if flywheel else 'no'} flywheel, {'a' if lag else 'no'} motor lag{'' if drag else ', no drag'}"
    )
