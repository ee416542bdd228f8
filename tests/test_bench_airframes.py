"""``quadsim bench`` per airframe: the engine benchmarks fly the airframe named, beside its own bare physics."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from quadsim.benchmarks import bare
from quadsim.benchmarks import closed_loop as closed_loop_bench
from quadsim.physics.airframe import Airframe
from quadsim.physics.batch_plant import build_plant_model
from quadsim.physics.params import QuadParams


@pytest.mark.parametrize("name", ["paper-quad", "crazyflie2x", "firefly"])
def test_bare_physics_holds_the_vehicles_hover(name):
    """The bare side is a fair floor: its rotor command is the vehicle's own hover (every rotor, none left at 0)."""
    vehicle = QuadParams.preset("paper") if name == "paper-quad" else Airframe.load(name)
    model = build_plant_model(vehicle, physics_dt=0.001 if name != "paper-quad" else 0.01)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    hover = bare.hover_ctrl(vehicle)
    assert hover.shape == (4 if name == "paper-quad" else vehicle.n_rotors,)
    data.ctrl[: hover.size] = hover
    if model.na:  # lagged motors start at their hover thrust
        data.act[:] = hover
    z0 = data.qpos[2]
    mujoco.mj_step(model, data, nstep=round(1.0 / model.opt.timestep))
    assert abs(data.qpos[2] - z0) < 1e-3
    assert np.abs(data.qvel[:6]).max() < 1e-3


def test_closed_loop_bench_flies_the_airframe_named():
    record = closed_loop_bench.run(duration=0.5, rounds=1, env_steps=5, airframe="firefly")
    assert record["airframe"] == "firefly" and record["rotors"] == 6
    for key in ("ratio", "env_ratio", "physics_us_per_period", "flight_us_per_period"):
        assert math.isfinite(record[key]) and record[key] > 0, key
