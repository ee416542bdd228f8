"""The bare-physics side of the benchmarks, and their interleaved timing.

:func:`bare_batch` is N vehicles of the full model in one persistent :class:`mujoco.batch.Batch`, stepped at a
10-ms control period with a ``ctrl`` write (hover thrust +-1 % on every rotor) and ``step(nstep)``, from a moving
state: what the batched loop costs at least. :func:`bare_single` is the same for one vehicle through
``mujoco.mj_step``: what one vehicle's loop costs at least. The model is the one the plant flies
(:func:`quadsim.physics.batch_plant.build_plant_model`: the plus quad of a QuadParams, or an airframe's R rotors
with its motor lag). :func:`interleaved_medians` times several loops round by round, so that machine noise hits
them alike, and returns the median of each.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco
import mujoco.batch
import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.physics.batch_plant import build_plant_model
from quadsim.physics.params import QuadParams

__all__ = ["bare_batch", "bare_single", "hover_ctrl", "interleaved_medians"]

#: The moving state the bare loops start from: world linear velocity (m/s), body rates (rad/s).
START_QVEL = (0.5, -0.3, 0.2, 0.4, -0.6, 0.3)


def hover_ctrl(vehicle: QuadParams | Airframe) -> np.ndarray:
    """(R,) rotor thrusts (N) that hold the vehicle's hover: m g / 4 per rotor of the plus quad, the airframe's
    :meth:`~quadsim.physics.airframe.Airframe.hover_thrusts` otherwise."""
    if isinstance(vehicle, Airframe):
        return vehicle.hover_thrusts()
    return np.full(4, vehicle.hover_thrust / 4)


def bare_batch(
    vehicle: QuadParams | Airframe, n: int, *, physics_dt: float, periods: int, control_dt: float = 0.01,
    nthread: int = 0,
) -> Callable[[], None]:  # fmt: skip
    """A function that flies ``periods`` control periods of bare physics for ``n`` vehicles in one Batch."""
    batch = mujoco.batch.Batch(build_plant_model(vehicle, physics_dt=physics_dt), n, nthread=nthread, persistent=True)
    ctrl, qvel = batch.bind("ctrl"), batch.bind("qvel")
    substeps = round(control_dt / physics_dt)
    hover = hover_ctrl(vehicle)
    rotors = slice(0, hover.size)

    def physics() -> None:
        batch.reset(keyframe=0)
        qvel[:, :6] = START_QVEL
        for k in range(periods):
            ctrl[:, rotors] = hover * (1.0 + 0.01 * (k % 3 - 1))
            batch.step(nstep=substeps)

    return physics


def bare_single(
    vehicle: QuadParams | Airframe, *, physics_dt: float, periods: int, control_dt: float = 0.01
) -> Callable[[], None]:
    """A function that flies ``periods`` control periods of bare physics for one vehicle (``mj_step(nstep)``)."""
    model = build_plant_model(vehicle, physics_dt=physics_dt)
    data = mujoco.MjData(model)
    substeps = round(control_dt / physics_dt)
    hover = hover_ctrl(vehicle)
    rotors = slice(0, hover.size)

    def physics() -> None:
        mujoco.mj_resetDataKeyframe(model, data, 0)
        data.qvel[:6] = START_QVEL
        for k in range(periods):
            data.ctrl[rotors] = hover * (1.0 + 0.01 * (k % 3 - 1))
            mujoco.mj_step(model, data, nstep=substeps)

    return physics


def interleaved_medians(loops: dict[str, Callable[[], None]], rounds: int) -> dict[str, float]:
    """Median wall time (s) of each loop over ``rounds`` rounds, the loops run one after the other each round."""
    samples: dict[str, list[float]] = {name: [] for name in loops}
    for _ in range(rounds):
        for name, fn in loops.items():
            start = time.perf_counter()
            fn()
            samples[name].append(time.perf_counter() - start)
    return {name: float(np.median(v)) for name, v in samples.items()}
