"""Training benchmark: env steps and wall time to the yaw spec for DDPG, TD3 and SAC, and what limits the speed.

For each algorithm, :func:`quadsim.experiments.training.train` with a config (default ``paper``: the paper's rates,
gamma,
batch, reward and 100-s episodes) but stopping at the first in-training evaluation that meets the yaw spec (every
fixed set-point settles to |e| < 0.01 rad within 5 s and stays), or at ``budget`` env steps; evaluation time is
not counted. Measured beside it, in the same process and on one torch thread:

``env_steps_per_s``       ``QuadFault-v0`` alone (random actions): the simulation's share;
``gradient_steps_per_s``  the algorithm's ``train()`` alone on a filled buffer (batch 64): the learner's share;
``train_steps_per_s``     env steps per second of training (one gradient step per env step), the two together.

Prints one JSON line. ``budget`` keeps a smoke test to seconds; no wall-clock threshold is asserted anywhere.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Sequence

import numpy as np

__all__ = ["main", "run"]


def _env_rate(steps: int) -> float:
    from quadsim.envs.quad_fault import QuadFaultEnv

    env = QuadFaultEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, size=1).astype(np.float32))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def _gradient_rate(model, steps: int) -> float:
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))  # a loaded model has none; train() logs
    start = time.perf_counter()
    model.train(gradient_steps=steps, batch_size=model.batch_size)
    return steps / (time.perf_counter() - start)


def run(
    *,
    algos: Sequence[str] = ("ddpg", "td3", "sac"),
    budget: int = 51_000,
    config: str = "paper",
    seed: int = 0,
    eval_every: int = 2000,
    probe_steps: int = 500,
) -> dict:
    """Train each algorithm to the spec or ``budget`` env steps; return the benchmark record."""
    import torch

    from quadsim.agents.ddpg import load_policy
    from quadsim.experiments.training import CONFIGS, train

    torch.set_num_threads(1)
    record: dict = {
        "benchmark": "training",
        "config": config,
        "budget_env_steps": budget,
        "seed": seed,
        "env_steps_per_s": _env_rate(probe_steps),
    }
    for algo in algos:
        with tempfile.TemporaryDirectory() as tmp:
            overrides = {
                "stop_on_spec": True,
                "max_episodes": None,
                "eval_every": min(eval_every, budget),
                "checkpoint_every": budget + 1,
                "learning_starts": min(CONFIGS[config].learning_starts, max(budget // 4, 1)),
            }
            summary = train(out=tmp, algo=algo, config=config, seed=seed, total_steps=budget, progress=False,
                            tensorboard=False, overrides=overrides)  # fmt: skip
            model = load_policy(f"{tmp}/final_model.zip", algo=algo)
            model.load_replay_buffer(f"{tmp}/replay_buffer.pkl")
            spec = summary["spec"]
            record[algo] = {
                "spec_met": spec is not None,
                "env_steps_to_spec": spec["steps"] if spec else None,
                "episodes_to_spec": spec["episodes"] if spec else None,
                "wall_time_to_spec_s": spec["wall_time_s"] if spec else None,
                "env_steps": summary["env_steps"],
                "wall_time_s": summary["wall_time_s"],
                "train_steps_per_s": summary["env_steps"] / max(summary["wall_time_s"], 1e-9),
                "gradient_steps_per_s": _gradient_rate(model, probe_steps),
                "final_evaluation": summary["final_evaluation"],
            }
    return record


def main(argv: Sequence[str] | None = None) -> int:
    """``quadsim bench training``: one JSON line."""
    parser = argparse.ArgumentParser(prog="quadsim bench training", description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=["ddpg", "td3", "sac"], choices=("ddpg", "td3", "sac"))
    parser.add_argument("--budget", type=int, default=51_000, help="env steps per algorithm at most (default 51000)")
    parser.add_argument("--config", default="paper", help="training config (default paper)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=2000, help="env steps between spec checks")
    args = parser.parse_args(argv)
    print(json.dumps(run(algos=args.algos, budget=args.budget, config=args.config, seed=args.seed,
                         eval_every=args.eval_every)))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
