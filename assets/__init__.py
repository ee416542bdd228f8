"""MJCF assets of quadsim (installed as ``quadsim.assets``): ``quadcopter.xml``, filled by
:mod:`quadsim.physics.model`; the shipped policies, scenarios and campaigns (the benchmark's among them).

The shipped policies' SHA-256 digests are kept beside them, in ``policies/sha256.json`` (:data:`POLICY_DIGESTS`):
:func:`shipped_policy`, :func:`rotor_fault_policy`, :func:`crazyflie_hover_policy` and
:func:`quadsim.agents.ddpg.load_policy` check a file against
it before it is loaded (a policy archive unpickles objects when it loads: BENCHMARK.md, "Submissions are code").
"""

import hashlib as _hashlib
import json as _json
from importlib import resources as _resources
from pathlib import Path as _Path

__all__ = [
    "POLICY_DIGESTS",
    "PolicyDigestError",
    "check_policy_digest",
    "crazyflie_hover_policy",
    "rotor_fault_policy",
    "shipped_policy",
]

#: The file beside a folder of policies that lists their SHA-256 digests: ``{"NAME.zip": "hex digest", ...}``.
POLICY_DIGESTS = "sha256.json"


class PolicyDigestError(ValueError):
    """A policy file is not the one its folder's digest list names (modified, truncated or replaced)."""


def check_policy_digest(path: str | _Path) -> str | None:
    """Check a policy file against the :data:`POLICY_DIGESTS` list beside it; return the listed digest.

    Returns None where no list lies beside the file or the list does not name it (a policy of the user's own).

    Raises
    ------
    PolicyDigestError
        If the list names the file with another digest than its content's, or the list is unreadable; the message
        names the file, both digests and the list.
    """
    path = _Path(path)
    listing = path.parent / POLICY_DIGESTS
    if not listing.is_file():
        return None
    try:
        digests = _json.loads(listing.read_text())
        expected = digests.get(path.name) if isinstance(digests, dict) else None
    except (OSError, ValueError) as exc:
        raise PolicyDigestError(f"{listing}: not a readable list of policy digests ({exc})") from None
    if expected is None:
        return None
    actual = _hashlib.sha256(path.read_bytes()).hexdigest()
    if actual != expected:
        raise PolicyDigestError(
            f"policy file {path} has SHA-256 {actual}, but {listing} lists {expected}: it is not the file that was "
            "shipped (modified, truncated or replaced); reinstall quadsim, or restore the file from the repository"
        )
    return expected


def _checked(path: _Path) -> _Path:
    if path.is_file():
        check_policy_digest(path)
    return path


def shipped_policy(algo: str = "ddpg") -> _Path:
    """Path of a shipped yaw policy, ``quadsim/assets/policies/psi_{algo}.zip`` (see the ``.json`` beside it); the
    file exists for the algorithms this installation ships (ddpg always). An existing file is checked against its
    listed digest first (:func:`check_policy_digest`; PolicyDigestError if it differs)."""
    return _checked(_Path(str(_resources.files(__name__).joinpath("policies", f"psi_{algo}.zip"))))


def rotor_fault_policy() -> _Path:
    """Path of the shipped PPO policy of ``QuadFaultRotors-v0`` (rotor thrusts, a rotor losing effectiveness),
    ``quadsim/assets/policies/rotors_ppo.zip`` (its training config and evaluation in the ``.json`` beside it),
    checked against its listed digest first (:func:`check_policy_digest`)."""
    return _checked(_Path(str(_resources.files(__name__).joinpath("policies", "rotors_ppo.zip"))))


def crazyflie_hover_policy() -> _Path:
    """Path of the shipped PPO policy of ``QuadFaultHover-v0`` flying the Crazyflie 2.x (``airframe="crazyflie2x"``:
    collective thrust and body rates, to and at a point within 0.5 m), ``quadsim/assets/policies/hover_cf2x_ppo.zip``
    (its training config, airframe and evaluation in the ``.json`` beside it), checked against its listed digest
    first (:func:`check_policy_digest`)."""
    return _checked(_Path(str(_resources.files(__name__).joinpath("policies", "hover_cf2x_ppo.zip"))))
