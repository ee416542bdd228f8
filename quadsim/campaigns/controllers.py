"""The controllers a campaign compares: PID, PID with the PI observer (and FTC), trained policies, user factories.

A controller entry of a campaign file is a string ``BASE[+observer|+ftc]`` or a table::

    "pid"                    PID (AttitudeAltitudePID) with eq 27 on every axis, no observer
    "pid+observer"           the same, with the PI observer running (its estimates are scored, not used)
    "pid+ftc"                PID + PI observer + fault-tolerant compensation (the paper's loop)
    "ddpg:shipped+ftc"       a trained policy on psi (PID on the other axes): ALGO:PATH, ALGO in ddpg, td3, sac,
                             PATH a policy .zip (relative to the campaign file) or "shipped" (quadsim's own)
    "ppo:shipped@QuadFaultRotors-v0"
                             a policy of another registered env id (quadsim.envs.ENV_IDS): ALGO:PATH@ENV_ID, ALGO in
                             ppo, sac, td3, ddpg; it commands at its env's level (rotor thrusts, or thrust and body
                             rates) and sees the observation it was trained with
                             (quadsim.campaigns.policy_controller); "shipped": the policy quadsim ships for that
                             id and algorithm; without @ENV_ID, the env_id of the JSON beside the file
    "mypkg.control:make"     a user's factory, imported by its path: make(params=design, control_dt=s, n=N) returns
                             a controller for N vehicles at any command level: a quadsim.control.Controller (virtual
                             accelerations) or a quadsim.control.protocols.CommandController (its command_level:
                             thrust_rates or rotors)
    { name = "tuned", controller = "mypkg.control:make", ftc = true, axis = "psi",
      observer_channels = ["T", "tau_phi", "tau_theta", "tau_psi"], level = "rotors" }
    { name = "rotor-ppo", controller = "ppo:PATH.zip", env = "QuadFaultRotors-v0" }

``level`` (a factory's table) declares the factory's command level, checked when it is built; without it the level
is the built controller's. Every row of a campaign records the level its controller flew (``command_level``).

A policy of an env id flies with that env's observer and FTC unless the entry says otherwise (a suffix, or the
table's ``observer``/``ftc``): ``QuadFaultRotors-v0`` runs the observer (the policy sees its estimates) without
FTC (the policy is the fault tolerance).

The observer estimates the four actuator channels by default (``observer_channels``): the same design for every
run, whatever fault it flies, so that the observer is not told where the fault is.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadsim.agents.pid import AXES
from quadsim.control.protocols import COMMAND_LEVELS, CommandController, Controller, command_level
from quadsim.faults import Channel, ChannelGroup
from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams
from quadsim.simulation.isolation import ACTUATOR_CHANNELS
from quadsim.simulation.schema import check_keys

__all__ = ["ALGOS", "DEFAULT_OBSERVER_CHANNELS", "ENV_ALGOS", "ControllerSpec", "parse_controller"]

#: The algorithms of a QuadFault-v0 policy (one axis, :class:`quadsim.agents.ddpg.PolicyController`).
ALGOS = ("ddpg", "td3", "sac")
#: The algorithms of a policy of any registered env id (``ALGO:PATH@ENV_ID``).
ENV_ALGOS = ("ppo", "sac", "td3", "ddpg")
DEFAULT_OBSERVER_CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")
_TABLE = {
    "name": str, "controller": str, "observer": bool, "ftc": bool, "axis": str, "observer_channels": list,
    "env": str, "level": str, "reallocate": str,
}  # fmt: skip
#: A controller table's ``reallocate``: the allocation reconfigured around a lost rotor as part of the controller
#: (``SimulationConfig.reallocate``): "isolated", from the observer's isolation (FDI then reconfiguration), or "oracle",
#: from the fault schedule (for studies).
CONTROLLER_REALLOCATE = ("isolated", "oracle")
#: The env of the one-axis policies (quadsim.envs.ENV_ID).
_AXIS_ENV = "QuadFault-v0"


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of a campaign: what drives the axes and whether the observer and FTC run."""

    name: str
    kind: str  # "pid", "policy" (QuadFault-v0, one axis), "env_policy" (another env id) or "factory"
    observer: bool
    ftc: bool
    observer_channels: tuple[str, ...] = DEFAULT_OBSERVER_CHANNELS
    algo: str | None = None
    policy: str | None = None  # absolute path of the policy .zip
    factory: str | None = None  # "package.module:callable"
    axis: str = "psi"
    env: str | None = None  # the env id of an env_policy
    #: What it commands (quadsim.control.protocols.COMMAND_LEVELS); None: a factory's, known when it is built.
    command_level: str | None = "virtual_acceleration"
    #: The reallocation it flies with (CONTROLLER_REALLOCATE), None: the run's (the campaign's reallocate axis).
    reallocate: str | None = None

    def fingerprint(self) -> dict[str, Any]:
        """What identifies the controller in a campaign's digest (the policy file by its content hash). ``env`` and
        ``command_level`` enter where they are not the defaults of the one-axis controllers (None and
        ``virtual_acceleration``), so the digests of the campaigns before them stand."""
        out = dict(self.__dict__)
        if self.policy is not None:
            out["policy"] = hashlib.sha256(Path(self.policy).read_bytes()).hexdigest()
        if out["env"] is None:
            del out["env"]
        if out["command_level"] == "virtual_acceleration":
            del out["command_level"]
        if out["reallocate"] is None:
            del out["reallocate"]
        return out

    def scored_file(self) -> tuple[str, str] | None:
        """The file whose content is scored and its SHA-256 (hex digest): the policy ``.zip``, or the source file of
        a factory's module (the module's own file, not what it imports); None for the PID and for a module with no
        file. A module not imported yet is found by ``importlib.util.find_spec``, which does not run it but imports
        the packages above it (their ``__init__`` runs: a submission is code, BENCHMARK.md)."""
        if self.policy is not None:
            path: Path | None = Path(self.policy)
        elif self.factory is not None:
            path = _module_file(self.factory.partition(":")[0])
        else:
            path = None
        if path is None:
            return None
        return str(path), hashlib.sha256(path.read_bytes()).hexdigest()

    def build(self, params: QuadParams | Airframe, control_dt: float, n: int) -> Controller | CommandController | None:
        """The controller for ``n`` vehicles designed with ``params`` (the plus quad's QuadParams or the airframe;
        None: the loop's default PID); ValueError naming the controller if a factory's result has neither protocol
        or not its declared ``level``."""
        if self.kind == "pid":
            return None
        if self.kind == "env_policy":
            from quadsim.campaigns.policy_controller import EnvPolicyController, shared_env_policy

            model = shared_env_policy(self.policy, self.algo)
            try:
                return EnvPolicyController(model, env_id=self.env, design=params, control_dt=control_dt)
            except ValueError as exc:
                raise ValueError(f"controller {self.name!r}: {exc}") from None
        if self.kind == "policy":
            from quadsim.agents.ddpg import PolicyController, trained_axis_of, trained_observation_of

            model = _load_model(self.policy, self.algo)
            path = Path(self.policy)
            return PolicyController(
                model, axis=self.axis, params=params, control_dt=control_dt, trained_axis=trained_axis_of(path),
                observation=trained_observation_of(path),  # the observation it was trained with
            )  # fmt: skip
        module_name, _, attr = self.factory.partition(":")
        try:
            factory = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"controller {self.name!r}: cannot import {self.factory!r}: {exc}") from None
        controller = factory(params=params, control_dt=control_dt, n=n)
        if not isinstance(controller, (Controller, CommandController)):
            raise ValueError(
                f"controller {self.name!r}: {self.factory} returned {type(controller).__name__}, which lacks the "
                "Controller protocol (reset(ids=None), virtual_acceleration(reference, y)) and the CommandController "
                "protocol (command_level, reset(ids=None), command(reference, y); quadsim.control.protocols)"
            )
        try:
            level = command_level(controller)
        except ValueError as exc:
            raise ValueError(f"controller {self.name!r}: {exc}") from None
        if self.command_level is not None and level != self.command_level:
            raise ValueError(
                f"controller {self.name!r}: level {self.command_level!r} declared, but {self.factory} returned a "
                f"controller of command_level {level!r}"
            )
        return controller


def _module_file(name: str) -> Path | None:
    """The file of module ``name`` (imported or importable), None if it has none or cannot be found."""
    module = sys.modules.get(name)
    origin = getattr(module, "__file__", None)
    if origin is None:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError, AttributeError):
            return None
        origin = spec.origin if spec is not None and spec.has_location else None
    return Path(origin) if origin and Path(origin).is_file() else None


@functools.lru_cache(maxsize=8)
def _load_model(path: str, algo: str):
    """A policy loaded once per process (its ``predict`` keeps no state: the chunks of a worker share it)."""
    from quadsim.agents.ddpg import load_policy

    return load_policy(path, algo=algo)


def _shipped(algo: str) -> str:
    from quadsim.assets import shipped_policy

    path = shipped_policy(algo)
    if not path.is_file():
        raise ValueError(f"this installation ships no {algo} policy ({path.name}); give a path: {algo}:PATH.zip")
    return str(path)


def parse_controller(entry: str | Mapping[str, Any], *, base_dir: str | Path | None = None) -> ControllerSpec:
    """A :class:`ControllerSpec` from a campaign entry (module docstring); ValueError names what is wrong.

    A policy file is checked here, before any run flies: against the digest list beside it where there is one
    (the shipped policies; :func:`quadsim.assets.check_policy_digest`: a file that is not the listed one raises
    :class:`~quadsim.assets.PolicyDigestError`), and as an archive
    (:func:`quadsim.agents.ddpg.check_policy_archive`: a truncated or foreign ``.zip`` raises
    :class:`~quadsim.agents.ddpg.PolicyLoadError`); both are ValueErrors naming the file.
    """
    if isinstance(entry, Mapping):
        check_keys(entry, _TABLE, "", what="controller")
        if "controller" not in entry:
            raise ValueError("controller: required (pid, ALGO:PATH, ALGO:PATH@ENV_ID or package.module:factory)")
        table = dict(entry)
    elif isinstance(entry, str):
        base, _, suffix = entry.partition("+")
        if suffix not in ("", "observer", "ftc"):
            raise ValueError(f"unknown suffix +{suffix} in {entry!r}; allowed: +observer, +ftc")
        table = {"name": entry, "controller": base}
        if suffix:  # without one, a policy of an env id flies with its env's observer and FTC
            table.update(observer=True, ftc=suffix == "ftc")
    else:
        raise ValueError(f"expected a string or a table, got {entry!r}")
    base = table["controller"]
    axis = table.get("axis", "psi")
    if axis not in AXES:
        raise ValueError(f"axis: must be one of {list(AXES)}, got {axis!r}")
    channels = tuple(table.get("observer_channels", DEFAULT_OBSERVER_CHANNELS))
    for c in channels:
        channel = Channel.parse(c, field_name="observer_channels")
        if channel.group is ChannelGroup.ROTOR:
            raise ValueError(f"observer_channels: the observer estimates actuator and sensor channels, got {c!r}")
    head, sep, tail = base.partition(":")
    env = table.get("env")
    if sep and head not in ENV_ALGOS and ("@" in tail or env is not None):  # a factory's attribute has no @
        raise ValueError(f"algo: {head!r} of {base!r} is not one of {list(ENV_ALGOS)}")
    if sep and head in ENV_ALGOS and "@" in tail:
        if env is not None:
            raise ValueError(f"env: given twice, as {env!r} and in controller {base!r}; give one")
        tail, _, env = tail.rpartition("@")
    level = table.get("level")
    if level is not None:
        if level not in COMMAND_LEVELS:
            raise ValueError(f"level: must be one of {list(COMMAND_LEVELS)}, got {level!r}")
        if base == "pid" or (sep and head in ENV_ALGOS):
            raise ValueError("level: declares a factory's command level; a policy's is its env's, the PID's is "
                             "virtual_acceleration")  # fmt: skip
    if env is not None and not (sep and head in ENV_ALGOS):
        raise ValueError(
            f"env: names the env id of a policy (ALGO:PATH, ALGO in {', '.join(ENV_ALGOS)}), not of {base!r}"
        )
    defaults = {"observer": False, "ftc": False}
    policy_env = None
    if sep and head in ENV_ALGOS and tail:
        policy_env = _policy_env(head, tail, env, base_dir)
        if policy_env[0] != _AXIS_ENV:
            from quadsim.campaigns.policy_controller import env_settings

            settings = env_settings(policy_env[0])
            defaults = {"observer": bool(settings["observer"]), "ftc": bool(settings["ftc"])}
    ftc = bool(table.get("ftc", defaults["ftc"]))
    observer = bool(table.get("observer", ftc or defaults["observer"]))
    if ftc and not observer:
        raise ValueError("ftc = true needs observer = true: the compensation uses the observer's estimates")
    reallocate = table.get("reallocate")
    if reallocate is not None and reallocate not in CONTROLLER_REALLOCATE:
        raise ValueError(f"reallocate: must be one of {list(CONTROLLER_REALLOCATE)}, got {reallocate!r}")
    if reallocate == "isolated" and not (observer and set(ACTUATOR_CHANNELS) <= set(channels)):
        raise ValueError(
            "reallocate = 'isolated' takes the rotor the observer's estimate isolates: it needs observer = true on "
            f"the four actuator channels {list(ACTUATOR_CHANNELS)} (observer_channels)"
        )
    common = {"name": table.get("name", base), "observer": observer, "ftc": ftc, "observer_channels": channels,
              "reallocate": reallocate}  # fmt: skip
    if base == "pid":
        return ControllerSpec(kind="pid", **common)
    if not sep or not head or not tail:
        raise ValueError(
            f"unknown controller {base!r}; allowed: pid, ALGO:PATH ({', '.join(ALGOS)}), ALGO:PATH@ENV_ID "
            f"({', '.join(ENV_ALGOS)}), package.module:factory"
        )
    if policy_env is not None:
        env_id, path = policy_env
        from quadsim.agents.ddpg import check_policy_archive
        from quadsim.assets import check_policy_digest

        check_policy_digest(path)  # a shipped policy that is not the shipped file fails here, naming it
        check_policy_archive(path)  # a truncated or foreign .zip fails here, naming the file, not in every run
        if env_id == _AXIS_ENV:
            return ControllerSpec(kind="policy", algo=head, policy=path, axis=axis, **common)
        from quadsim.campaigns.policy_controller import level_of

        return ControllerSpec(kind="env_policy", algo=head, policy=path, env=env_id, command_level=level_of(env_id),
                              **common)  # fmt: skip
    return ControllerSpec(kind="factory", factory=base, axis=axis, command_level=level, **common)


def _policy_env(algo: str, tail: str, env: str | None, base_dir: str | Path | None) -> tuple[str, str]:
    """(env id, policy path) of a policy entry ``ALGO:PATH`` (``PATH`` "shipped" or a file) trained on ``env``
    (None: the env_id of the JSON beside the file, else QuadFault-v0 for ddpg, td3 and sac); ValueError naming the
    field and the allowed values."""
    from quadsim.campaigns.policy_controller import shipped_env_policy, trained_env_of
    from quadsim.envs import ENV_IDS

    if env is not None and env not in ENV_IDS:
        raise ValueError(f"env: must be one of {list(ENV_IDS)}, got {env!r}")
    if tail == "shipped":
        if env is None:
            if algo not in ALGOS:
                raise ValueError(f"{algo}:shipped: name the env id, {algo}:shipped@ENV_ID (one of {list(ENV_IDS)})")
            env = _AXIS_ENV
        if env == _AXIS_ENV:
            if algo not in ALGOS:
                raise ValueError(f"a policy of {_AXIS_ENV} is one of {list(ALGOS)}, got {algo!r}")
            return env, _shipped(algo)
        return env, shipped_env_policy(algo, env)
    p = Path(tail)
    path = str(p if p.is_absolute() or base_dir is None else Path(base_dir) / p)
    if not Path(path).is_file():
        raise ValueError(f"no policy file {path}")
    if env is None:
        env = trained_env_of(path)
        if env is None:
            if algo not in ALGOS:
                raise ValueError(
                    f"{algo}:{tail}: name the env id the policy was trained on, {algo}:PATH@ENV_ID or the table's "
                    f"env (one of {list(ENV_IDS)}); its folder holds no JSON naming one"
                )
            env = _AXIS_ENV
        elif env not in ENV_IDS:
            raise ValueError(f"{path}: the JSON beside it names env_id {env!r}, not one of {list(ENV_IDS)}")
    if env == _AXIS_ENV and algo not in ALGOS:
        raise ValueError(f"a policy of {_AXIS_ENV} is one of {list(ALGOS)}, got {algo!r}")
    return env, path
