"""The quadcopter as a composable model, and arenas of several vehicles built with MuJoCo's ``MjSpec.attach``.

:func:`vehicle_spec` returns the vehicle as an attachable :class:`mujoco.MjSpec` (the MJCF template filled from
:class:`~quadsim.physics.params.QuadParams` by :func:`~quadsim.physics.model.build_spec`): attach its body ``quad``
to a frame of any scene of your own with ``frame.attach_body(spec.body("quad"), prefix, "")``, and its actuators,
sensors, cameras and materials come along under the prefix. :func:`build_arena` does that for N vehicles in a scene
(the default floor, or your MJCF file or MjSpec), and :meth:`Arena.plant` gives the
:class:`~quadsim.physics.scene_plant.ScenePlant` that :class:`quadsim.simulation.ClosedLoop` flies (keyword
``plant``), one loop stage per vehicle.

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

from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT, build_spec
from quadsim.physics.params import QuadParams, stack_params
from quadsim.physics.scene_plant import ScenePlant

__all__ = ["Arena", "build_arena", "vehicle_spec"]

#: Distance (m) between neighbouring vehicles of the default placement, a row along world x.
DEFAULT_SPACING = 1.0


def vehicle_spec(params: QuadParams | None = None, **model_kwargs) -> mujoco.MjSpec:
    """The vehicle as an attachable :class:`mujoco.MjSpec`: body ``quad`` (free joint ``root``) with its actuators
    and sensors, filled from ``params`` (keywords of :func:`~quadsim.physics.model.build_spec`). Its own keyframe is
    removed: a scene defines its own initial state. Give your scene the vehicle's ``option.timestep`` and
    ``option.integrator`` (RK4) before attaching, or MuJoCo warns of the conflict and keeps the scene's."""
    spec = build_spec(params, **model_kwargs)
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


@dataclass(frozen=True)
class Arena:
    """A compiled scene with N vehicles: ``spec`` (editable), ``model``, ``data``, the vehicles' name ``prefixes``,
    their ``params`` and their start ``positions`` (m, world frame, (N, 3))."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    prefixes: tuple[str, ...]
    params: tuple[QuadParams, ...]
    positions: np.ndarray

    def plant(self) -> ScenePlant:
        """The :class:`~quadsim.physics.scene_plant.ScenePlant` of the vehicles, over :attr:`data`."""
        return ScenePlant(self.model, self.data, list(self.params), prefixes=self.prefixes)


def build_arena(
    n: int | None = None,
    *,
    positions: Sequence[Sequence[float]] | None = None,
    scene: str | os.PathLike | mujoco.MjSpec | None = None,
    params: QuadParams | Sequence[QuadParams] | None = None,
    physics_dt: float = DEFAULT_PHYSICS_DT,
    prefix: str = "quad",
) -> Arena:
    """N vehicles attached to ``scene`` and compiled (module docstring).

    Parameters
    ----------
    n
        Number of vehicles (default: ``len(positions)``).
    positions
        Start position of each vehicle (m, world frame); default: a row along x, :data:`DEFAULT_SPACING` apart, at
        the hover height.
    scene
        An MJCF file, an :class:`mujoco.MjSpec` (edited in place), or None (a floor). Its physics options are set
        to the vehicles': RK4 at ``physics_dt`` and the vehicles' gravity.
    params
        One :class:`~quadsim.physics.params.QuadParams` for every vehicle, or one each (default: ``paper``).
    prefix
        Vehicle i's elements are named ``f"{prefix}{i}/..."`` (``quad0/root``, ``quad0/rotor1``, ...).
    """
    if positions is not None:
        home = np.asarray(positions, dtype=float)
        if home.ndim != 2 or home.shape[1] != 3 or not np.all(np.isfinite(home)):
            raise ValueError(f"build_arena: positions must be (N, 3) finite numbers (m), got {positions!r}")
        if n is not None and n != len(home):
            raise ValueError(f"build_arena: n ({n}) and len(positions) ({len(home)}) differ")
        n = len(home)
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"build_arena: n must be an integer >= 1 (vehicles), got {n!r}")
    if positions is None:
        home = np.column_stack([DEFAULT_SPACING * np.arange(n), np.zeros(n), np.full(n, HOVER_HEIGHT)])
    stacked = stack_params(params or QuadParams.preset("paper"), n)
    gravity = {p.g for p in stacked.items}
    if len(gravity) > 1:
        raise ValueError(f"build_arena: the vehicles share one world, so one gravity; got g = {sorted(gravity)}")
    if scene is None:
        spec = _default_scene()
    elif isinstance(scene, mujoco.MjSpec):
        spec = scene
    else:
        try:
            spec = mujoco.MjSpec.from_file(os.fspath(scene))
        except (OSError, ValueError) as err:
            raise ValueError(f"build_arena: cannot read the scene {os.fspath(scene)!r}: {err}") from None
    first = vehicle_spec(stacked.items[0], timestep=physics_dt)
    # the vehicles' physics options, so that attaching them raises no conflict
    spec.option.timestep = first.option.timestep
    spec.option.integrator = first.option.integrator
    spec.option.gravity = first.option.gravity
    prefixes = tuple(f"{prefix}{i}/" for i in range(n))
    for i, (p, name) in enumerate(zip(stacked.items, prefixes, strict=True)):
        child = first if i == 0 else vehicle_spec(p, timestep=physics_dt)  # attaching takes the body out of its spec
        body = child.body("quad")
        frame = spec.worldbody.add_frame(pos=home[i] - np.asarray(body.pos))
        frame.attach_body(body, name, "")
    try:
        model = spec.compile()
    except ValueError as err:
        raise ValueError(f"build_arena: the scene with its {n} vehicles does not compile: {err}") from None
    return Arena(spec, model, mujoco.MjData(model), prefixes, stacked.items, home)
