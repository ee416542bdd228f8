"""The physics layer: the vehicle's parameters, its MuJoCo model and plants, and the paper's equations.

:mod:`~quadsim.physics.params` (the single source of truth of every physical value), :mod:`~quadsim.physics.model`
(the MJCF template filled from them), :mod:`~quadsim.physics.plant` (one vehicle in one MjData, for validation
and single-model work), :mod:`~quadsim.physics.batch_plant` (N vehicles in one ``mujoco.batch.Batch``, what the
closed loop steps by default), :mod:`~quadsim.physics.scene_plant` (N vehicles in one shared MjData: arenas, a
``dm_control`` Physics), both on :mod:`~quadsim.physics.vehicle_arrays`, :mod:`~quadsim.physics.arena` (the vehicle
as an attachable MjSpec, scenes of N vehicles), :mod:`~quadsim.physics.mixer` (eqs 8 and 26),
:mod:`~quadsim.physics.rotations`,
:mod:`~quadsim.physics.reference` (the paper's equations, integrated independently),
:mod:`~quadsim.physics.linear_model` (the linearisation the observer is designed on) and
:mod:`~quadsim.physics.validation` (MuJoCo against the reference; the physics-step sweep).
"""

from quadsim.physics.arena import Arena, build_arena, vehicle_spec
from quadsim.physics.batch_plant import BatchPlant
from quadsim.physics.mixer import Mixer, MixResult, Saturation
from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT, build_model, build_spec
from quadsim.physics.params import PRESETS, ParamsStack, QuadParams, RigidBodyParams, stack_params
from quadsim.physics.plant import QuadPlant
from quadsim.physics.scene_plant import ScenePlant

__all__ = [
    "DEFAULT_PHYSICS_DT",
    "HOVER_HEIGHT",
    "PRESETS",
    "Arena",
    "BatchPlant",
    "MixResult",
    "Mixer",
    "ParamsStack",
    "QuadParams",
    "QuadPlant",
    "RigidBodyParams",
    "Saturation",
    "ScenePlant",
    "build_arena",
    "build_model",
    "build_spec",
    "stack_params",
    "vehicle_spec",
]
