"""Closed-loop step responses of the PID channels on the MuJoCo plant (what the PID gains are judged by).

``quadsim steps`` prints the table docs/explanation/control.md quotes: for each of z, phi, theta, psi a set-point step
from hover, the others held, RK4 physics at the default step (10 ms), 10 ms control period, no faults or noise; and for
x and y a step of the held position (:class:`~quadsim.agents.position_hold.PositionHold`, with the position fix) through
the closed loop (:func:`~quadsim.simulation.simulate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.agents.pid import AXES, AttitudeAltitudePID
from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT
from quadsim.physics.params import QuadParams
from quadsim.physics.plant import QuadPlant

__all__ = ["DEFAULT_STEPS", "POSITION_STEPS", "StepMetrics", "position_step_response", "step_response"]

#: Step sizes of that table (m for z, rad for the angles).
DEFAULT_STEPS = {"z": 0.5, "phi": 0.2, "theta": 0.2, "psi": 0.5}
#: Steps of the held position (m).
POSITION_STEPS = {"x": 1.0, "y": 1.0}


@dataclass(frozen=True)
class StepMetrics:
    """Overshoot (% of the step), 2 % settling time (s), steady-state error (units of the axis) and saturation."""

    axis: str
    step: float
    overshoot_pct: float
    settling_time_s: float
    steady_state_error: float
    saturated_periods: int
    t: np.ndarray
    response: np.ndarray


def step_response(
    axis: str,
    step: float | None = None,
    *,
    params: QuadParams | None = None,
    duration: float = 4.0,
    control_dt: float = 0.01,
    physics_dt: float = DEFAULT_PHYSICS_DT,
) -> StepMetrics:
    """Fly a set-point step on one channel from the hover keyframe and measure it."""
    if axis not in AXES:
        raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
    params = params or QuadParams.preset("paper")
    step = DEFAULT_STEPS[axis] if step is None else step
    plant = QuadPlant(params, physics_dt=physics_dt)
    controller = AttitudeAltitudePID(params, control_dt)
    i = AXES.index(axis)
    reference = np.array([HOVER_HEIGHT, 0.0, 0.0, 0.0])
    reference[i] += step
    substeps = round(control_dt / physics_dt)
    periods = round(duration / control_dt)
    response = np.empty(periods + 1)
    saturated = 0
    for k in range(periods):
        y = np.concatenate([[plant.position[2]], plant.euler])
        response[k] = y[i] - (HOVER_HEIGHT if i == 0 else 0.0)
        mix = plant.mixer.mix(controller.update(reference, y))
        saturated += int(mix.saturation.any)
        plant.apply_thrusts(mix.thrusts)
        plant.step(substeps)
    response[periods] = (plant.position[2] - HOVER_HEIGHT) if i == 0 else plant.euler[i - 1]
    return _metrics(axis, step, np.arange(periods + 1) * control_dt, response, saturated)


def position_step_response(
    axis: str, step: float | None = None, *, params: QuadParams | None = None, duration: float = 12.0
) -> StepMetrics:
    """A step of the held position along world ``axis`` (x or y, m) from hover at heading 0, through the loop."""
    from quadsim.simulation import SimulationConfig, simulate

    if axis not in POSITION_STEPS:
        raise ValueError(f"axis must be one of {tuple(POSITION_STEPS)}, got {axis!r}")
    step = POSITION_STEPS[axis] if step is None else step
    i = 0 if axis == "x" else 1
    hold = (step, 0.0) if i == 0 else (0.0, step)
    config = SimulationConfig(
        params=params or QuadParams.preset("paper"), duration=duration, sensors=("z", "phi", "theta", "psi", "x", "y"),
        hold_position=hold, observer=False, ftc=False,
    )  # fmt: skip
    ro = simulate(config, record=("t", "position", "saturation"))
    saturated = int(np.count_nonzero(np.any(ro.saturation != 0, axis=1)))
    return _metrics(axis, step, ro.t, ro.position[:, i], saturated)


def _metrics(axis: str, step: float, t: np.ndarray, response: np.ndarray, saturated: int) -> StepMetrics:
    outside = np.flatnonzero(np.abs(response - step) > 0.02 * abs(step))
    settling = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < t.size else float(t[0])
    if outside.size and outside[-1] == t.size - 1:
        settling = float("inf")
    return StepMetrics(
        axis=axis,
        step=step,
        overshoot_pct=float(max(0.0, (np.max(np.sign(step) * response) - abs(step)) / abs(step) * 100)),
        settling_time_s=settling,
        steady_state_error=float(step - response[-1]),
        saturated_periods=saturated,
        t=t,
        response=response,
    )
