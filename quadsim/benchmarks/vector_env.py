"""Vector env benchmark: env steps per second of the native vector ``QuadFault-v0`` at N = 1, 16, 64, 256.

For each N, measured in the same run, interleaved over rounds (median reported): ``env``, ``steps`` agent steps of
``gymnasium.make_vec("quadsim:QuadFault-v0", num_envs=N, vectorization_mode="vector_entry_point")`` with random
actions (observer and FTC on, as the env's defaults); ``physics``, the same N vehicles and simulated time of bare
``mujoco.batch`` physics. Reports env steps per second (N x steps / wall), the aggregate real-time factor and the
ratio env / physics (goal <= 1.1 at N = 256). ``--airframe NAME`` flies that airframe in both. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import quadsim.envs  # noqa: F401  registers QuadFault-v0
from quadsim.benchmarks.bare import bare_batch, interleaved_medians

__all__ = ["main", "run"]


def run(
    *, sizes: tuple[int, ...] = (1, 16, 64, 256), steps: int = 200, rounds: int = 3, airframe: str | None = None
) -> dict:
    """Measure and return the benchmark record (``airframe``: a preset or TOML file; None, the paper's plus quad)."""
    vehicle = {} if airframe is None else {"airframe": airframe}
    rows = []
    for n in sizes:
        env = gym.make_vec("quadsim:QuadFault-v0", num_envs=n, vectorization_mode="vector_entry_point", **vehicle)
        task = env.unwrapped.task
        rng = np.random.default_rng(0)
        actions = rng.uniform(-1, 1, (steps, n, 1)).astype(np.float32)
        plant = task.loop.plant
        physics = bare_batch(plant.vehicles[0], n, physics_dt=plant.physics_dt, periods=steps * task.control_periods)

        def env_loop(env=env, actions=actions):
            env.reset(seed=0)
            for a in actions:
                env.step(a)

        med = interleaved_medians({"physics": physics, "env": env_loop}, rounds)
        simulated = steps * task.agent_dt
        rows.append({
            "n": n,
            "env_steps_per_s": round(n * steps / med["env"], 1),
            "aggregate_real_time_factor": round(n * simulated / med["env"], 1),
            "ratio": round(med["env"] / med["physics"], 3),
        })  # fmt: skip
        env.close()
    name = airframe if airframe is not None else "paper"
    return {"benchmark": "vector_env", "airframe": name, "steps": steps, "rounds": rounds, "sizes": rows,
            "goal_ratio_at_256": 1.1}  # fmt: skip


def _rss_kb() -> int:
    """Resident set size of this process (kB), from /proc (Linux)."""
    with open("/proc/self/status") as status:
        return int(next(line for line in status if line.startswith("VmRSS")).split()[1])


def soak(*, env_steps: int = 1_000_000, n: int = 256, episode_steps: int = 150, samples: int = 10) -> dict:
    """``env_steps`` env steps of N envs (episodes of ``episode_steps``, faults drawn per episode, sensor noise,
    SAME_STEP autoreset): resident memory at ``samples`` points; the record says how much it grew after the first
    sample."""
    from quadsim.faults.sampling import FaultDistribution

    env = gym.make_vec(
        "quadsim:QuadFault-v0", num_envs=n, vectorization_mode="vector_entry_point", episode_steps=episode_steps,
        faults=FaultDistribution(probability=1.0, onset=(1.0, 10.0)), sensor_noise_std=(0.03, 0.003, 0.003, 0.008),
        autoreset_mode="SameStep",  # every step flies (the records' episode_ends count 150-step episodes)
    )  # fmt: skip
    env.reset(seed=0)
    steps = env_steps // n
    every = max(1, steps // samples)
    rng = np.random.default_rng(0)
    rss, ends = [], 0
    start = time.perf_counter()
    for k in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, (n, 1)).astype(np.float32))
        ends += int((terminated | truncated).sum())
        if k % every == every - 1:
            rss.append(_rss_kb())
    wall = time.perf_counter() - start
    env.close()
    return {
        "benchmark": "vector_env_soak", "n": n, "env_steps": steps * n, "episode_ends": ends,
        "wall_s": round(wall, 1), "env_steps_per_s": round(steps * n / wall, 1), "rss_kb": rss,
        "rss_growth_after_first_sample_kb": rss[-1] - rss[0],
    }  # fmt: skip


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench vector_env", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256], help="numbers of envs")
    parser.add_argument("--steps", type=int, default=200, help="agent steps per round (default 200)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds, median reported (default 3)")
    parser.add_argument(
        "--soak", type=int, default=None, metavar="ENV_STEPS",
        help="instead: ENV_STEPS env steps of 256 envs, resident memory sampled ten times",
    )  # fmt: skip
    parser.add_argument(
        "--airframe", default=None, help="an airframe preset (quadsim airframes) or .toml file (default: paper quad)"
    )
    args = parser.parse_args(argv)
    if args.soak is not None:
        record = soak(env_steps=args.soak)
        print(json.dumps(record))
        return record
    record = run(sizes=tuple(args.sizes), steps=args.steps, rounds=args.rounds, airframe=args.airframe)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
