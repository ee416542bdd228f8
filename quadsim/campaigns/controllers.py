"""The controllers a campaign compares: PID, PID with the PI observer (and FTC), trained policies, user factories.

A controller entry of a campaign file is a string ``BASE[+observer|+ftc]`` or a table::

    "pid"                    PID (AttitudeAltitudePID) with eq 27 on every axis, no observer
    "pid+observer"           the same, with the PI observer running (its estimates are scored, not used)
    "pid+ftc"                PID + PI observer + fault-tolerant compensation (the paper's loop)
    "ddpg:shipped+ftc"       a trained policy on psi (PID on the other axes): ALGO:PATH, ALGO in ddpg, td3, sac,
                             PATH a policy .zip (relative to the campaign file) or "shipped" (quadsim's own)
    "mypkg.control:make"     a user's factory, imported by its path: make(params=QuadParams, control_dt=s, n=N)
                             returns a quadsim.control.Controller for N vehicles
    { name = "tuned", controller = "mypkg.control:make", ftc = true, axis = "psi",
      observer_channels = ["T", "tau_phi", "tau_theta", "tau_psi"] }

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
from quadsim.control.protocols import Controller
from quadsim.faults import Channel, ChannelGroup
from quadsim.physics.params import QuadParams
from quadsim.simulation.schema import check_keys

__all__ = ["ALGOS", "DEFAULT_OBSERVER_CHANNELS", "ControllerSpec", "parse_controller"]

ALGOS = ("ddpg", "td3", "sac")
DEFAULT_OBSERVER_CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")
_TABLE = {
    "name": str, "controller": str, "observer": bool, "ftc": bool, "axis": str, "observer_channels": list,
}  # fmt: skip


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of a campaign: what drives the axes and whether the observer and FTC run."""

    name: str
    kind: str  # "pid", "policy" or "factory"
    observer: bool
    ftc: bool
    observer_channels: tuple[str, ...] = DEFAULT_OBSERVER_CHANNELS
    algo: str | None = None
    policy: str | None = None  # absolute path of the policy .zip
    factory: str | None = None  # "package.module:callable"
    axis: str = "psi"

    def fingerprint(self) -> dict[str, Any]:
        """What identifies the controller in a campaign's digest (the policy file by its content hash)."""
        out = dict(self.__dict__)
        if self.policy is not None:
            out["policy"] = hashlib.sha256(Path(self.policy).read_bytes()).hexdigest()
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

    def build(self, params: QuadParams, control_dt: float, n: int) -> Controller | None:
        """The controller for ``n`` vehicles designed with ``params`` (None: the loop's default PID)."""
        if self.kind == "pid":
            return None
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
        if not isinstance(controller, Controller):
            raise ValueError(
                f"controller {self.name!r}: {self.factory} returned {type(controller).__name__}, which lacks the "
                "Controller protocol (reset(ids=None), virtual_acceleration(reference, y))"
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
            raise ValueError("controller: required (pid, ALGO:PATH or package.module:factory)")
        table = dict(entry)
    elif isinstance(entry, str):
        base, _, suffix = entry.partition("+")
        if suffix not in ("", "observer", "ftc"):
            raise ValueError(f"unknown suffix +{suffix} in {entry!r}; allowed: +observer, +ftc")
        table = {"name": entry, "controller": base, "observer": bool(suffix), "ftc": suffix == "ftc"}
    else:
        raise ValueError(f"expected a string or a table, got {entry!r}")
    base = table["controller"]
    ftc = bool(table.get("ftc", False))
    observer = bool(table.get("observer", ftc))
    if ftc and not observer:
        raise ValueError("ftc = true needs observer = true: the compensation uses the observer's estimates")
    axis = table.get("axis", "psi")
    if axis not in AXES:
        raise ValueError(f"axis: must be one of {list(AXES)}, got {axis!r}")
    channels = tuple(table.get("observer_channels", DEFAULT_OBSERVER_CHANNELS))
    for c in channels:
        channel = Channel.parse(c, field_name="observer_channels")
        if channel.group is ChannelGroup.ROTOR:
            raise ValueError(f"observer_channels: the observer estimates actuator and sensor channels, got {c!r}")
    common = {"name": table.get("name", base), "observer": observer, "ftc": ftc, "observer_channels": channels}
    if base == "pid":
        return ControllerSpec(kind="pid", **common)
    head, sep, tail = base.partition(":")
    if not sep or not head or not tail:
        raise ValueError(
            f"unknown controller {base!r}; allowed: pid, ALGO:PATH ({', '.join(ALGOS)}), package.module:factory"
        )
    if head in ALGOS:
        if tail == "shipped":
            path = _shipped(head)
        else:
            p = Path(tail)
            path = str(p if p.is_absolute() or base_dir is None else Path(base_dir) / p)
            if not Path(path).is_file():
                raise ValueError(f"no policy file {path}")
        from quadsim.agents.ddpg import check_policy_archive
        from quadsim.assets import check_policy_digest

        check_policy_digest(path)  # a shipped policy that is not the shipped file fails here, naming it
        check_policy_archive(path)  # a truncated or foreign .zip fails here, naming the file, not in every run
        return ControllerSpec(kind="policy", algo=head, policy=path, axis=axis, **common)
    return ControllerSpec(kind="factory", factory=base, axis=axis, **common)
