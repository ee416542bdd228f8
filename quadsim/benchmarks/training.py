"""Training benchmark: each shipped recipe from scratch, its success against wall time, and what limits the speed.

``quadsim bench training`` (``--recipes``, default all of :data:`RECIPES`) prints one JSON line per recipe, each
from scratch with a fixed seed (``--seed``, default 0):

``ppo-hover``
    ``quadsim train --env QuadFaultHover-v0 --algo ppo`` (:func:`quadsim.experiments.baselines.baseline_config`).
    Success: the fraction of ``eval_episodes`` held-out episodes (seeds 10 000 + i, never trained on) that end
    within 0.1 m of their target, flown by the deterministic policy every ``eval_every`` env steps and at the end.
``ddpg-yaw``
    ``quadsim train --axis psi --algo ddpg --config fast`` (:data:`quadsim.experiments.training.CONFIGS`), stopping
    at the first evaluation meeting the paper's yaw spec. Success: the fraction of the nine fixed yaw set-points
    that settle to |e| < 0.01 rad within 5 s and stay (the spec is met at 1.0).

DDPG does not reach the yaw spec within 20 s here, and SB3's per-update cost is the limit: ``ddpg-yaw`` (seed 0)
met the spec at 22 000 env steps after 21 500 gradient steps of batch 64 (one per env step), at 290-340 updates/s
on one torch thread (64-74 s in ``train()`` alone, 100-115 s of training; stepping the one env took 28-31 s). On
8 envs with a quarter of the updates (2 of batch 128 per vector step) the updates took 20 s for 24 000 env steps
and the policy settled 8 of the 9 set-points, not the spec.

Each line: ``recipe``, ``env_id``, ``algo``, ``seed``, ``config`` (every setting), ``env_steps``, ``wall_time_s``
(training only: **evaluation time excluded**, reported beside it as ``eval_wall_time_s``), ``final_success``,
``cpu_time_s`` (``ppo-hover``: the process's CPU time over the same span, all threads: less sensitive to a shared
machine's load than the wall time), ``curve`` (``[env steps, training wall time (s), success]`` at each
evaluation), ``time_split`` (``env_step_s``:
stepping the batch of envs; ``update_s``: SB3's ``train()``, the gradient updates; the rest of ``wall_time_s`` is
the policy's forward passes and SB3's bookkeeping while collecting), ``updates`` (gradient steps taken) and
``updates_per_s`` (``updates / update_s``), ``torch_threads`` (1) and ``load_average`` (1-min, at the start and the
end: the machine is shared, wall times are only comparable at a low load).

``--algos`` (or ``--config``) instead prints the algorithm comparison on ``QuadFault-v0`` of
docs/explanation/learning.md ("Training to spec"), one JSON line: for each of DDPG, TD3 and SAC,
:func:`quadsim.experiments.training.train` with a config (default ``paper``) but stopping at the first in-training
evaluation meeting the yaw spec, or at ``budget`` env steps; evaluation time not counted. Measured beside it, in the
same process and on one torch thread:

``env_steps_per_s``       ``QuadFault-v0`` alone (random actions): the simulation's share;
``gradient_steps_per_s``  the algorithm's ``train()`` alone on a filled buffer (its batch): the learner's share;
``train_steps_per_s``     env steps per second of training, the two together.

``--total-steps`` and ``--eval-every`` shrink a recipe (a smoke test runs in seconds); no wall-clock threshold is
asserted anywhere.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["RECIPES", "main", "run", "run_recipe"]

#: The shipped recipes the benchmark trains (module docstring).
RECIPES = ("ppo-hover", "ddpg-yaw")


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


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def run_recipe(
    recipe: str,
    *,
    seed: int = 0,
    total_steps: int | None = None,
    eval_every: int | None = None,
    eval_episodes: int | None = None,
) -> dict[str, Any]:
    """Train shipped ``recipe`` (:data:`RECIPES`) from scratch; return its benchmark line (module docstring).

    ``total_steps`` and ``eval_every`` (env steps) and ``eval_episodes`` (``ppo-hover`` only) shrink the run for a
    smoke test; None keeps the recipe's.
    """
    if recipe not in RECIPES:
        raise ValueError(f"bench training: recipe must be one of {list(RECIPES)}, got {recipe!r}")
    for name, value in (("total_steps", total_steps), ("eval_every", eval_every), ("eval_episodes", eval_episodes)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ValueError(f"bench training: {name} must be an integer >= 1 or None, got {value!r}")
    load_start = _load()
    with tempfile.TemporaryDirectory() as tmp:
        line = (
            _ppo_hover(tmp, seed, total_steps, eval_every, eval_episodes)
            if recipe == "ppo-hover"
            else _ddpg_yaw(tmp, seed, total_steps, eval_every)
        )
    split = line["time_split"]
    return {
        "benchmark": "training",
        "recipe": recipe,
        **line,
        "updates_per_s": round(line["updates"] / split["update_s"], 1) if split["update_s"] > 0 else None,
        "torch_threads": 1,
        "load_average": [load_start, _load()],
    }


def _ppo_hover(
    tmp: str, seed: int, total_steps: int | None, eval_every: int | None, eval_episodes: int | None
) -> dict[str, Any]:
    from quadsim.experiments.baselines import baseline_config, train_baseline

    env_id = "QuadFaultHover-v0"
    cfg = baseline_config(env_id, "ppo", total_steps=total_steps, eval_every=eval_every, eval_episodes=eval_episodes)
    summary = train_baseline(env_id=env_id, out=tmp, config=cfg, seed=seed, progress=False)
    rollouts = -(-summary["env_steps"] // (cfg.n_steps * cfg.n_envs))
    minibatches = -(-cfg.n_steps * cfg.n_envs // cfg.batch_size)
    return {
        "env_id": env_id,
        "algo": "ppo",
        "seed": seed,
        "config": dataclasses.asdict(cfg),
        "env_steps": summary["env_steps"],
        "wall_time_s": summary["wall_time_s"],
        "cpu_time_s": summary["cpu_time_s"],
        "eval_wall_time_s": summary["eval_wall_time_s"],
        "final_success": summary["final"]["success_rate"],
        "eval_episodes": cfg.eval_episodes,
        "curve": [[e["env_steps"], e["wall_time_s"], e["success_rate"]] for e in summary["evaluations"]],
        "time_split": summary["time_split"],
        "updates": rollouts * cfg.n_epochs * minibatches,
    }


def _ddpg_yaw(tmp: str, seed: int, total_steps: int | None, eval_every: int | None) -> dict[str, Any]:
    from quadsim.experiments.training import CONFIGS, train

    cfg = CONFIGS["fast"]
    overrides: dict[str, Any] = {"checkpoint_every": (total_steps or cfg.total_steps) + 1}
    if eval_every is not None:
        overrides["eval_every"] = eval_every
    if total_steps is not None:
        overrides["learning_starts"] = min(cfg.learning_starts, max(total_steps // 4, 1))
    cfg = dataclasses.replace(cfg, **overrides)
    summary = train(out=tmp, algo="ddpg", config=cfg, seed=seed, total_steps=total_steps, progress=False,
                    tensorboard=False)  # fmt: skip
    evaluations = summary["evaluations"]
    final = evaluations[-1] if evaluations else None
    split = summary.get("time_split", {"env_step_s": None, "update_s": None})
    return {
        "env_id": "QuadFault-v0",
        "algo": "ddpg",
        "seed": seed,
        "config": dataclasses.asdict(dataclasses.replace(cfg, total_steps=total_steps or cfg.total_steps)),
        "env_steps": summary["env_steps"],
        "wall_time_s": round(summary["wall_time_s"], 2),
        "eval_wall_time_s": summary.get("eval_wall_time_s"),
        "final_success": final["settled"] / final["runs"] if final else None,
        "spec_met": summary["spec"] is not None,
        "curve": [[e["steps"], round(e["wall_time_s"], 2), e["settled"] / e["runs"]] for e in evaluations],
        "time_split": split,
        "updates": summary.get("updates"),
    }


def run(
    *,
    algos: Sequence[str] = ("ddpg", "td3", "sac"),
    budget: int = 51_000,
    config: str = "paper",
    seed: int = 0,
    eval_every: int = 2000,
    probe_steps: int = 500,
) -> dict:
    """The algorithm comparison (module docstring, ``--algos``): train each algorithm to the spec or ``budget`` env
    steps; return the benchmark record."""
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
    """``quadsim bench training``: one JSON line per shipped recipe (or the ``--algos`` comparison)."""
    parser = argparse.ArgumentParser(prog="quadsim bench training", description=__doc__.splitlines()[0])
    parser.add_argument("--recipes", nargs="+", default=list(RECIPES), choices=RECIPES,
                        help="shipped recipes to train from scratch (default all)")  # fmt: skip
    parser.add_argument("--total-steps", type=int, default=None, help="recipes: env steps (default the recipe's)")
    parser.add_argument("--eval-episodes", type=int, default=None, help="ppo-hover: episodes per evaluation")
    parser.add_argument("--algos", nargs="+", default=None, choices=("ddpg", "td3", "sac"),
                        help="the algorithm comparison on QuadFault-v0 instead of the recipes")  # fmt: skip
    parser.add_argument("--budget", type=int, default=51_000, help="--algos: env steps at most (default 51000)")
    parser.add_argument("--config", default=None, help="--algos: training config (default paper); implies --algos")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=None,
                        help="env steps between evaluations (default: the recipe's; --algos 2000)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.algos is not None or args.config is not None:
        print(json.dumps(run(algos=args.algos or ["ddpg", "td3", "sac"], budget=args.budget,
                             config=args.config or "paper", seed=args.seed,
                             eval_every=args.eval_every or 2000)))  # fmt: skip
        return 0
    for recipe in args.recipes:
        line = run_recipe(recipe, seed=args.seed, total_steps=args.total_steps, eval_every=args.eval_every,
                          eval_episodes=args.eval_episodes)  # fmt: skip
        print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
