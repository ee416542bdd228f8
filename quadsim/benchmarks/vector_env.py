"""Vector env benchmark: env steps per second of the native vector ``QuadFault-v0`` at N = 1, 16, 64, 256.

For each N, measured in the same run, interleaved over rounds (median reported): ``env``, ``steps`` agent steps of
``gymnasium.make_vec("quadsim:QuadFault-v0", num_envs=N, vectorization_mode="vector_entry_point")`` with random
actions (observer and FTC on, as the env's defaults); ``physics``, the same N vehicles and simulated time of bare
``mujoco.batch`` physics. Reports env steps per second (N x steps / wall), the aggregate real-time factor and the
ratio env / physics. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import mujoco.batch
import numpy as np

import quadsim.envs  # noqa: F401  registers QuadFault-v0
from quadsim.model import build_model

__all__ = ["main", "run"]


def run(*, sizes: tuple[int, ...] = (1, 16, 64, 256), steps: int = 200, rounds: int = 3) -> dict:
    """Measure and return the benchmark record."""
    rows = []
    for n in sizes:
        env = gym.make_vec("quadsim:QuadFault-v0", num_envs=n, vectorization_mode="vector_entry_point")
        task = env.unwrapped.task
        rng = np.random.default_rng(0)
        actions = rng.uniform(-1, 1, (steps, n, 1)).astype(np.float32)
        model = build_model(task.params, timestep=task.loop.plant.physics_dt)
        batch = mujoco.batch.Batch(model, n, persistent=True)
        ctrl = batch.bind("ctrl")
        periods = steps * task.control_periods
        substeps = round(task.loop.control_dt / task.loop.plant.physics_dt)
        hover = task.params.hover_thrust / 4

        def physics(batch=batch, ctrl=ctrl, periods=periods, substeps=substeps, hover=hover):
            batch.reset(keyframe=0)
            for k in range(periods):
                ctrl[:, :4] = hover * (1.0 + 0.01 * (k % 3 - 1))
                batch.step(nstep=substeps)

        def env_loop(env=env, actions=actions):
            env.reset(seed=0)
            for a in actions:
                env.step(a)

        samples: dict[str, list[float]] = {"env": [], "physics": []}
        for _ in range(rounds):
            for name, fn in (("physics", physics), ("env", env_loop)):
                start = time.perf_counter()
                fn()
                samples[name].append(time.perf_counter() - start)
        med = {k: float(np.median(v)) for k, v in samples.items()}
        simulated = steps * task.agent_dt
        rows.append({
            "n": n,
            "env_steps_per_s": round(n * steps / med["env"], 1),
            "aggregate_real_time_factor": round(n * simulated / med["env"], 1),
            "ratio": round(med["env"] / med["physics"], 3),
        })  # fmt: skip
        env.close()
    return {"benchmark": "vector_env", "steps": steps, "rounds": rounds, "sizes": rows}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench vector_env", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256], help="numbers of envs")
    parser.add_argument("--steps", type=int, default=200, help="agent steps per round (default 200)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds, median reported (default 3)")
    args = parser.parse_args(argv)
    record = run(sizes=tuple(args.sizes), steps=args.steps, rounds=args.rounds)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
