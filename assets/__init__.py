"""MJCF assets of quadsim (installed as ``quadsim.assets``): ``quadcopter.xml``, filled by
:mod:`quadsim.physics.model`."""

from importlib import resources as _resources
from pathlib import Path as _Path


def shipped_policy() -> _Path:
    """Path of the shipped yaw policy, ``quadsim/assets/policies/psi_ddpg.zip`` (see ``psi_ddpg.json`` beside it)."""
    return _Path(str(_resources.files(__name__).joinpath("policies", "psi_ddpg.zip")))
