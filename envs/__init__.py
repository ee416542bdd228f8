"""Gymnasium environments of quadsim (installed as ``quadsim.envs``).

Importing :mod:`quadsim` registers ``QuadFault-v0``; ``gymnasium.make("quadsim:QuadFault-v0", **kwargs)`` imports
quadsim and makes it in one call. Keyword arguments are those of :class:`quadsim.envs.quad_fault.QuadFaultEnv`.
``gymnasium.make_vec("quadsim:QuadFault-v0", num_envs=N, vectorization_mode="vector_entry_point")`` makes the
native vector env of N envs in one batch (:mod:`quadsim.envs.quad_fault_vector`); :mod:`quadsim.envs.sb3_vec_env`
has the same batch as an SB3 VecEnv.
"""

from __future__ import annotations

import gymnasium

ENV_ID = "QuadFault-v0"


def register() -> None:
    """Register ``QuadFault-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="quadsim.envs.quad_fault:QuadFaultEnv",
            vector_entry_point="quadsim.envs.quad_fault_vector:QuadFaultVectorEnv",
            max_episode_steps=None,  # the env truncates itself after episode_steps
        )


register()
