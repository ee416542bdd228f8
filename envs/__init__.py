"""Gymnasium environments of quadsim (installed as ``quadsim.envs``).

Importing :mod:`quadsim` registers the ids of :data:`ENV_IDS`; ``gymnasium.make("quadsim:QuadFault-v0", **kwargs)``
imports quadsim and makes it in one call. Every id is :class:`quadsim.envs.quad_fault.QuadFaultEnv` with the
keyword defaults of its entry in :data:`ENV_IDS` (any keyword can still be passed).
``gymnasium.make_vec(ID, num_envs=N, vectorization_mode="vector_entry_point")`` makes the native vector env of N
envs in one batch (:mod:`quadsim.envs.quad_fault_vector`); :mod:`quadsim.envs.sb3_vec_env` has the same batch as
an SB3 VecEnv.
"""

from __future__ import annotations

import gymnasium

ENV_ID = "QuadFault-v0"
#: The registered ids and their keyword defaults (docs/reference/envs.md).
ENV_IDS: dict[str, dict] = {
    # the paper's task: yaw by a virtual acceleration, the other axes by PID
    ENV_ID: {},
    # hold a point drawn within 0.5 m of the start by collective thrust and body rates, 5 s at 50 Hz
    "QuadFaultHover-v0": {
        "action": "thrust_rates", "task": "hover", "observation": "state", "agent_dt": 0.02, "episode_steps": 250,
    },
    # hold the start by the four rotor thrusts while one rotor loses 0-40 % of its effectiveness at 1-3 s;
    # the policy sees the observer's fault estimates; no FTC (the policy is the fault tolerance), 5 s at 100 Hz
    "QuadFaultRotors-v0": {
        "action": "rotors", "task": "fault_recovery", "observation": "state", "observe_fault_estimates": True,
        "ftc": False, "agent_dt": 0.01, "episode_steps": 500,
    },
    # follow a figure-eight of 0.5 m over 20 s by collective thrust and body rates, at 50 Hz
    "QuadFaultTrack-v0": {
        "action": "thrust_rates", "task": "trajectory", "observation": "state", "agent_dt": 0.02,
        "episode_steps": 1000, "period": 20.0,
    },
}  # fmt: skip


def register() -> None:
    """Register the ids of :data:`ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="quadsim.envs.quad_fault:QuadFaultEnv",
                vector_entry_point="quadsim.envs.quad_fault_vector:QuadFaultVectorEnv",
                max_episode_steps=None,  # the env truncates itself after episode_steps
                kwargs=dict(kwargs),
            )


register()
