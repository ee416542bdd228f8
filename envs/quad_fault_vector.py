"""``QuadFault-v0`` as a native vector env: N envs of :class:`~quadsim.envs.axis_task.AxisTask` in one batch.

``gymnasium.make_vec("quadsim:QuadFault-v0", num_envs=N, vectorization_mode="vector_entry_point", **kwargs)``
returns a :class:`QuadFaultVectorEnv`: one :class:`~quadsim.simulation.ClosedLoop` of N vehicles on one
``mujoco.batch.Batch``, every step of every env computed together. Keyword arguments are those of
``QuadFault-v0`` (:class:`~quadsim.envs.quad_fault.QuadFaultEnv`), plus ``nthread`` (threads of the physics
batch, 0 = all CPUs) and ``autoreset_mode`` (below; ``make_vec`` passes a custom vector env only its ``kwargs``,
never ``vector_kwargs``).

Gymnasium 1.x semantics, those of Gymnasium's ``SyncVectorEnv`` over single ``QuadFault-v0`` envs
(``make_vec(..., vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode})``: the same observations,
rewards, flags and info masks step for step, tested in every mode):

* **Seeding**: ``reset(seed=s)`` seeds env i with s + i (a list seeds each env); env i then flies exactly as a
  single ``QuadFault-v0`` reset with the same seed, in every autoreset mode.
* **Autoreset** (``autoreset_mode=``, a :class:`gymnasium.vector.AutoresetMode` or its value; declared in
  ``metadata["autoreset_mode"]`` of the instance):

  ``NEXT_STEP`` (``"NextStep"``, the default, as Gymnasium's own vector envs)
      The step in which env i terminates or truncates returns its last observation, reward and flags. The next
      ``step()`` resets env i instead of stepping it: its action is ignored, it returns the reset observation,
      reward 0, ``terminated = truncated = False`` and the reset info (``setpoint``, ``faults``; the step's keys
      are masked out for env i). Gymnasium's vector wrappers (``NormalizeObservation``, ``FlattenObservation``,
      ...) need this mode (or ``DISABLED``).
  ``SAME_STEP`` (``"SameStep"``)
      The step in which env i ends returns its *reset* observation, the episode's last observation in
      ``info["final_obs"][i]`` and that step's info in ``info["final_info"]`` (masks ``_final_obs`` and
      ``_final_info``), and the reward and flags of the finished episode; at the top level of ``info`` env i has
      its reset info and the step's keys are masked out.
  ``DISABLED`` (``"Disabled"``)
      Nothing resets by itself: after env i ends, call ``reset(options={"reset_mask": mask})`` with ``mask[i]``
      set before the next ``step()``, which otherwise raises RuntimeError (Gymnasium's ``SyncVectorEnv`` fails an
      assertion there).

  ``reset(options={"reset_mask": mask})`` resets only the masked envs, in every mode (and cancels their pending
  ``NEXT_STEP`` reset).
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

__all__ = ["AUTORESET_MODES", "QuadFaultVectorEnv", "parse_autoreset_mode", "vector_info"]

#: The autoreset modes the vector env takes (module docstring), the first its default.
AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)


def parse_autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    """The :class:`~gymnasium.vector.AutoresetMode` of ``value``: the enum itself or its value (``"NextStep"``,
    ``"SameStep"``, ``"Disabled"``); anything else raises ValueError."""
    if isinstance(value, AutoresetMode):
        return value
    if isinstance(value, str) and value in {m.value for m in AUTORESET_MODES}:
        return AutoresetMode(value)
    allowed = ", ".join(f"AutoresetMode.{m.name} ({m.value!r})" for m in AUTORESET_MODES)
    raise ValueError(f"QuadFaultVectorEnv: autoreset_mode must be one of {allowed}, got {value!r}")


def vector_info(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """A dict of (N, ...) arrays with Gymnasium's ``_key`` masks added (recursively for nested dicts); empty when no
    env has them (``mask`` all False), as Gymnasium's vector envs leave out a key no env reported."""
    out: dict[str, Any] = {}
    if not mask.any():
        return out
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
    """N ``QuadFault-v0`` envs stepped as one batch (module docstring).

    Parameters
    ----------
    num_envs
        Number of envs N.
    autoreset_mode
        What the step after an episode end means: :data:`AUTORESET_MODES` (module docstring), the enum or its
        value; default ``NEXT_STEP``.
    render_mode, width, height
        None or ``"rgb_array"`` (frames of env 0, ``width`` x ``height`` pixels).
    nthread
        Threads of the physics batch (0 = all CPUs).
    **kwargs
        The keywords of ``QuadFault-v0`` (:class:`~quadsim.envs.quad_fault.QuadFaultEnv`), e.g. ``episode_steps``.
    """

    metadata: ClassVar[dict] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,  # the default; each instance declares its own
        "render_modes": ["rgb_array"],
        "render_fps": 10,
    }

    def __init__(
        self,
        num_envs: int = 1,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        nthread: int = 0,
        max_episode_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        mode = parse_autoreset_mode(autoreset_mode)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"QuadFaultVectorEnv: render_mode must be None or 'rgb_array', got {render_mode!r}")
        if max_episode_steps is not None:
            raise ValueError("QuadFaultVectorEnv: the episode length is the env's own episode_steps keyword")
        self.task = AxisTask(n=num_envs, nthread=nthread, **kwargs)
        self.num_envs = num_envs
        #: The autoreset mode of this env (module docstring), also in ``metadata["autoreset_mode"]``.
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.single_observation_space = self.task.observation_space
        self.single_action_space = self.task.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = render_mode
        self.renderer = VehicleRenderer(self.task.loop.plant, width=width, height=height)
        self._np_random, _ = seeding.np_random()
        # NEXT_STEP: the envs the next step resets; DISABLED: the envs that must be reset before it
        self._autoreset_envs = np.zeros(num_envs, dtype=bool)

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
        self._autoreset_envs[mask] = False
        all_obs = self.task.last_obs.copy()
        info = {
            "setpoint": self.task.setpoint.copy(),
            "faults": np.array(self.task.fault_names, dtype=object),
        }
        return all_obs, vector_info(info, mask)

    def step(self, actions):
        task, mode = self.task, self.autoreset_mode
        actions = task.check_actions(actions)
        pending = self._autoreset_envs.copy()
        if mode is AutoresetMode.DISABLED and pending.any():
            raise RuntimeError(
                f"QuadFaultVectorEnv.step: envs {np.nonzero(pending)[0].tolist()} ended and autoreset_mode is "
                "DISABLED: reset them first, reset(options={'reset_mask': mask})"
            )
        restart = pending if mode is AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, dtype=bool)
        restart_ids = np.nonzero(restart)[0]
        if restart_ids.size:
            # The batch steps every vehicle at once and refuses a stopped one: a terminated env to be reset is
            # reset before the step (so that it flies) and again after it from the same generator state, the step
            # in between discarded; a truncated one flies that step and is reset after it.
            stopped = restart_ids[~task.loop.active[restart_ids]]
            states = [task.rngs[i].bit_generator.state for i in stopped.tolist()]
            if stopped.size:
                task.reset(stopped, [None] * len(stopped))
            for i, state in zip(stopped.tolist(), states, strict=True):
                task.rngs[i].bit_generator.state = state
        obs, reward, terminated, truncated, info = task.step(actions)
        obs, reward, terminated, truncated = obs.copy(), reward.copy(), terminated.copy(), truncated.copy()
        done = terminated | truncated
        if mode is AutoresetMode.SAME_STEP:
            # As Gymnasium's SyncVectorEnv: an env that was reset reports its reset info at the top level
            # (set-point, faults of the new episode) and the finished step's info in final_info.
            infos = vector_info(info, ~done)
            if done.any():
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.nonzero(done)[0].tolist():
                    final_obs[i] = obs[i].copy()
                infos["final_obs"], infos["_final_obs"] = final_obs, done
                infos["final_info"], infos["_final_info"] = vector_info(info, done), done
                obs[done] = task.reset(np.nonzero(done)[0], [None] * int(done.sum()))[0]
                self._reset_info(infos, done)
            return obs, reward, terminated, truncated, infos
        infos = vector_info(info, ~restart)
        if restart_ids.size:  # NEXT_STEP: these envs were reset instead of stepped
            obs[restart] = task.reset(restart_ids, [None] * len(restart_ids))[0]
            reward[restart], terminated[restart], truncated[restart] = 0.0, False, False
            done &= ~restart
            self._reset_info(infos, restart)
        self._autoreset_envs = done
        return obs, reward, terminated, truncated, infos

    def _reset_info(self, infos: dict[str, Any], reset: np.ndarray) -> None:
        """Put the reset info of the envs of the (N,) mask ``reset`` into a step's ``infos`` (SyncVectorEnv's
        layout: ``setpoint`` of every env, ``faults`` of the reset ones)."""
        task = self.task
        infos["setpoint"], infos["_setpoint"] = task.setpoint.copy(), np.ones(self.num_envs, dtype=bool)
        infos["faults"], infos["_faults"] = np.array(task.fault_names, dtype=object), reset

    def render(self):
        if self.render_mode == "rgb_array":
            return self.renderer.rgb_array(0)
        return None

    def close_extras(self, **kwargs: Any) -> None:
        self.renderer.close()
