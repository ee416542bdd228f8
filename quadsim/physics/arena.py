"""The vehicle as a composable model, and arenas of several vehicles built with MuJoCo's ``MjSpec.attach``.

:func:`vehicle_spec` returns the vehicle as an attachable :class:`mujoco.MjSpec` (the MJCF template filled from a
:class:`~quadsim.physics.params.QuadParams` by :func:`~quadsim.physics.model.build_spec`, or from an
:class:`~quadsim.physics.airframe.Airframe` of any rotor layout by
:func:`~quadsim.physics.airframe_model.build_airframe_spec`, with the rotor dynamics the plant flies): attach its
body ``quad`` to a frame of any scene of your own with ``frame.attach_body(spec.body("quad"), prefix, "")``, and its
actuators, sensors, cameras and materials come along under the prefix. :func:`build_arena` does that for N vehicles
in a scene (the default floor, or your MJCF file or MjSpec), and :meth:`Arena.plant` gives the
:class:`~quadsim.physics.scene_plant.ScenePlant` that :class:`quadsim.simulation.ClosedLoop` flies (keyword
``plant``), one loop stage per vehicle.

Vehicles of different model layouts
-----------------------------------
One ClosedLoop flies vehicles of one model layout (:func:`~quadsim.physics.batch_plant.model_layout`: plus quad or
airframe, rotors, flywheel, motor lag), so an arena of, say, a Crazyflie and the paper's plus quad is flown by one
loop per layout: :meth:`Arena.plants` gives one ScenePlant per layout (the vehicles of each attached one after
another, in the order of their first appearance; each keeps its prefix ``quad{i}/``), and :meth:`Arena.step`
runs one control period of every loop on the scene's one clock::

    configs = [SimulationConfig(airframe="crazyflie2x"), SimulationConfig()]
    arena = build_arena(params=[c.plant for c in configs])
    loops = [ClosedLoop(c, plant=p) for c, p in zip(configs, arena.plants())]
    arena.step(loops, [[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.3]])

Give the arena each config's :attr:`~quadsim.simulation.SimulationConfig.plant` (what MuJoCo flies: the paper
quad of an ``airframe="paper"`` config is its QuadParams).

Why ``MjSpec`` rather than ``dm_control.mjcf``: MjSpec attaches the vehicle body with its own free joint ``root``
(a frame is not a body), so the attached vehicle has exactly the state layout, the joint-transmission drag
actuators and the numbers of the single-vehicle model; ``dm_control.mjcf`` puts an attached model inside an
attachment body that must carry the free joint itself, and reaching it from quadsim's builder means an MJCF text
round trip, which writes about 6 significant digits (measured: inertia off by 5e-9 kg m^2, gears by 3e-8).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.physics.airframe_model import build_airframe_spec, rotor_actuator_names
from quadsim.physics.batch_plant import build_plant_model, model_layout
from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT, build_spec
from quadsim.physics.params import QuadParams
from quadsim.physics.scene_plant import ScenePlant, step_scene

__all__ = ["Arena", "build_arena", "vehicle_spec"]

#: Distance (m) between neighbouring vehicles of the default placement, a row along world x.
DEFAULT_SPACING = 1.0


def vehicle_spec(params: QuadParams | Airframe | None = None, **model_kwargs) -> mujoco.MjSpec:
    """The vehicle as an attachable :class:`mujoco.MjSpec`: body ``quad`` (free joint ``root``) with its actuators
    and sensors, filled from ``params`` (keywords of :func:`~quadsim.physics.model.build_spec`). Its own keyframe is
    removed: a scene defines its own initial state. Give your scene the vehicle's ``option.timestep`` and
    ``option.integrator`` (RK4) before attaching, or MuJoCo warns of the conflict and keeps the scene's.

    An :class:`~quadsim.physics.airframe.Airframe` gives the model of
    :func:`~quadsim.physics.airframe_model.build_airframe_spec` (actuators ``rotor1..rotorR``) with the rotor
    dynamics of the model the plants fly, :func:`~quadsim.physics.batch_plant.build_plant_model` (with a motor lag:
    MuJoCo's ``filter`` at the time constant the plant starts from); ``model_kwargs`` may then also name
    ``timestep`` (s), ``integrator``, ``drag`` and ``gyroscopic``.
    """
    if not isinstance(params, Airframe):
        spec = build_spec(params, **model_kwargs)
    else:
        kwargs = dict(model_kwargs)
        physics_dt = kwargs.pop("timestep", DEFAULT_PHYSICS_DT)
        spec = build_airframe_spec(params, timestep=physics_dt, motor_lag="none", **kwargs)
        flown = build_plant_model(params, physics_dt=physics_dt, **kwargs)  # the rotor dynamics of the plants
        for name in rotor_actuator_names(params.n_rotors):
            actuator, source = spec.actuator(name), flown.actuator(name)
            actuator.dyntype = mujoco.mjtDyn(int(source.dyntype[0]))
            actuator.dynprm = source.dynprm.tolist()
    spec.delete(spec.key("hover"))
    return spec


def _default_scene() -> mujoco.MjSpec:
    """A floor, a light and an overview camera: the world of the single-vehicle template without its vehicle."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    grid = spec.add_texture(
        name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.2, 0.3, 0.4], rgb2=[0.3, 0.4, 0.5], width=256, height=256,
    )  # fmt: skip
    spec.add_material(name="grid", textures=["", grid.name], texrepeat=[8, 8], reflectance=0.1)
    spec.worldbody.add_light(name="sun", pos=[0, 0, 10], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], material="grid")
    return spec


def _layout_groups(vehicles: Sequence[QuadParams | Airframe]) -> tuple[tuple[int, ...], ...]:
    """The vehicles' indices grouped by model layout (:func:`model_layout`), groups in order of first appearance."""
    groups: dict[tuple, list[int]] = {}
    for i, vehicle in enumerate(vehicles):
        groups.setdefault(model_layout(vehicle), []).append(i)
    return tuple(tuple(g) for g in groups.values())


@dataclass(frozen=True)
class Arena:
    """A compiled scene with N vehicles: ``spec`` (editable), ``model``, ``data``, the vehicles' name ``prefixes``,
    what each is (``params``: its QuadParams or Airframe) and their start ``positions`` (m, world frame, (N, 3))."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    prefixes: tuple[str, ...]
    params: tuple[QuadParams | Airframe, ...]
    positions: np.ndarray

    @property
    def groups(self) -> tuple[tuple[int, ...], ...]:
        """The vehicles (indices into :attr:`prefixes`) of each model layout, in the order of :meth:`plants`."""
        return _layout_groups(self.params)

    def plant(self) -> ScenePlant:
        """The :class:`~quadsim.physics.scene_plant.ScenePlant` of the vehicles, over :attr:`data` (all of one model
        layout; else :meth:`plants`)."""
        if len(self.groups) > 1:
            raise ValueError(
                f"Arena.plant: the vehicles have {len(self.groups)} model layouts (vehicles {list(self.groups)}), and "
                "one plant holds one; use Arena.plants() (one plant per layout) and Arena.step"
            )
        return ScenePlant(self.model, self.data, list(self.params), prefixes=self.prefixes)

    def plants(self) -> tuple[ScenePlant, ...]:
        """One :class:`~quadsim.physics.scene_plant.ScenePlant` per model layout (:attr:`groups`), all over
        :attr:`data`: each flown by its own :class:`quadsim.simulation.ClosedLoop`, stepped together by
        :meth:`step`. With several, each plant's full reset puts back only its own vehicles (``owns_scene=False``)."""
        groups = self.groups
        if len(groups) == 1:
            return (self.plant(),)
        return tuple(
            ScenePlant(
                self.model, self.data, [self.params[i] for i in g], prefixes=[self.prefixes[i] for i in g],
                owns_scene=False,
            )
            for g in groups
        )  # fmt: skip

    def step(self, loops: Sequence, references: Sequence, *, keep: Sequence[str] | None = None) -> list[dict | None]:
        """One control period of every loop on the scene's one clock: each loop's
        :meth:`~quadsim.simulation.ClosedLoop.begin_period`, the scene's physics for all of them
        (:func:`~quadsim.physics.scene_plant.step_scene`), each loop's
        :meth:`~quadsim.simulation.ClosedLoop.end_period`.

        Parameters
        ----------
        loops
            ClosedLoops, each flying a different plant over :attr:`data` (e.g. of :meth:`plants`), all of one
            ``control_dt``.
        references
            Each loop's set-points: (N_j, 4) or (4,) of [z, phi, theta, psi] (m, rad).
        keep
            The recorded signals to return (ClosedLoop.step's ``keep``).

        Returns
        -------
        list
            Each loop's record of the period, or None for a loop whose vehicles have all stopped (they stay in the
            scene as passive bodies with their rotors at minimum thrust). Raises RuntimeError once every vehicle of
            every loop has stopped.
        """
        loops = list(loops)
        references = list(references)
        if not loops or len(references) != len(loops):
            raise ValueError(
                f"Arena.step: need one or more loops and one reference per loop, got {len(loops)} loops and "
                f"{len(references)} references"
            )
        for j, loop in enumerate(loops):
            plant = getattr(loop, "plant", None)
            if not isinstance(plant, ScenePlant) or plant.data is not self.data:
                raise ValueError(f"Arena.step: loops[{j}] does not fly a ScenePlant over this arena's data")
        control_dt = {loop.control_dt for loop in loops}
        if len(control_dt) > 1:
            raise ValueError(f"Arena.step: the loops share one clock, so one control_dt; got {sorted(control_dt)} s")
        flying = [bool(loop.active.any()) for loop in loops]
        if not any(flying):
            raise RuntimeError("Arena.step: every vehicle of every loop has stopped; reset the loops")
        records = [
            loop.begin_period(reference, keep=keep) if fly else None
            for loop, reference, fly in zip(loops, references, flying, strict=True)
        ]
        ids = [None if loop.all_active else np.flatnonzero(loop.active) for loop in loops]
        step_scene([loop.plant for loop in loops], round(control_dt.pop() / float(self.model.opt.timestep)), ids)
        for loop, fly in zip(loops, flying, strict=True):
            if fly:
                loop.end_period()
        return records


def build_arena(
    n: int | None = None,
    *,
    positions: Sequence[Sequence[float]] | None = None,
    scene: str | os.PathLike | mujoco.MjSpec | None = None,
    params: QuadParams | Airframe | Sequence[QuadParams | Airframe] | None = None,
    physics_dt: float = DEFAULT_PHYSICS_DT,
    prefix: str = "quad",
) -> Arena:
    """N vehicles attached to ``scene`` and compiled (module docstring).

    Parameters
    ----------
    n
        Number of vehicles (default: ``len(positions)``, or ``len(params)`` for a sequence).
    positions
        Start position of each vehicle (m, world frame); default: a row along x, :data:`DEFAULT_SPACING` apart, at
        the hover height.
    scene
        An MJCF file, an :class:`mujoco.MjSpec` (edited in place), or None (a floor). Its physics options are set
        to the vehicles': RK4 at ``physics_dt`` and the vehicles' gravity.
    params
        What each vehicle is: one :class:`~quadsim.physics.params.QuadParams` or
        :class:`~quadsim.physics.airframe.Airframe` for every vehicle, or one each (default: the ``paper``
        QuadParams); a config's :attr:`~quadsim.simulation.SimulationConfig.plant`. Vehicles of one model layout are
        attached one after another (module docstring).
    prefix
        Vehicle i's elements are named ``f"{prefix}{i}/..."`` (``quad0/root``, ``quad0/rotor1``, ...).
    """
    single = params is None or isinstance(params, QuadParams | Airframe)
    if positions is not None:
        home = np.asarray(positions, dtype=float)
        if home.ndim != 2 or home.shape[1] != 3 or not np.all(np.isfinite(home)):
            raise ValueError(f"build_arena: positions must be (N, 3) finite numbers (m), got {positions!r}")
        if n is not None and n != len(home):
            raise ValueError(f"build_arena: n ({n}) and len(positions) ({len(home)}) differ")
        n = len(home)
    elif n is None and not single:
        n = len(params)
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"build_arena: n must be an integer >= 1 (vehicles), got {n!r}")
    if positions is None:
        home = np.column_stack([DEFAULT_SPACING * np.arange(n), np.zeros(n), np.full(n, HOVER_HEIGHT)])
    vehicles = (params or QuadParams.preset("paper"),) * n if single else tuple(params)
    if len(vehicles) != n:
        raise ValueError(f"build_arena: params: need one QuadParams or Airframe, or {n} of them, got {len(vehicles)}")
    if not all(isinstance(v, QuadParams | Airframe) for v in vehicles):
        raise ValueError(
            f"build_arena: params must be QuadParams or Airframes, got {[type(v).__name__ for v in vehicles]}"
        )
    gravity = {v.g for v in vehicles}
    if len(gravity) > 1:
        raise ValueError(
            f"build_arena: the vehicles share one world, so one gravity; got g = {sorted(gravity)} (m/s^2): give them "
            "one, e.g. Airframe.preset(name, g=...) or QuadParams(g=...)"
        )
    if scene is None:
        spec = _default_scene()
    elif isinstance(scene, mujoco.MjSpec):
        spec = scene
    else:
        try:
            spec = mujoco.MjSpec.from_file(os.fspath(scene))
        except (OSError, ValueError) as err:
            raise ValueError(f"build_arena: cannot read the scene {os.fspath(scene)!r}: {err}") from None
    order = [i for group in _layout_groups(vehicles) for i in group]  # one layout's vehicles one after another
    first = vehicle_spec(vehicles[order[0]], timestep=physics_dt)
    # the vehicles' physics options, so that attaching them raises no conflict
    spec.option.timestep = first.option.timestep
    spec.option.integrator = first.option.integrator
    spec.option.gravity = first.option.gravity
    prefixes = tuple(f"{prefix}{i}/" for i in range(n))
    for i in order:
        child = first if i == order[0] else vehicle_spec(vehicles[i], timestep=physics_dt)  # attach empties a spec
        body = child.body("quad")
        frame = spec.worldbody.add_frame(pos=home[i] - np.asarray(body.pos))
        frame.attach_body(body, prefixes[i], "")
    try:
        model = spec.compile()
    except ValueError as err:
        raise ValueError(f"build_arena: the scene with its {n} vehicles does not compile: {err}") from None
    return Arena(spec, model, mujoco.MjData(model), prefixes, vehicles, home)
