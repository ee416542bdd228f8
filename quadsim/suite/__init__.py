"""A dm_env task suite of quadsim, in the shape of ``dm_control.suite``: ``quadsim.suite.load("quadfault", "yaw")``.

Each task is a ``dm_control.rl.control.Environment`` (a ``dm_env.Environment``) over a ``dm_control.mujoco.Physics``
built from the same MJCF as the Gymnasium env, running the same task implementation as ``QuadFault-v0``
(:mod:`quadsim.suite.quadfault`). Seed it as every suite task: ``task_kwargs={"random": seed}``; any other key of
``task_kwargs`` is a keyword of ``QuadFault-v0`` (``faults``, ``sensor_noise_std``, ``wind``, ``episode_steps``, ...).
Each episode is drawn from the task's ``random`` when it starts, as dm_control's tasks are, so reseeding it
(``env.task.random.seed(s)``) or replacing it (shimmy's ``DmControlCompatibilityV0.reset(seed=s)``) before
``reset()`` gives the same episode for the same s: ``QuadFault-v0``'s after ``reset(seed=s)``.
Watch a policy fly where a display exists: ``from dm_control import viewer; viewer.launch(env, policy=...)``.
"""

from __future__ import annotations

from typing import Any

from dm_control.rl import control

from quadsim.suite import quadfault

__all__ = ["ALL_TASKS", "DOMAINS", "load"]

#: The suite's domains and their tasks (name -> factory).
DOMAINS = {"quadfault": quadfault.SUITE}
#: Every (domain, task) pair.
ALL_TASKS = tuple((domain, task) for domain, tasks in DOMAINS.items() for task in tasks)


def load(
    domain_name: str,
    task_name: str,
    task_kwargs: dict[str, Any] | None = None,
    environment_kwargs: dict[str, Any] | None = None,
) -> control.Environment:
    """The environment of ``task_name`` in ``domain_name`` (``dm_control.suite.load``'s signature).

    ``task_kwargs``: ``random`` (an integer seed, a RandomState or None) and QuadFault-v0 keywords;
    ``environment_kwargs``: passed to ``dm_control.rl.control.Environment`` (e.g. ``flat_observation``).
    Unknown names raise ValueError listing the allowed ones.
    """
    if domain_name not in DOMAINS:
        raise ValueError(f"quadsim.suite.load: domain_name must be one of {sorted(DOMAINS)}, got {domain_name!r}")
    tasks = DOMAINS[domain_name]
    if task_name not in tasks:
        raise ValueError(
            f"quadsim.suite.load: task_name of {domain_name!r} must be one of {list(tasks)}, got {task_name!r}"
        )
    return tasks[task_name](environment_kwargs=environment_kwargs, **(task_kwargs or {}))
