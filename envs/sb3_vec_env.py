"""``QuadFault-v0`` as a stable-baselines3 :class:`~stable_baselines3.common.vec_env.VecEnv` over the same batch.

:class:`QuadFaultVecEnv` runs :class:`~quadsim.envs.axis_task.AxisTask` for N envs in one batch, with SB3's
conventions: ``reset()`` returns observations only, seeds set by ``seed(s)`` (env i gets s + i, as
``DummyVecEnv``), each done env reset in the same step with its last observation in
``infos[i]["terminal_observation"]``, ``infos[i]["TimeLimit.truncated"]`` set on truncation and
``infos[i]["is_success"]`` (read by SB3's success-rate logging and ``VecMonitor(info_keywords=("is_success",))``).
The per-env ``infos`` hold only what SB3 reads (a Python dict per env per step is the one per-env cost kept); the
full step info, (N, ...) arrays as in the Gymnasium vector env, is :attr:`QuadFaultVecEnv.last_info`.

DDPG, TD3, SAC and PPO train on it directly: ``DDPG("MlpPolicy", QuadFaultVecEnv(64, reward="dense"))``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env import VecEnv

from quadsim.envs.axis_task import AxisTask

__all__ = ["QuadFaultVecEnv"]


class QuadFaultVecEnv(VecEnv):
    """N ``QuadFault-v0`` envs for SB3 (module docstring); keyword arguments are those of ``QuadFault-v0``."""

    def __init__(self, num_envs: int = 1, *, nthread: int = 0, **kwargs: Any) -> None:
        self.task = AxisTask(n=num_envs, nthread=nthread, **kwargs)
        self.render_mode = None
        super().__init__(num_envs, self.task.observation_space, self.task.action_space)
        self.last_info: dict[str, Any] = {}
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        for i, seed in enumerate(self._seeds):
            if seed is not None:  # no seed: the env's generator goes on
                self.task.rngs[i] = seeding.np_random(seed)[0]
        ids = np.arange(self.num_envs)
        obs, _ = self.task.reset(ids, self._options)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self.task.check_actions(np.asarray(actions).reshape(self.num_envs, -1))

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.task.step(self._actions)
        self.last_info = info
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            ids = np.nonzero(done)[0]
            for i in ids.tolist():
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
                infos[i]["termination"] = info["termination"][i]
                infos[i]["is_success"] = bool(info["is_success"][i])  # SB3's key for the success rate
            new_obs, _ = self.task.reset(ids, [None] * len(ids))
            obs = obs.copy()
            obs[ids] = new_obs
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        owner = self if attr_name in self.__dict__ else self.task  # the batch's attributes, shared by every env
        return [getattr(owner, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"QuadFaultVecEnv: {attr_name!r} is shared by the batch and cannot be set per env")

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        raise AttributeError(f"QuadFaultVecEnv has no per-env method {method_name!r}: its envs are one batch")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)
