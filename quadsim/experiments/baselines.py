"""Baselines on the registered QuadFault ids: ``quadsim train --env ID --algo ppo|sac --out DIR``.

The paper's task (``QuadFault-v0``) trains through :mod:`quadsim.experiments.training` (DDPG, TD3, SAC on one axis,
with its spec). The other ids (:data:`quadsim.envs.ENV_IDS`: hover, the rotor-fault task, tracking) command the
whole vehicle; this module trains SB3's PPO or SAC on them over one batch of ``n_envs`` envs
(:class:`~quadsim.envs.sb3_vec_env.QuadFaultVecEnv`, the env's own defaults) and measures what counts there: the
**success rate** (``info["is_success"]`` at the end of an episode, :mod:`quadsim.envs.tasks`).

Vehicle
-------
``--airframe A`` (``airframe=``) flies another vehicle than the env's default plus quad: a preset name
(:data:`~quadsim.physics.airframe.AIRFRAME_PRESETS`, e.g. ``crazyflie2x``), the path of a TOML file, a mapping or
an :class:`~quadsim.physics.airframe.Airframe`, passed to the env as its ``airframe=`` keyword, in training and in
every evaluation. ``config.json`` and ``summary.json`` record it as ``"airframe"``: the preset's name, the
airframe's fields (:meth:`~quadsim.physics.airframe.Airframe.to_dict`) where it is not a preset, or null for the
env's default vehicle; either value, passed back as ``airframe=``, makes the env the policy was trained on.

Settings (:data:`BASELINES`, per algorithm, and :data:`ENV_SETTINGS`, per env id; ``--total-steps``, ``--n-envs``,
``--eval-episodes`` override; with another ``--n-envs`` PPO's minibatch follows its rollout, keeping the recipe's
number of minibatches per epoch)
----------------------------------------------------------------------------------------------------------------
``ppo``
    1e6 env steps on 64 envs, rollouts of 128 steps per env (8192 transitions), minibatches of 2048, 10 epochs,
    learning rate 1e-3,
    gamma 0.99, GAE 0.95, clip 0.2, [64, 64] tanh networks, initial log-std -1 (the actions are normalised thrusts
    and rates, a std of 1 would flip the vehicle at once).
``sac``
    1.5e5 env steps on 16 envs, batch 256, 2000 random warm-up steps, one gradient step per 4 env steps (4 per
    vector step), learning rate 1e-3, gamma 0.99, [64, 64] ReLU networks.
``ppo`` on ``QuadFaultHover-v0`` (:data:`ENV_SETTINGS`)
    1.76e5 env steps (43 rollouts), rollouts of 64 steps per env (4096 transitions), minibatches of 1024 (40
    gradient steps per rollout), learning rate 5e-3, clip 0.3, an evaluation every 2.5e4. From scratch in about
    20 s of training on the 2-core development machine at a low load (``quadsim bench training --recipes
    ppo-hover``, which also splits the time between stepping the 64 envs and SB3's ``train()``). With these rate
    and clip, seeds 0, 1 and 2 reached 98, 100 and 80 % held-out success at 1.5e5 env steps and 100 % at 1.76e5;
    the earlier rate 1e-3 and clip 0.2 (4e5 env steps, 34 s) first reached 94 % at 3.5e5. Recipes on 128 or 256
    envs (shorter rollouts per env, or fewer rollouts) step the envs faster but learned more slowly per env step
    (0-78 % at 4e5), and [32, 32] networks (updates 30 % cheaper) reached 95 % only at 2e5. The earlier recipe on
    ``airframe="crazyflie2x"`` (seeds 0, 1, 2) reached 100 % success at 4e5, 2.5e5 and 2.5e5 env steps; this one
    reached 100 % there at 1.76e5 (seed 0; ``--total-steps`` lengthens it).

Evaluation
----------
At the first rollout boundary after every ``eval_every`` env steps (the weights of the update just made) and at
the end, the deterministic policy flies ``eval_episodes`` episodes, one per env of a separate batch seeded
``10_000 + i`` (never seen in training), and the success rate, mean return and mean final error are logged; the
best model (highest success rate, then return) is ``best_model.zip``. Evaluation time is not training time: each
evaluation records the training wall time and process CPU time before it (``wall_time_s``, ``cpu_time_s``).

Output folder
-------------
``config.json`` (env id, algorithm, settings, seed, versions, the command), ``best_model.zip``,
``final_model.zip`` and ``summary.json`` (env steps, training wall and CPU time, the evaluations, the best one;
``time_split``: ``env_step_s`` stepping the batch of envs, ``update_s`` in SB3's ``train()``; ``eval_wall_time_s``,
the evaluations' wall time, not in ``wall_time_s``).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import shlex
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "BASELINES",
    "ENV_SETTINGS",
    "BaselineConfig",
    "airframe_record",
    "baseline_config",
    "evaluate_success",
    "train_baseline",
]

log = logging.getLogger(__name__)
#: Seeds of the evaluation episodes start here (training envs are seeded from the run's seed, far below).
EVAL_SEED = 10_000


@dataclass(frozen=True, kw_only=True)
class BaselineConfig:
    """The settings of one baseline run (module docstring)."""

    algo: str
    n_envs: int
    total_steps: int = 1_000_000
    learning_rate: float = 1e-3
    gamma: float = 0.99
    net_arch: tuple[int, ...] = (64, 64)
    n_steps: int = 128  # PPO
    batch_size: int = 2048
    n_epochs: int = 10  # PPO
    log_std_init: float = -1.0  # PPO
    gae_lambda: float = 0.95  # PPO
    clip_range: float = 0.2  # PPO
    learning_starts: int = 2000  # SAC
    gradient_steps: int = 4  # SAC, per vector step
    buffer_size: int = 1_000_000  # SAC
    eval_every: int = 200_000
    eval_episodes: int = 64

    def __post_init__(self) -> None:
        if self.algo not in ("ppo", "sac"):
            raise ValueError(f"BaselineConfig.algo must be 'ppo' or 'sac', got {self.algo!r}")
        for name in ("n_envs", "total_steps", "n_steps", "batch_size", "n_epochs", "eval_every", "eval_episodes",
                     "gradient_steps", "buffer_size"):  # fmt: skip
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"BaselineConfig.{name} must be an integer >= 1, got {value!r}")
        if not 0.0 < self.gae_lambda <= 1.0:
            raise ValueError(f"BaselineConfig.gae_lambda must be in (0, 1], got {self.gae_lambda!r}")
        if not 0.0 < self.clip_range < 1.0:
            raise ValueError(f"BaselineConfig.clip_range must be in (0, 1), got {self.clip_range!r}")


BASELINES = {
    "ppo": BaselineConfig(algo="ppo", n_envs=64),
    "sac": BaselineConfig(algo="sac", n_envs=16, batch_size=256, total_steps=150_000, eval_every=50_000),
}
#: What differs from :data:`BASELINES` on one env id, ``(env id, algo) -> fields`` (module docstring, "Settings").
ENV_SETTINGS: dict[tuple[str, str], dict[str, Any]] = {
    ("QuadFaultHover-v0", "ppo"): {
        "n_steps": 64,
        "batch_size": 1024,
        "total_steps": 176_000,
        "eval_every": 25_000,
        "learning_rate": 5e-3,
        "clip_range": 0.3,
    },
}


def baseline_config(env_id: str, algo: str, **overrides: Any) -> BaselineConfig:
    """The settings of ``algo`` on ``env_id``: :data:`BASELINES`, then :data:`ENV_SETTINGS`, then ``overrides``
    (fields of :class:`BaselineConfig`; None leaves a field as it is)."""
    if algo not in BASELINES:
        raise ValueError(f"train --env: algo must be one of {sorted(BASELINES)}, got {algo!r}")
    recipe = dataclasses.replace(BASELINES[algo], **ENV_SETTINGS.get((env_id, algo), {}))
    given = {k: v for k, v in overrides.items() if v is not None}
    cfg = dataclasses.replace(recipe, **given)
    if algo == "ppo" and "batch_size" not in given and cfg.n_envs != recipe.n_envs:
        # PPO's minibatch follows the rollout: the recipe's number of minibatches per epoch on other --n-envs
        per_epoch = max(1, recipe.n_steps * recipe.n_envs // recipe.batch_size)
        cfg = dataclasses.replace(cfg, batch_size=max(1, cfg.n_steps * cfg.n_envs // per_epoch))
    if algo == "ppo" and cfg.batch_size > cfg.n_steps * cfg.n_envs:
        raise ValueError(f"train: PPO's batch_size must be at most n_steps * n_envs = {cfg.n_steps * cfg.n_envs} "
                         f"(its rollout), got {cfg.batch_size}")  # fmt: skip
    return cfg


def _vec_env(env_id: str, n: int, *, airframe: Any = None, **kwargs: Any):
    from quadsim.envs import ENV_IDS
    from quadsim.envs.sb3_vec_env import QuadFaultVecEnv

    if env_id not in ENV_IDS:
        raise ValueError(f"train --env: env id must be one of {sorted(ENV_IDS)}, got {env_id!r}")
    if airframe is not None:  # every registered id takes it (QuadFaultEnv's airframe=), which checks the value
        kwargs["airframe"] = airframe
    return QuadFaultVecEnv(n, **(ENV_IDS[env_id] | kwargs))


def airframe_record(airframe: Any) -> str | dict[str, Any] | None:
    """What ``config.json`` and ``summary.json`` record of the vehicle flown (module docstring): None for the env's
    default, a preset's name where ``airframe`` is that preset unchanged, else its fields (``Airframe.to_dict``)."""
    from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe

    if airframe is None:
        return None
    if not isinstance(airframe, Airframe):
        from quadsim.simulation.loop import SimulationConfig

        airframe = SimulationConfig(airframe=dict(airframe) if isinstance(airframe, Mapping) else airframe).airframe
    if airframe.name in AIRFRAME_PRESETS and Airframe.preset(airframe.name) == airframe:
        return airframe.name
    return airframe.to_dict()


def evaluate_success(
    model: Any, env_id: str, *, episodes: int = 64, seed: int = EVAL_SEED, airframe: Any = None
) -> dict[str, float]:
    """Fly one episode in each of ``episodes`` envs of ``env_id`` (seeds ``seed + i``) on ``airframe`` (None: the
    env's default vehicle) with ``model``'s deterministic policy: success rate, mean return, mean final error (m or
    the axis's unit), crashes."""
    env = _vec_env(env_id, episodes, airframe=airframe)
    env.seed(seed)
    obs = env.reset()
    done_once = np.zeros(episodes, dtype=bool)
    returns, success, error, crashed = np.zeros(episodes), np.zeros(episodes), np.zeros(episodes), np.zeros(episodes)
    while not done_once.all():
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, done, infos = env.step(action)
        live = ~done_once
        returns[live] += reward[live]
        for i in np.nonzero(done & live)[0].tolist():
            success[i] = infos[i]["is_success"]
            crashed[i] = infos[i]["termination"] is not None
            err = env.last_info["error"][i]
            error[i] = err if np.isfinite(err) else np.nan
        done_once |= done
    return {
        "episodes": episodes,
        "success_rate": float(success.mean()),
        "mean_return": float(returns.mean()),
        "mean_final_error": float(np.nanmean(error)) if np.isfinite(error).any() else float("nan"),
        "terminated": int(crashed.sum()),
    }


def _model(cfg: BaselineConfig, env, seed: int):
    import torch
    from stable_baselines3 import PPO, SAC

    if cfg.algo == "ppo":
        return PPO("MlpPolicy", env, n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
                   learning_rate=cfg.learning_rate, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
                   clip_range=cfg.clip_range, seed=seed, device="cpu",
                   policy_kwargs={"net_arch": list(cfg.net_arch), "log_std_init": cfg.log_std_init,
                                  "activation_fn": torch.nn.Tanh})  # fmt: skip
    return SAC("MlpPolicy", env, batch_size=cfg.batch_size, learning_starts=cfg.learning_starts, train_freq=1,
               gradient_steps=cfg.gradient_steps, buffer_size=min(cfg.buffer_size, cfg.total_steps),
               learning_rate=cfg.learning_rate, gamma=cfg.gamma, seed=seed, device="cpu",
               policy_kwargs={"net_arch": list(cfg.net_arch)})  # fmt: skip


def train_baseline(
    *,
    env_id: str,
    out: str | os.PathLike,
    algo: str = "ppo",
    seed: int = 0,
    total_steps: int | None = None,
    n_envs: int | None = None,
    eval_episodes: int | None = None,
    eval_every: int | None = None,
    config: BaselineConfig | None = None,
    airframe: Any = None,
    progress: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Train ``algo`` on ``env_id`` flying ``airframe`` (None: the env's default vehicle; module docstring,
    "Vehicle"); returns the ``summary.json`` content."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor
    from tqdm import tqdm

    from quadsim.envs import ENV_IDS
    from quadsim.experiments.training import _atomic_json, _atomic_model, _timed, _versions

    if env_id not in ENV_IDS:
        raise ValueError(f"train --env: env id must be one of {sorted(ENV_IDS)}, got {env_id!r}")
    given = {"total_steps": total_steps, "n_envs": n_envs, "eval_episodes": eval_episodes, "eval_every": eval_every}
    if config is None:
        cfg = baseline_config(env_id, algo, **given)
    else:
        cfg = dataclasses.replace(config, **{k: v for k, v in given.items() if v is not None})
        algo = cfg.algo
    torch.set_num_threads(1)  # small networks: one thread is fastest here (DESIGN.md)
    out = Path(out)
    batch = _vec_env(env_id, cfg.n_envs, airframe=airframe)  # a bad airframe fails here, before OUT is written
    flown = batch.task.airframe  # resolved once (a TOML file is read here), flown by every evaluation too
    vehicle = airframe_record(flown)
    out.mkdir(parents=True, exist_ok=True)
    split = {"env_step_s": 0.0, "update_s": 0.0}  # time stepping the batch; in SB3's train() (evaluations excluded)
    env = VecMonitor(_timed(batch, split), info_keywords=("is_success",))
    env.seed(seed)
    model = _model(cfg, env, seed)
    flag = "" if airframe is None else f" --airframe {shlex.quote(str(airframe))}"
    _atomic_json(out / "config.json", {
        "env_id": env_id, "airframe": vehicle, "algo": algo, "seed": seed, "config": dataclasses.asdict(cfg),
        "versions": _versions(),
        "command": command
        or f"quadsim train --env {env_id}{flag} --algo {algo} --out {shlex.quote(str(out))} --seed {seed}",
    })  # fmt: skip
    evaluations: list[dict[str, Any]] = []
    best: dict[str, Any] = {"score": None}
    # training wall time and process CPU time (all threads), evaluations excluded; evaluation wall time
    clock = {"train_s": 0.0, "cpu_s": 0.0, "eval_s": 0.0, "start": time.perf_counter(), "cpu": time.process_time()}

    def evaluate(steps: int) -> None:
        clock["train_s"] += time.perf_counter() - clock["start"]
        clock["cpu_s"] += time.process_time() - clock["cpu"]
        clock["eval_s"] -= time.perf_counter()
        result = evaluate_success(model, env_id, episodes=cfg.eval_episodes, airframe=flown)
        result |= {
            "env_steps": steps,
            "wall_time_s": round(clock["train_s"], 2),
            "cpu_time_s": round(clock["cpu_s"], 2),
        }
        evaluations.append(result)
        log.info("%s at %d env steps: success %.2f, return %.1f", env_id, steps, result["success_rate"],
                 result["mean_return"])  # fmt: skip
        score = (result["success_rate"], result["mean_return"])
        if best["score"] is None or score > best["score"]:
            best.update(score=score, evaluation=result)
            _atomic_model(model, out / "best_model.zip")
        clock["start"], clock["cpu"] = time.perf_counter(), time.process_time()
        clock["eval_s"] += clock["start"]

    class Evaluate(BaseCallback):
        # SB3 calls train() between the end of a rollout and the start of the next (or the end of training): the
        # evaluation at the start of a rollout flies the weights of the update before it; the final one, after
        # learn(), the final weights
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=cfg.total_steps, desc=f"{algo} {env_id}", unit=" steps", disable=not progress)
            self.next_eval = cfg.eval_every
            self.rollout_end: float | None = None

        def _on_rollout_start(self) -> None:
            if self.rollout_end is not None:
                split["update_s"] += time.perf_counter() - self.rollout_end
                self.rollout_end = None
            if self.num_timesteps >= self.next_eval:
                self.next_eval += cfg.eval_every * (1 + (self.num_timesteps - self.next_eval) // cfg.eval_every)
                evaluate(self.num_timesteps)

        def _on_rollout_end(self) -> None:
            self.rollout_end = time.perf_counter()

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            if self.rollout_end is not None:
                split["update_s"] += time.perf_counter() - self.rollout_end
            self.bar.close()

    model.learn(total_timesteps=cfg.total_steps, callback=Evaluate())
    if not evaluations or evaluations[-1]["env_steps"] != model.num_timesteps:
        evaluate(model.num_timesteps)
    _atomic_model(model, out / "final_model.zip")
    summary = {
        "env_id": env_id,
        "airframe": vehicle,
        "algo": algo,
        "seed": seed,
        "env_steps": model.num_timesteps,
        "wall_time_s": round(clock["train_s"], 2),
        "cpu_time_s": round(clock["cpu_s"], 2),
        "time_split": {key: round(value, 2) for key, value in split.items()},
        "eval_wall_time_s": round(clock["eval_s"], 2),
        "best": best["evaluation"],
        "final": evaluations[-1],
        "evaluations": evaluations,
    }
    _atomic_json(out / "summary.json", summary)
    env.close()
    return summary
