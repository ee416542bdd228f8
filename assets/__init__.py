"""MJCF assets of quadsim (installed as ``quadsim.assets``): ``quadcopter.xml``, filled by
:mod:`quadsim.physics.model`; the shipped policies, scenarios and campaigns (the benchmark's among them)."""

from importlib import resources as _resources
from pathlib import Path as _Path


def shipped_policy(algo: str = "ddpg") -> _Path:
    """Path of a shipped yaw policy, ``quadsim/assets/policies/psi_{algo}.zip`` (see the ``.json`` beside it); the
    file exists for the algorithms this installation ships (ddpg always)."""
    return _Path(str(_resources.files(__name__).joinpath("policies", f"psi_{algo}.zip")))


def rotor_fault_policy() -> _Path:
    """Path of the shipped PPO policy of ``QuadFaultRotors-v0`` (rotor thrusts, a rotor losing effectiveness),
    ``quadsim/assets/policies/rotors_ppo.zip`` (its training config and evaluation in the ``.json`` beside it)."""
    return _Path(str(_resources.files(__name__).joinpath("policies", "rotors_ppo.zip")))
