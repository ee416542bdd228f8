"""Scenario files (TOML): everything one closed-loop run needs, validated with the path of every bad key.

Layout (every table and key optional; unknown keys are errors)::

    name = "paper-1"
    description = "..."
    seed = 0

    [vehicle]
    preset = "paper"                 # or "luukkonen"
    overrides = { Ax = 0.25 }        # any QuadParams field
    # or any airframe (SimulationConfig.airframe), in place of preset and overrides:
    # airframe = "crazyflie2x"       # a preset (quadsim.physics.airframe.AIRFRAME_PRESETS), a .toml file (relative
    #                                # to this file's folder) or a table of its fields ({ preset = "firefly", ... })
    # motor_lag = false              # ideal motors (default: the airframe's own lag)
    # reallocate = "oracle"          # reallocate the rotors after a rotor_off fault (default: never)

    [timing]
    duration = 100.0                 # s
    physics_dt = 0.01                # s (default: quadsim.physics.model.DEFAULT_PHYSICS_DT)
    control_dt = 0.01                # s

    [reference]                      # constant set-point [z (m), phi, theta, psi (rad)] ...
    z = 1.0
    psi = 0.0
    steps = [{ t = 30.0, psi = 0.5 }]   # ... and piecewise-constant changes from time t (s)

    [faults]
    preset = "paper-1"               # or a list of fault specs (quadsim.faults.FaultSpec fields):
    list = [{ target = "T", kind = "bias_gain", onset = 50.0, alpha = 0.5, beta = 2.0 }]
    time_shift = 0.0                 # s added to the preset's onsets

    [disturbances]
    wind = { kind = "constant", velocity = [1.0, 0.0, 0.0] }   # quadsim.simulation.disturbances.wind_from_config
    sensor_noise_std = "default"     # or [z, phi, theta, psi] (m, rad); default none

    [controller]                     # per axis: "pid" (default), or on one axis a trained policy:
    psi = "ddpg:shipped"             # "ddpg:PATH.zip" (relative to the file) or the shipped yaw policy

    [sensors]                        # what the vehicle measures beyond [z, phi, theta, psi]:
    extra = ["x", "y", "psi_mag"]    # a position fix (x and y), a barometer (z_baro), a magnetometer (psi_mag)
    noise_std = { x = 0.02, y = 0.02, psi_mag = 0.01 }   # or "default" (m, rad; default none)

    [observer]
    enabled = true
    channels = ["T", "tau_phi"]      # default: every faulty actuator and sensor channel
    model = "full"                   # "paper" (8 states, the default) or "full" (12 states; needs x and y)
    method = "lqr"                   # gain design: "place" or "lqr" (default: place on paper, lqr on full)

    [ftc]
    enabled = true
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadsim.agents.pid import AXES
from quadsim.faults import Channel, ChannelGroup, FaultSchedule, FaultSpec, available_presets, preset
from quadsim.physics.airframe import AIRFRAME_PRESETS
from quadsim.physics.linear_model import MODELS
from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT
from quadsim.physics.params import QuadParams
from quadsim.simulation.disturbances import DEFAULT_AUX_NOISE_STD, DEFAULT_SENSOR_NOISE_STD, wind_from_config
from quadsim.simulation.loop import AUX_SENSORS, MAX_SUBSTEPS, PAPER_SENSORS, SimulationConfig
from quadsim.simulation.schema import check_keys, load_document, prefixed, shipped_documents

__all__ = ["Scenario", "available_scenarios", "load_scenario", "parse_scenario", "vehicle_airframe"]

_SCHEMA: dict[str, Any] = {
    "name": str,
    "description": str,
    "seed": int,
    "vehicle": {"preset": str, "overrides": dict, "airframe": object, "motor_lag": bool, "reallocate": str},
    "timing": {"duration": float, "physics_dt": float, "control_dt": float},
    "reference": {"z": float, "phi": float, "theta": float, "psi": float, "steps": list},
    "faults": {"preset": str, "list": list, "time_shift": float},
    "disturbances": {"wind": object, "sensor_noise_std": object},
    "controller": dict.fromkeys(AXES, str),
    "sensors": {"extra": list, "noise_std": object},
    "observer": {"enabled": bool, "channels": list, "model": str, "method": str},
    "ftc": {"enabled": bool},
}
_CONTROLLERS = ("pid", "ddpg:PATH", "ddpg:shipped")
_OBSERVER_METHODS = ("place", "lqr", "kalman")
#: Allowed [timing] values (s): a day of flight at most, a control period of at most 1 s, and at most
#: :data:`MAX_SUBSTEPS` physics steps per control period (a physics step far below the control period would make
#: one period cost minutes of wall time).
MAX_DURATION = 86_400.0
MAX_CONTROL_DT = 1.0


def _real(where: str, value: Any, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False) -> float:
    """A finite number in [lo, hi] (``(lo, hi]`` with ``lo_open``), else ValueError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value) or value < lo or value > hi or (lo_open and value == lo):
        bounds = [f"{'>' if lo_open else '>='} {lo:g}"] * math.isfinite(lo) + [f"<= {hi:g}"] * math.isfinite(hi)
        raise ValueError(
            f"{where}: must be a finite number{' ' if bounds else ''}{' and '.join(bounds)}, got {value!r}"
        )
    return float(value)


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario: the loop configuration, the set-point schedule and the fault schedule."""

    name: str
    description: str
    config: SimulationConfig
    reference_steps: tuple[tuple[float, np.ndarray], ...]  # (from time t (s), set-point [z, phi, theta, psi])
    policy_axis: str | None = None  # the axis a trained policy drives ([controller] axis = "ddpg:...")
    policy_path: str | None = None

    def make_controller(self):
        """The loop's controller: None (PID on every axis) or a policy on :attr:`policy_axis`, PID elsewhere."""
        if self.policy_axis is None:
            return None
        from quadsim.agents.ddpg import PolicyController

        return PolicyController.from_path(
            self.policy_path, axis=self.policy_axis, params=self.config.params, control_dt=self.config.control_dt
        )

    @property
    def faults(self) -> FaultSchedule:
        return self.config.faults or FaultSchedule(())

    def reference(self) -> Callable[[float], np.ndarray]:
        """The piecewise-constant set-point r(t)."""
        times = np.array([t for t, _ in self.reference_steps])
        values = [r for _, r in self.reference_steps]
        return lambda t: values[int(np.searchsorted(times, t + 1e-12, side="right")) - 1]


#: The scenario key of each SimulationConfig field, for the key path of its errors.
_KEY_OF_FIELD = {
    "duration": "timing.duration", "physics_dt": "timing.physics_dt", "control_dt": "timing.control_dt",
    "faults": "faults", "observer": "observer.enabled", "ftc": "ftc.enabled", "observer_channels": "observer.channels",
    "wind": "disturbances.wind", "sensor_noise_std": "disturbances.sensor_noise_std", "seed": "seed",
    "sensors": "sensors.extra", "aux_noise_std": "sensors.noise_std", "observer_model": "observer.model",
    "observer_method": "observer.method", "airframe": "vehicle.airframe", "motor_lag": "vehicle.motor_lag",
    "reallocate": "vehicle.reallocate", "params": "vehicle",
}  # fmt: skip


def _with_key_path(build: Callable[[], SimulationConfig]) -> SimulationConfig:
    """``build()``, a ValueError of SimulationConfig prefixed with the scenario key of the field it names."""
    try:
        return build()
    except ValueError as exc:
        found = re.search(r"SimulationConfig\.(\w+)", str(exc))
        key = _KEY_OF_FIELD.get(found.group(1), "scenario") if found else "scenario"
        raise ValueError(f"{key}: {exc}") from None


def vehicle_airframe(vehicle: Mapping[str, Any], base_dir: str | Path | None) -> str | dict | None:
    """``[vehicle] airframe``: None, a preset name, a TOML path (resolved against ``base_dir``) or a table of
    Airframe fields (SimulationConfig checks it); ValueError naming the key otherwise."""
    if "airframe" not in vehicle:
        return None
    value = vehicle["airframe"]
    clash = [f"vehicle.{k}" for k in ("preset", "overrides") if k in vehicle]
    if clash:
        raise ValueError(
            f"vehicle.airframe: not with {' and '.join(clash)} (the airframe is the vehicle); give one or the other"
        )
    if isinstance(value, Mapping):
        return dict(value)
    if not isinstance(value, str) or not value:
        raise ValueError(
            f"vehicle.airframe: expected a preset name {sorted(AIRFRAME_PRESETS)}, the path of a .toml file or a "
            f"table of Airframe fields, got {value!r}"
        )
    if value in AIRFRAME_PRESETS:
        return value
    path = Path(base_dir) / value if base_dir and not Path(value).is_absolute() else Path(value)
    if value.endswith(".toml") and not path.is_file():
        raise ValueError(f"vehicle.airframe: no airframe file {path}")
    return str(path)


def parse_scenario(data: Mapping[str, Any], *, name: str = "scenario", base_dir: str | Path | None = None) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML mapping; errors name the key path and what is allowed.

    ``base_dir`` resolves relative policy paths of ``[controller]`` (the scenario file's folder).
    """
    check_keys(data, _SCHEMA, "")
    vehicle = data.get("vehicle", {})
    airframe = vehicle_airframe(vehicle, base_dir)
    params = prefixed(
        "vehicle", lambda: QuadParams.preset(vehicle.get("preset", "paper"), **vehicle.get("overrides", {}))
    )
    timing = data.get("timing", {})
    control_dt = _real("timing.control_dt", timing.get("control_dt", 0.01), 0.0, MAX_CONTROL_DT, lo_open=True)
    # the upper bound and the whole multiple: SimulationConfig
    physics_dt = _real("timing.physics_dt", timing.get("physics_dt", DEFAULT_PHYSICS_DT), control_dt / MAX_SUBSTEPS)
    duration = _real("timing.duration", timing.get("duration", 10.0), 0.0, MAX_DURATION, lo_open=True)
    seed = data.get("seed", 0)
    if seed < 0:
        raise ValueError(f"seed: must be an integer >= 0, got {seed!r}")

    faults_table = data.get("faults", {})
    if "preset" in faults_table and "list" in faults_table:
        raise ValueError("faults: give either preset or list, not both")
    shift = _real("faults.time_shift", faults_table.get("time_shift", 0.0))
    schedule = None
    if "preset" in faults_table:
        name_ = faults_table["preset"]
        if name_ not in available_presets():
            raise ValueError(f"faults.preset: unknown preset {name_!r}; allowed: {list(available_presets())}")
        schedule = prefixed(f"faults.preset {name_!r} with faults.time_shift = {shift:g}",
                            lambda: preset(name_, time_shift=shift))  # fmt: skip
    elif "list" in faults_table:
        specs = []
        for i, item in enumerate(faults_table["list"]):
            where = f"faults.list[{i}]"
            if not isinstance(item, Mapping):
                raise ValueError(f"{where}: expected a table of FaultSpec fields")
            fields = dict(item)
            if "onset" in fields:
                fields["onset"] = _real(f"{where}.onset", fields["onset"]) + shift
            if fields.get("end") is not None:
                fields["end"] = _real(f"{where}.end", fields["end"]) + shift
            try:
                specs.append(FaultSpec(**fields))
            except TypeError as exc:
                raise ValueError(f"{where}: {exc}") from None
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
        schedule = prefixed("faults.list", lambda: FaultSchedule(specs, name=name))

    disturbances = data.get("disturbances", {})
    wind = wind_from_config(disturbances.get("wind"), dt=control_dt)
    noise = disturbances.get("sensor_noise_std", (0.0, 0.0, 0.0, 0.0))
    if noise == "default":
        noise = DEFAULT_SENSOR_NOISE_STD
    elif not isinstance(noise, list | tuple) or len(noise) != 4:
        raise ValueError(f"disturbances.sensor_noise_std: expected 'default' or 4 numbers >= 0 (m, rad), got {noise!r}")
    noise = [_real(f"disturbances.sensor_noise_std[{i}]", v, 0.0) for i, v in enumerate(noise)]

    policy_axis = policy_path = None
    for axis, controller in data.get("controller", {}).items():
        if controller == "pid":
            continue
        if not controller.startswith("ddpg:") or controller == "ddpg:":
            raise ValueError(f"controller.{axis}: unknown controller {controller!r}; allowed: {list(_CONTROLLERS)}")
        if policy_axis is not None:
            raise ValueError(f"controller.{axis}: a policy already drives {policy_axis}; one policy axis at most")
        target = controller[len("ddpg:") :]
        if target == "shipped":
            from quadsim.experiments.reproduction import default_policy

            shipped = default_policy()
            if shipped is None:
                raise ValueError(f"controller.{axis}: this installation ships no policy")
            target = str(shipped)
        else:
            target = str((Path(base_dir) / target) if base_dir and not Path(target).is_absolute() else target)
            if not Path(target).is_file():
                raise ValueError(f"controller.{axis}: no policy file {target}")
        policy_axis, policy_path = axis, target

    sensors_table = data.get("sensors", {})
    extra = sensors_table.get("extra", [])
    for i, name in enumerate(extra):
        if name not in AUX_SENSORS:
            raise ValueError(f"sensors.extra[{i}]: unknown sensor {name!r}; allowed: {list(AUX_SENSORS)}")
    aux_noise = sensors_table.get("noise_std", {})
    if aux_noise == "default":
        aux_noise = dict(zip(AUX_SENSORS, DEFAULT_AUX_NOISE_STD, strict=True))
    elif not isinstance(aux_noise, Mapping):
        raise ValueError(f"sensors.noise_std: expected 'default' or a table of {list(AUX_SENSORS)}, got {aux_noise!r}")
    check_keys(aux_noise, dict.fromkeys(AUX_SENSORS, float), "sensors.noise_std")
    observer = data.get("observer", {})
    if observer.get("model", "paper") not in MODELS:
        raise ValueError(f"observer.model: must be one of {list(MODELS)}, got {observer['model']!r}")
    if observer.get("method", "place") not in _OBSERVER_METHODS:
        raise ValueError(f"observer.method: must be one of {list(_OBSERVER_METHODS)}, got {observer['method']!r}")
    if data.get("ftc", {}).get("enabled", True) and not observer.get("enabled", True):
        raise ValueError("observer.enabled: false needs ftc.enabled = false too (FTC uses the observer's estimates)")
    channels = observer.get("channels")
    for i, channel in enumerate(channels or ()):
        allowed = [c.value for c in Channel if c.group is not ChannelGroup.ROTOR]
        if not isinstance(channel, str) or channel not in allowed:
            raise ValueError(f"observer.channels[{i}]: unknown fault channel {channel!r}; allowed: {allowed}")
    config = _with_key_path(
        lambda: SimulationConfig(
            **({"params": params} if airframe is None else {"airframe": airframe}),
            motor_lag=vehicle.get("motor_lag"),
            reallocate=vehicle.get("reallocate"),
            duration=duration,
            physics_dt=physics_dt,
            control_dt=control_dt,
            faults=schedule,
            observer=observer.get("enabled", True),
            ftc=data.get("ftc", {}).get("enabled", True),
            observer_channels=tuple(channels) if channels is not None else None,
            wind=wind,
            sensor_noise_std=tuple(float(x) for x in noise),
            seed=seed,
            sensors=PAPER_SENSORS + tuple(extra),
            aux_noise_std=tuple(float(aux_noise.get(name, 0.0)) for name in AUX_SENSORS),
            observer_model=observer.get("model", "paper"),
            observer_method=observer.get("method"),
        ),
    )

    if policy_axis is not None and not config.quad_path:
        raise ValueError(
            f"controller.{policy_axis}: a trained policy flies the paper's plus quad; vehicle.airframe "
            f"{config.vehicle_name!r} is not one (fly it with pid)"
        )
    ref_table = data.get("reference", {})
    base = np.array(
        [_real(f"reference.{a}", ref_table.get(a, HOVER_HEIGHT if a == "z" else 0.0)) for a in AXES], dtype=float
    )
    steps = [(0.0, base)]
    for i, step in enumerate(ref_table.get("steps", [])):
        where = f"reference.steps[{i}]"
        if not isinstance(step, Mapping) or "t" not in step:
            raise ValueError(f"{where}: expected a table with t (s) and some of {list(AXES)}")
        check_keys(step, {"t": float, **dict.fromkeys(AXES, float)}, where)
        for key, value in step.items():
            _real(f"{where}.{key}", value)
        if step["t"] <= steps[-1][0]:
            raise ValueError(f"{where}.t: times must increase (after {steps[-1][0]:g} s), got {step['t']!r}")
        value = steps[-1][1].copy()
        for j, axis in enumerate(AXES):
            if axis in step:
                value[j] = float(step[axis])
        steps.append((float(step["t"]), value))
    return Scenario(
        name=data.get("name", name), description=data.get("description", ""), config=config,
        reference_steps=tuple(steps), policy_axis=policy_axis, policy_path=policy_path,
    )  # fmt: skip


def load_scenario(source: str | Path) -> Scenario:
    """A scenario from a TOML file, or a built-in one by name (:func:`available_scenarios`)."""
    return load_document(
        source, "scenarios", "scenario", lambda data, name, base: parse_scenario(data, name=name, base_dir=base)
    )


def available_scenarios() -> tuple[str, ...]:
    """Names of the scenarios shipped in ``quadsim/assets/scenarios``."""
    return shipped_documents("scenarios")
