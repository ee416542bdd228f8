"""``QuadFault-v0`` as a native vector env: N envs of :class:`~quadsim.envs.axis_task.AxisTask` in one batch.

``gymnasium.make_vec("quadsim:QuadFault-v0", num_envs=N, vectorization_mode="vector_entry_point", **kwargs)``
returns a :class:`QuadFaultVectorEnv`: one :class:`~quadsim.simulation.ClosedLoop` of N vehicles on one
``mujoco.batch.Batch``, every step of every env computed together. Keyword arguments are those of
``QuadFault-v0`` (:class:`~quadsim.envs.quad_fault.QuadFaultEnv`), plus ``nthread`` (threads of the physics
batch, 0 = all CPUs).

Gymnasium 1.x semantics:

* **Seeding**: ``reset(seed=s)`` seeds env i with s + i (a list seeds each env); env i then flies exactly as a
  single ``QuadFault-v0`` reset with the same seed (a test checks it).
* **Autoreset**: ``metadata["autoreset_mode"] = AutoresetMode.SAME_STEP``. The step in which env i terminates or
  truncates returns its *reset* observation, the episode's last observation in ``info["final_obs"][i]`` and that
  step's info in ``info["final_info"]`` (masks ``_final_obs`` and ``_final_info``), and the reward and flags of
  the finished episode; at the top level of ``info`` that env has its reset info (``setpoint``, ``faults`` of the
  new episode) and the step's keys are masked out, as in Gymnasium's ``SyncVectorEnv``.
  ``reset(options={"reset_mask": mask})`` resets only the masked envs.
* **info**: every key of the single env's info as an array over the envs with its ``_key`` mask (nested dicts
  likewise), e.g. ``info["termination"]`` (object array: None or the reason) and ``info["reward_terms"]["tracking"]``.
* **render()**: ``rgb_array`` frames of env 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quadsim.envs.axis_task import AxisTask
from quadsim.envs.rendering import VehicleRenderer

__all__ = ["QuadFaultVectorEnv", "vector_info"]


def vector_info(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """A dict of (N, ...) arrays with Gymnasium's ``_key`` masks added (recursively for nested dicts)."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        out[key] = vector_info(value, mask) if isinstance(value, dict) else value
        out[f"_{key}"] = mask
    return out


def env_seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    """Per-env seeds of ``reset(seed=...)``: s + i for an int, the list itself, or None each."""
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"QuadFaultVectorEnv.reset: seed must be an int or {n} seeds, got {len(seeds)}")
    return seeds


class QuadFaultVectorEnv(VectorEnv):
    """N ``QuadFault-v0`` envs stepped as one batch (module docstring)."""

    metadata: ClassVar[dict] = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 10,
    }

    def __init__(
        self,
        num_envs: int = 1,
        *,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        nthread: int = 0,
        max_episode_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"QuadFaultVectorEnv: render_mode must be None or 'rgb_array', got {render_mode!r}")
        if max_episode_steps is not None:
            raise ValueError("QuadFaultVectorEnv: the episode length is the env's own episode_steps keyword")
        self.task = AxisTask(n=num_envs, nthread=nthread, **kwargs)
        self.num_envs = num_envs
        self.single_observation_space = self.task.observation_space
        self.single_action_space = self.task.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = render_mode
        self.renderer = VehicleRenderer(self.task.loop.plant, width=width, height=height)
        self._np_random, _ = seeding.np_random()

    @property
    def loop(self):
        """The :class:`~quadsim.simulation.ClosedLoop` of the N vehicles."""
        return self.task.loop

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(self.num_envs, dtype=bool)), dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"QuadFaultVectorEnv.reset: reset_mask must have shape ({self.num_envs},)")
        ids = np.nonzero(mask)[0]
        for i, s in enumerate(env_seeds(seed, self.num_envs)):
            if mask[i] and s is not None:  # seed None: the env's generator goes on
                self.task.rngs[i] = seeding.np_random(s)[0]
        if isinstance(seed, int | np.integer):
            self._np_random, _ = seeding.np_random(int(seed))
        self.task.reset(ids, [options] * len(ids))
        all_obs = self.task.last_obs.copy()
        info = {
            "setpoint": self.task.setpoint.copy(),
            "faults": np.array(self.task.fault_names, dtype=object),
        }
        return all_obs, vector_info(info, mask)

    def step(self, actions):
        task = self.task
        obs, reward, terminated, truncated, info = task.step(task.check_actions(actions))
        done = terminated | truncated
        # As Gymnasium's SyncVectorEnv in SAME_STEP mode: an env that was reset reports its reset info at the top
        # level (set-point, faults of the new episode) and the finished step's info in final_info.
        infos = vector_info(info, ~done)
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.nonzero(done)[0].tolist():
                final_obs[i] = obs[i].copy()
            infos["final_obs"], infos["_final_obs"] = final_obs, done
            infos["final_info"], infos["_final_info"] = vector_info(info, done), done
            ids = np.nonzero(done)[0]
            new_obs, _ = task.reset(ids, [None] * len(ids))
            obs = obs.copy()
            obs[ids] = new_obs
            infos["setpoint"], infos["_setpoint"] = task.setpoint.copy(), np.ones(self.num_envs, dtype=bool)
            infos["faults"], infos["_faults"] = np.array(task.fault_names, dtype=object), done
        return obs, reward, terminated, truncated, infos

    def render(self):
        if self.render_mode == "rgb_array":
            return self.renderer.rgb_array(0)
        return None

    def close_extras(self, **kwargs: Any) -> None:
        self.renderer.close()
