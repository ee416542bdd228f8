"""The bare-physics side of the batched benchmarks, and their interleaved timing.

:func:`bare_batch` is N vehicles of the full model in one persistent :class:`mujoco.batch.Batch`, stepped at a
10-ms control period with a ``ctrl`` write (hover thrust +-1 %) and ``step(nstep)``, from a moving state: what
the batched loop costs at least. :func:`interleaved_medians` times several loops round by round, so that machine
noise hits them alike, and returns the median of each.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco.batch
import numpy as np

from quadsim.physics.model import build_model
from quadsim.physics.params import QuadParams

__all__ = ["bare_batch", "interleaved_medians"]


def bare_batch(
    params: QuadParams, n: int, *, physics_dt: float, periods: int, control_dt: float = 0.01, nthread: int = 0
) -> Callable[[], None]:
    """A function that flies ``periods`` control periods of bare physics for ``n`` vehicles."""
    batch = mujoco.batch.Batch(build_model(params, timestep=physics_dt), n, nthread=nthread, persistent=True)
    ctrl, qvel = batch.bind("ctrl"), batch.bind("qvel")
    substeps = round(control_dt / physics_dt)
    hover = params.hover_thrust / 4

    def physics() -> None:
        batch.reset(keyframe=0)
        qvel[:, :6] = (0.5, -0.3, 0.2, 0.4, -0.6, 0.3)
        for k in range(periods):
            ctrl[:, :4] = hover * (1.0 + 0.01 * (k % 3 - 1))
            batch.step(nstep=substeps)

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
