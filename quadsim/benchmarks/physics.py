"""Physics benchmark: the full model (drag actuators + gyroscopic flywheel) against bare ``mj_step``.

Both models come from the same MJCF template and parameters; the bare one has neither the drag actuators nor the
flywheel (``build_model(drag=False, gyroscopic=False)``). Three measurements, interleaved over several rounds so
that machine noise hits both sides alike; the median of the rounds is reported:

``engine``
    one ``mj_step(nstep=N)`` call on each model under constant tilted-hover commands: the cost of the extras
    inside MuJoCo alone.
``plant`` (the headline ``ratio``, goal <= 1.3)
    :class:`~quadsim.physics.plant.QuadPlant` driven at a 10 ms control period (``apply_thrusts`` + ``step(nstep)``,
    nstep = 10 ms / physics step) against the bare model driven through the same random commands with a plain
    ``ctrl`` write and ``mj_step(nstep)``: the extras and all of quadsim's Python per control period together.

Both sides start from the same moving state (MuJoCo is measurably cheaper on a body exactly at rest, which
would flatter whichever side sits still). Contacts are disabled on both sides: the benchmark measures flight.
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np

from quadsim.physics.model import DEFAULT_PHYSICS_DT, build_model
from quadsim.physics.params import QuadParams
from quadsim.physics.plant import QuadPlant

__all__ = ["main", "run"]


def _time(fn, *args) -> float:
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def run(
    *, steps: int = 20_000, rounds: int = 7, physics_dt: float = DEFAULT_PHYSICS_DT, integrator: str = "RK4"
) -> dict:
    """Measure and return the benchmark record (steps/s and ratios); one control period is 10 ms."""
    params = QuadParams.preset("paper")
    control_steps = max(1, round(0.01 / physics_dt))
    bare_model = build_model(params, drag=False, gyroscopic=False, integrator=integrator, timestep=physics_dt)
    bare_data = mujoco.MjData(bare_model)
    full_model = build_model(params, integrator=integrator, timestep=physics_dt)
    full_data = mujoco.MjData(full_model)
    plant = QuadPlant(params, integrator=integrator, physics_dt=physics_dt)
    # The benchmark measures flight: contacts off on both sides (the random commands may reach the floor).
    for model in (bare_model, full_model, plant.model):
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    rng = np.random.default_rng(0)
    periods = steps // control_steps
    commands = params.hover_thrust / 4 * (1 + 0.02 * rng.uniform(-1, 1, (periods, 4)))

    def start(model, data):
        mujoco.mj_resetDataKeyframe(model, data, 0)
        data.qvel[:6] = (0.5, -0.3, 0.2, 0.4, -0.6, 0.3)

    def engine(model, data):
        start(model, data)
        data.ctrl[:4] = commands[0]
        mujoco.mj_step(model, data, nstep=periods * control_steps)

    def bare_loop():
        start(bare_model, bare_data)
        for f in commands:
            bare_data.ctrl[:4] = f
            mujoco.mj_step(bare_model, bare_data, nstep=control_steps)

    def plant_loop():
        start(plant.model, plant.data)
        for f in commands:
            plant.apply_thrusts(f)
            plant.step(control_steps)

    samples: dict[str, list[float]] = {k: [] for k in ("engine_bare", "engine_full", "plant_bare", "plant_full")}
    for _ in range(rounds):
        samples["engine_bare"].append(_time(engine, bare_model, bare_data))
        samples["engine_full"].append(_time(engine, full_model, full_data))
        samples["plant_bare"].append(_time(bare_loop))
        samples["plant_full"].append(_time(plant_loop))
    med = {k: float(np.median(v)) for k, v in samples.items()}
    n = periods * control_steps
    return {
        "benchmark": "physics",
        "integrator": integrator,
        "physics_dt": full_model.opt.timestep,
        "steps": n,
        "rounds": rounds,
        "engine_bare_steps_per_s": round(n / med["engine_bare"]),
        "engine_full_steps_per_s": round(n / med["engine_full"]),
        "engine_ratio": round(med["engine_full"] / med["engine_bare"], 3),
        "plant_bare_steps_per_s": round(n / med["plant_bare"]),
        "plant_full_steps_per_s": round(n / med["plant_full"]),
        "ratio": round(med["plant_full"] / med["plant_bare"], 3),
        "goal_ratio": 1.3,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench physics", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="physics steps per measurement (default 20000)")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds, median reported (default 7)")
    parser.add_argument("--integrator", default="RK4", help="MuJoCo integrator (default RK4)")
    parser.add_argument("--physics-dt", type=float, default=DEFAULT_PHYSICS_DT, help="physics step (s)")
    args = parser.parse_args(argv)
    record = run(steps=args.steps, rounds=args.rounds, integrator=args.integrator, physics_dt=args.physics_dt)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
