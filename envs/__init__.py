"""Gymnasium environments of quadsim (installed as ``quadsim.envs``).

Importing :mod:`quadsim` registers ``QuadFault-v0``; ``gymnasium.make("quadsim:QuadFault-v0", **kwargs)`` imports
quadsim and makes it in one call. Keyword arguments are those of :class:`quadsim.envs.quad_fault.QuadFaultEnv`.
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
            max_episode_steps=None,  # the env truncates itself after episode_steps
        )


register()
