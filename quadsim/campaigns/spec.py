"""Campaign files (TOML): axes over faults, vehicles, wind, noise, controllers and seeds, expanded to runs.

Layout (unknown keys are errors, which name their key path)::

    name = "rotor-loss"              # required
    version = "1"
    description = "..."
    controllers = ["pid", "pid+ftc", "ddpg:shipped+ftc", "mypkg.ctrl:make"]   # see ControllerSpec
    chunk_size = 64                  # runs per batch (one mujoco.batch each)

    [flight]
    duration = 20.0                  # s
    control_dt = 0.01                # s
    physics_dt = 0.01                # s
    fly_away = 50.0                  # m from the start along any world axis (a box: the loop's test), 0: no limit
    preset = "paper"                 # the nominal vehicle (QuadParams.preset), overrides = { ... }
    reference = { z = 1.0, psi = 0.0 }
    # or any airframe, in place of preset and overrides (as a scenario's [vehicle] airframe):
    # airframe = "crazyflie2x"       # a preset (AIRFRAME_PRESETS), a .toml file (relative to the campaign file's
    #                                # folder) or a table of its fields ({ preset = "firefly", mass = 1.6 })
    # motor_lag = false              # ideal motors (default: the airframe's own lag; needs an airframe)
    # reallocate = "oracle"          # reallocate the rotors after a rotor_off fault (default "none"; "isolated":
    #                                # once the observer's estimate isolates the rotor)

    [sampling]
    method = "latin_hypercube"       # or "uniform": how {low, high} ranges are drawn
    seed = 0

    [metrics]
    band = { z = 0.1, phi = 0.05, theta = 0.05, psi = 0.05 }   # recovery band (m, rad)
    recovery_hold = 1.0              # s: back in the band and staying there to the end, for at least this long
    detection = { T = 0.4, tau_phi = 0.03, ... }               # detection thresholds (channel units) on ...
    detection_window = 0.2           # s: ... the trailing mean of |f_hat| over this window
    settle = 2.0                     # s after the onset before the fault-estimation error is measured

    [axes]                           # crossed with everything below
    seed = [0, 1, 2]
    airframe = ["firefly", "firefly_ppnnpn"]   # airframes (each as flight.airframe takes one), not with it
    reallocate = ["none", "oracle"]  # with and without reallocation
    "vehicle.mass" = { low = -0.1, high = 0.1 }   # a range: sampled, `samples` points
    samples = 8

    [[faults]]                       # one block per fault family; its lists are crossed, its ranges sampled
    name = "rotor-loss"
    kind = "loss_of_effectiveness"   # any quadsim.faults.FaultKind, or "none" (a healthy flight)
    target = ["rotor1", "rotor2", "rotor3", "rotor4"]
    magnitude = [0.1, 0.5, 0.9]      # the kind's main parameter (MAGNITUDE_OF), or the one `magnitude_is` names
    onset = [5.0, 10.0]              # s
    duration = 5.0                   # s the fault lasts (omitted: to the end of the flight)
    alpha = 1.0                      # any other FaultSpec field, a number, a list or a range
    airframe = ["firefly"]           # fly this block on these airframes of the campaign only (default: on all)

Axes of ``[axes]`` (fractions are relative perturbations of the flown vehicle, +-50 % at most; the controllers
and the observer keep the nominal design): ``seed``, ``duration`` (s), ``vehicle.mass``, ``vehicle.inertia``
(Ixx, Iyy, Izz), ``vehicle.drag`` (Ax, Ay, Az, Ar), ``vehicle.k`` (lift constant), ``wind.speed`` (m/s, constant,
horizontal), ``wind.direction`` (deg from +x), ``wind.turbulence`` (Dryden W20 at 6 m, m/s),
``noise.attitude`` (sensor noise on phi, theta, psi, times their
:data:`~quadsim.simulation.disturbances.DEFAULT_SENSOR_NOISE_STD`), ``noise.z`` (altitude sensor noise, m; default 0:
the z PID differentiates its measurement, and the default 3 cm saturates the thrust, REPRODUCTION.md).

Vehicles: ``[flight] airframe`` (or the ``airframe`` axis) flies any :class:`~quadsim.physics.airframe.Airframe`
(``SimulationConfig.airframe``) in place of the plus quad of ``preset``; its PID is designed on the airframe's rigid
body and its rotors are allocated (:mod:`quadsim.simulation.loop`). ``reallocate`` (``"none"``, ``"oracle"`` or
``"isolated"``, :data:`~quadsim.simulation.loop.REALLOCATE`) and ``motor_lag`` are the loop's. A campaign that sets
any of them has the columns ``airframe`` (the airframe's name; "" for the plus quad of ``preset``), ``motor_lag``
(whether the flown motors lag) and ``reallocate`` in its table and its run ids; one that sets none has neither, and
the run ids it had.
The ``vehicle.*`` axes perturb the plus quad's plant only (``plant_params``). On an airframe fly the PID's
controllers (``pid``, ``pid+observer``, ``pid+ftc``) and factories, which are built on the runs' design
(``SimulationConfig.design``: the airframe, or ``QuadParams`` for the plus quad: ``make(params=Airframe, ...)``),
not policies (designed on QuadParams). A ``[[faults]]`` block with ``airframe`` (a name or a list of names of the
campaign's airframes) flies on those airframes only: a hexacopter's rotors 5 and 6, or magnitudes in N and N m
scaled to each vehicle.

Expansion: for each controller, for each airframe, for each ``reallocate``, for each fault case (blocks in order,
each the grid of its lists times its sampled points; a block's ``airframe`` skips the others), for each point of
``[axes]``: one :class:`Run`, whose id is the hash of its parameters, so that the same file always gives the same
runs, in the same order. Two identical runs
are an error.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadsim.campaigns.controllers import ControllerSpec, parse_controller
from quadsim.faults import Channel, ChannelGroup, FaultKind, FaultSchedule, FaultSpec
from quadsim.physics.airframe import Airframe
from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT
from quadsim.physics.params import QuadParams
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD, wind_from_config
from quadsim.simulation.isolation import DEFAULT_THRESHOLDS
from quadsim.simulation.loop import FLY_AWAY, REALLOCATE, SimulationConfig
from quadsim.simulation.scenario import vehicle_airframe
from quadsim.simulation.schema import check_keys, load_document, prefixed, shipped_documents

__all__ = [
    "AXES",
    "MAGNITUDE_OF",
    "REALLOCATE_CHOICES",
    "VEHICLE_COLUMNS",
    "CampaignSpec",
    "MetricSettings",
    "Run",
    "available_campaigns",
    "load_campaign",
    "parse_campaign",
]

#: The axes of ``[axes]``: name -> (column of the result table, default, allowed range (lo, hi), unit); the default
#: duration (NaN here) is the flight's.
AXES: dict[str, tuple[str, float, tuple[float, float], str]] = {
    "seed": ("seed", 0, (0, 2**31 - 1), ""),
    "duration": ("duration", math.nan, (0.01, 3600.0), "s"),
    "vehicle.mass": ("vehicle_mass", 0.0, (-0.5, 0.5), "fraction"),
    "vehicle.inertia": ("vehicle_inertia", 0.0, (-0.5, 0.5), "fraction"),
    "vehicle.drag": ("vehicle_drag", 0.0, (-0.5, 0.5), "fraction"),
    "vehicle.k": ("vehicle_k", 0.0, (-0.5, 0.5), "fraction"),
    "wind.speed": ("wind_speed", 0.0, (0.0, 30.0), "m/s"),
    "wind.direction": ("wind_direction", 0.0, (-360.0, 360.0), "deg"),
    "wind.turbulence": ("wind_turbulence", 0.0, (0.0, 30.0), "m/s"),
    "noise.attitude": ("noise_attitude", 0.0, (0.0, 100.0), "x default"),
    "noise.z": ("noise_z", 0.0, (0.0, 10.0), "m"),
}
#: The FaultSpec field a block's ``magnitude`` sets by default, per kind ("loss": effectiveness = 1 - magnitude).
MAGNITUDE_OF = {
    "bias_gain": "beta", "intermittent": "beta", "stuck": "value", "drift": "rate", "noise": "sigma",
    "loss_of_effectiveness": "loss", "rotor_off": None, "delay": "delay", "none": None,
}  # fmt: skip
_FAULT_PARAMS = ("alpha", "beta", "value", "rate", "sigma", "period", "duty", "effectiveness", "delay")
_VALUE = object  # a number, a list of numbers or a {low, high} range: checked by _values
_SCHEMA: dict[str, Any] = {
    "name": str,
    "version": str,
    "description": str,
    "controllers": list,
    "chunk_size": int,
    "flight": {
        "duration": float, "control_dt": float, "physics_dt": float, "fly_away": float, "preset": str,
        "overrides": dict, "reference": {"z": float, "phi": float, "theta": float, "psi": float},
        "airframe": object, "motor_lag": bool, "reallocate": str,
    },
    "sampling": {"method": str, "seed": int},
    "metrics": {
        "band": {"z": float, "phi": float, "theta": float, "psi": float}, "recovery_hold": float,
        "detection": dict, "detection_window": float, "settle": float,
    },
    "axes": {**dict.fromkeys(AXES, _VALUE), "samples": int, "airframe": object, "reallocate": object},
    "faults": list,
}  # fmt: skip
_BLOCK_SCHEMA: dict[str, Any] = {
    "name": str, "kind": str, "target": object, "magnitude": _VALUE, "magnitude_is": str, "onset": _VALUE,
    "duration": _VALUE, "samples": int, **dict.fromkeys(_FAULT_PARAMS, _VALUE),
}  # fmt: skip
_METHODS = ("latin_hypercube", "uniform")
#: Values of ``reallocate`` in a campaign file: the loop's :data:`~quadsim.simulation.loop.REALLOCATE`, None as
#: ``"none"`` (TOML has no null).
REALLOCATE_CHOICES = tuple("none" if r is None else r for r in REALLOCATE)
#: The columns a campaign with airframes (or ``reallocate``) adds after ``ftc``: the airframe's name ("" for the plus
#: quad of ``[flight] preset``), whether its motors lag as flown, and the reallocation ("none", "oracle" or "isolated").
VEHICLE_COLUMNS = ("airframe", "motor_lag", "reallocate")
#: Most runs a campaign file may expand to (and points a grid or a sample may hold): a typo such as
#: ``samples = 100000000`` is an error, not an expansion that fills the memory.
MAX_RUNS = 1_000_000
#: Default detection thresholds on the trailing 0.2-s mean of |f_hat| (N, N m, m, rad): the isolator's
#: (:data:`quadsim.simulation.isolation.DEFAULT_THRESHOLDS`, where their measurement is).
DEFAULT_DETECTION = dict(DEFAULT_THRESHOLDS)
DEFAULT_BAND = {"z": 0.1, "phi": 0.05, "theta": 0.05, "psi": 0.05}


@dataclass(frozen=True)
class MetricSettings:
    """How runs are scored (:mod:`quadsim.campaigns.scoring`): the recovery band per output [z (m), angles (rad)] and
    the time (s) a flight must stay in it, to its end, to count as recovered; the detection thresholds per fault
    channel (channel units) on the trailing mean of |f_hat| over ``detection_window`` (s); and the settling
    allowance (s) before the fault-estimation error is measured."""

    band: tuple[float, float, float, float] = tuple(DEFAULT_BAND.values())
    recovery_hold: float = 1.0
    detection: tuple[tuple[str, float], ...] = tuple(DEFAULT_DETECTION.items())
    detection_window: float = 0.2
    settle: float = 2.0


@dataclass(frozen=True)
class Run:
    """One flight of a campaign: its parameters (:meth:`parameters`, the result table's leading columns)."""

    index: int
    run_id: str
    controller: str
    observer: bool  # whether the controller runs the PI observer, and FTC
    ftc: bool
    family: str
    fault: tuple[tuple[str, Any], ...]  # FaultSpec fields (empty: healthy), plus "magnitude"
    axes: tuple[tuple[str, float], ...]  # column -> value, every axis of AXES
    #: VEHICLE_COLUMNS -> value in a campaign with airframes or reallocation; empty otherwise (no such columns)
    vehicle: tuple[tuple[str, Any], ...] = ()

    @property
    def airframe(self) -> str:
        """The name of the airframe flown ("" for the plus quad of ``[flight] preset``)."""
        return dict(self.vehicle).get("airframe", "")

    @property
    def reallocate(self) -> str | None:
        """The loop's ``reallocate`` of this run (None: never)."""
        value = dict(self.vehicle).get("reallocate", "none")
        return None if value == "none" else value

    def parameters(self) -> dict[str, Any]:
        """Every parameter as a flat column: run_id, index, controller, observer, ftc, the vehicle's columns (only in
        a campaign with airframes or reallocation: :data:`VEHICLE_COLUMNS`), fault_* and the axes' columns."""
        fault = dict(self.fault)
        out: dict[str, Any] = {"run_id": self.run_id, "index": self.index, "controller": self.controller,
                               "observer": self.observer, "ftc": self.ftc, **dict(self.vehicle),
                               "fault_family": self.family}  # fmt: skip
        out["fault_kind"] = fault.get("kind", "none")
        out["fault_target"] = fault.get("target", "")
        for key in ("magnitude", "onset", "duration", *_FAULT_PARAMS):
            out[f"fault_{key}"] = float(fault.get(key, math.nan))
        out.update(self.axes)
        return out

    def fault_schedule(self) -> FaultSchedule:
        """The run's faults (empty for a healthy flight), seeded with the run's seed."""
        fault = dict(self.fault)
        seed = int(dict(self.axes)["seed"])
        if not fault:
            return FaultSchedule((), seed=seed, name="none")
        fields = {k: v for k, v in fault.items() if k not in ("magnitude", "duration")}
        if math.isfinite(fault.get("duration", math.inf)):
            fields["end"] = fault["onset"] + fault["duration"]
        return FaultSchedule([FaultSpec(**fields)], seed=seed, name=self.family)


@dataclass(frozen=True)
class CampaignSpec:
    """A parsed campaign file: settings, controllers and the expanded :attr:`runs` (module docstring)."""

    name: str
    version: str
    description: str
    controllers: tuple[ControllerSpec, ...]
    chunk_size: int
    params: QuadParams
    duration: float
    control_dt: float
    physics_dt: float
    fly_away: float | None
    reference: tuple[float, float, float, float]
    metrics: MetricSettings
    runs: tuple[Run, ...]
    digest: str  # sha256 of the document, the controllers (policies by content), the run ids and the metric settings
    airframes: tuple[Airframe, ...] = ()  # the airframes flown, in the file's order (none: the plus quad of params)
    motor_lag: bool | None = None  # [flight] motor_lag (SimulationConfig.motor_lag)

    def controller(self, name: str) -> ControllerSpec:
        """The controller called ``name``."""
        return next(c for c in self.controllers if c.name == name)

    def airframe(self, name: str) -> Airframe | None:
        """The airframe called ``name`` (None for "", the plus quad of :attr:`params`)."""
        return next((a for a in self.airframes if a.name == name), None) if name else None

    def config(self, run: Run) -> SimulationConfig:
        """The :class:`SimulationConfig` of ``run``: nominal design, perturbed plant (or its airframe), its faults,
        wind and noise."""
        a = dict(run.axes)
        p = self.params
        airframe = self.airframe(run.airframe)
        vehicle: dict[str, Any] = {"reallocate": run.reallocate}
        plant = p.replace(
            m=p.m * (1 + a["vehicle_mass"]),
            Ixx=p.Ixx * (1 + a["vehicle_inertia"]), Iyy=p.Iyy * (1 + a["vehicle_inertia"]),
            Izz=p.Izz * (1 + a["vehicle_inertia"]),
            Ax=p.Ax * (1 + a["vehicle_drag"]), Ay=p.Ay * (1 + a["vehicle_drag"]), Az=p.Az * (1 + a["vehicle_drag"]),
            Ar=p.Ar * (1 + a["vehicle_drag"]), k=p.k * (1 + a["vehicle_k"]),
        )  # fmt: skip
        winds = []
        if a["wind_speed"] > 0:
            heading = math.radians(a["wind_direction"])
            speed = a["wind_speed"]
            winds.append({"kind": "constant", "velocity": [speed * math.cos(heading), speed * math.sin(heading), 0]})
        if a["wind_turbulence"] > 0:
            winds.append({"kind": "dryden", "wind_speed_6m": a["wind_turbulence"], "altitude": HOVER_HEIGHT})
        controller = self.controller(run.controller)
        if controller.reallocate is not None:  # the controller's own reconfiguration, over the run's axis
            if run.reallocate not in (None, controller.reallocate):
                raise ValueError(
                    f"controller {controller.name!r} reallocates {controller.reallocate!r}; run {run.run_id} sets "
                    f"reallocate = {run.reallocate!r}: give one"
                )
            vehicle["reallocate"] = controller.reallocate
        if airframe is not None:
            vehicle.update(airframe=airframe, motor_lag=self.motor_lag)
        else:
            vehicle.update(params=p, plant_params=plant if plant != p else None)
        return SimulationConfig(
            **vehicle, duration=a["duration"], physics_dt=self.physics_dt,
            control_dt=self.control_dt, faults=run.fault_schedule(), observer=controller.observer,
            ftc=controller.ftc, observer_channels=controller.observer_channels if controller.observer else None,
            wind=wind_from_config(winds, dt=self.control_dt) if winds else None,
            sensor_noise_std=(a["noise_z"], *(a["noise_attitude"] * s for s in DEFAULT_SENSOR_NOISE_STD[1:])),
            seed=int(a["seed"]), fly_away=self.fly_away,
        )  # fmt: skip


# ---------------------------------------------------------------------- parsing
def _number(where: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where}: expected a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"{where}: must lie in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def _values(where: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> list[float] | tuple[float, float]:
    """A number or a list of numbers (a list: grid values) or a {low, high} table (a tuple: a sampled range)."""
    if isinstance(value, Mapping):
        check_keys(value, {"low": float, "high": float}, where)
        if set(value) != {"low", "high"}:
            raise ValueError(f"{where}: a range needs both low and high, got {sorted(value)}")
        low, high = _number(f"{where}.low", value["low"], lo, hi), _number(f"{where}.high", value["high"], lo, hi)
        if low > high:
            raise ValueError(f"{where}: low ({low:g}) must not exceed high ({high:g})")
        return (low, high)
    items = value if isinstance(value, list) else [value]
    if not items:
        raise ValueError(f"{where}: expected a number, a non-empty list of numbers or {{low, high}}, got []")
    return [_number(f"{where}[{i}]" if isinstance(value, list) else where, v, lo, hi) for i, v in enumerate(items)]


def _points(
    table: Mapping[str, list[float] | tuple[float, float]],
    samples: int | None,
    method: str,
    seed: list[int],
    where: str,
) -> list[dict[str, float]]:
    """Grid of the lists times ``samples`` points of the ranges (Latin hypercube or uniform, seeded)."""
    grid = {k: v for k, v in table.items() if isinstance(v, list)}
    ranges = {k: v for k, v in table.items() if isinstance(v, tuple)}
    if samples is not None and not 1 <= samples <= MAX_RUNS:
        raise ValueError(f"{where}.samples: must lie in [1, {MAX_RUNS}], got {samples!r}")
    if ranges and not samples:
        raise ValueError(f"{where}.samples: ranges {sorted(ranges)} need samples = N (>= 1) points")
    if samples and not ranges:
        raise ValueError(f"{where}.samples: given, but no axis is a {{low, high}} range")
    size = math.prod(len(v) for v in grid.values()) * (samples or 1)
    if size > MAX_RUNS:
        raise ValueError(f"{where}: the lists and samples give {size} points, more than {MAX_RUNS}")
    sampled: list[dict[str, float]] = [{}]
    if ranges:
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        if method == "latin_hypercube":
            from scipy.stats import qmc

            unit = qmc.LatinHypercube(d=len(ranges), rng=rng).random(samples)
        else:
            unit = rng.random((samples, len(ranges)))
        lows = np.array([lo for lo, _ in ranges.values()])
        highs = np.array([hi for _, hi in ranges.values()])
        values = lows + unit * (highs - lows)
        sampled = [dict(zip(ranges, row.tolist(), strict=True)) for row in values]
    keys = list(grid)
    return [
        {**dict(zip(keys, combo, strict=True)), **point}
        for combo in itertools.product(*(grid[k] for k in keys))
        for point in sampled
    ]


def _fault_cases(block: Mapping[str, Any], where: str, method: str, seed: int, position: int) -> list[tuple]:
    """(family, fault fields) of every case of one [[faults]] block."""
    check_keys(block, _BLOCK_SCHEMA, where)
    kind = block.get("kind")
    kinds = ["none", *(k.value for k in FaultKind)]
    if kind not in kinds:
        raise ValueError(
            f"{where}.kind: {'required' if kind is None else f'unknown fault kind {kind!r}'}; allowed: {kinds}"
        )
    family = block.get("name", kind)
    if kind == "none":
        extra = sorted(set(block) - {"name", "kind"})
        if extra:
            raise ValueError(f"{where}: a healthy block (kind = 'none') takes only name, got {extra}")
        return [(family, ())]
    targets = block.get("target")
    targets = targets if isinstance(targets, list) else [targets]
    if targets == [None] or not all(isinstance(t, str) for t in targets) or not targets:
        allowed = [c.value for c in Channel]
        raise ValueError(f"{where}.target: required, a channel name or a list of them; allowed: {allowed}")
    for i, t in enumerate(targets):
        prefixed(f"{where}.target[{i}]", lambda t=t: Channel.parse(t))
    magnitude_is = block.get("magnitude_is", MAGNITUDE_OF[kind])
    allowed = (*_FAULT_PARAMS, "loss")
    if magnitude_is is not None and magnitude_is not in allowed:
        raise ValueError(f"{where}.magnitude_is: unknown parameter {magnitude_is!r}; allowed: {list(allowed)}")
    if "magnitude" in block and magnitude_is is None:
        raise ValueError(f"{where}.magnitude: kind {kind!r} has no magnitude; set magnitude_is to a parameter")
    if "magnitude" in block and magnitude_is in block:
        raise ValueError(f"{where}: give magnitude or {magnitude_is}, not both (magnitude sets {magnitude_is})")
    axes: dict[str, Any] = {}
    for key in ("magnitude", "onset", "duration", *_FAULT_PARAMS):
        if key in block:
            lo = 0.0 if key in ("onset", "duration", "sigma", "delay", "effectiveness", "period") else -math.inf
            axes[key] = _values(f"{where}.{key}", block[key], lo=lo)
    axes.setdefault("onset", [0.0])
    points = _points(axes, block.get("samples"), method, [seed, 1, position], where)
    if len(targets) * len(points) > MAX_RUNS:
        raise ValueError(f"{where}: {len(targets)} targets x {len(points)} points is more than {MAX_RUNS} cases")
    cases = []
    for target in targets:
        for point in points:
            fault = {"target": target, "kind": kind, **point}
            magnitude = point.get("magnitude")
            if magnitude is not None:
                fault.pop("magnitude")
                if magnitude_is == "loss":
                    fault["effectiveness"] = 1.0 - magnitude
                else:
                    fault[magnitude_is] = magnitude
            elif magnitude_is == "loss":
                magnitude = 1.0 - point.get("effectiveness", 1.0)
            elif magnitude_is is not None:
                magnitude = point.get(magnitude_is, math.nan)
            else:
                magnitude = 1.0  # rotor_off: all or nothing
            fault["magnitude"] = magnitude
            fields = {k: v for k, v in fault.items() if k not in ("magnitude", "duration")}
            prefixed(where, lambda fields=fields: FaultSpec(**fields))  # every case is a valid fault
            cases.append((family, tuple(sorted(fault.items()))))
    return cases


def _airframe_of(where: str, value: Any, flight: Mapping[str, Any], base_dir: str | Path | None) -> Airframe:
    """The Airframe of a ``flight.airframe`` or ``axes.airframe[i]`` entry ``value``: a preset name, a TOML path
    (relative to ``base_dir``) or a table of Airframe fields, resolved as a scenario's ``[vehicle] airframe``
    (:mod:`quadsim.simulation.scenario`) and loaded as :class:`SimulationConfig` loads it; ValueError naming
    ``where`` (and ``flight.preset`` / ``flight.overrides``, which an airframe replaces) otherwise."""
    clash = {k: flight[k] for k in ("preset", "overrides") if k in flight}
    try:
        source = vehicle_airframe({"airframe": value, **clash}, base_dir)
    except ValueError as exc:  # the scenario's key paths, as this file's
        raise ValueError(str(exc).replace("vehicle.airframe", where).replace("vehicle.", "flight.")) from None
    return prefixed(where, lambda: SimulationConfig(airframe=source).airframe)


def _choice(where: str, value: Any) -> str:
    if value not in REALLOCATE_CHOICES:
        raise ValueError(f"{where}: unknown reallocation {value!r}; allowed: {list(REALLOCATE_CHOICES)}")
    return value


def _entries(where: str, value: Any) -> list[tuple[str, Any]]:
    """(key path, entry) of an axis of choices: one entry, or a non-empty list of them."""
    if not isinstance(value, list):
        return [(where, value)]
    if not value:
        raise ValueError(f"{where}: expected a value or a non-empty list of them, got []")
    return [(f"{where}[{i}]", v) for i, v in enumerate(value)]


def _vehicles(
    flight: Mapping[str, Any], axes_table: Mapping[str, Any], base_dir: str | Path | None
) -> tuple[list[Airframe | None], list[str], bool | None, bool]:
    """The airframes (None: the plus quad of ``[flight] preset``), the reallocations and ``motor_lag`` of a
    campaign, and whether it sets any of them (its runs then have :data:`VEHICLE_COLUMNS`)."""
    for key in ("airframe", "reallocate"):
        if key in flight and key in axes_table:
            raise ValueError(f"axes.{key}: not with flight.{key} (the axis gives the choices); give one or the other")
    airframes: list[Airframe | None] = [None]
    if "airframe" in flight:
        airframes = [_airframe_of("flight.airframe", flight["airframe"], flight, base_dir)]
    elif "airframe" in axes_table:
        entries = _entries("axes.airframe", axes_table["airframe"])
        airframes = [_airframe_of(where, value, flight, base_dir) for where, value in entries]
        seen: dict[str, str] = {}
        for (where, _), airframe in zip(entries, airframes, strict=True):
            if seen.setdefault(airframe.name, where) != where:
                raise ValueError(f"{where}: airframe {airframe.name!r} is already {seen[airframe.name]}'s")
    if "reallocate" in axes_table:
        reallocate = [_choice(where, v) for where, v in _entries("axes.reallocate", axes_table["reallocate"])]
        if len(set(reallocate)) != len(reallocate):
            raise ValueError(f"axes.reallocate: each choice once, got {reallocate}")
    else:
        reallocate = [_choice("flight.reallocate", flight.get("reallocate", "none"))]
    motor_lag = flight.get("motor_lag")
    if motor_lag is not None:
        if airframes == [None]:
            raise ValueError("flight.motor_lag: applies to an airframe; set flight.airframe or axes.airframe")
        for airframe in airframes:
            prefixed("flight.motor_lag", lambda a=airframe: SimulationConfig(airframe=a, motor_lag=motor_lag))
    if airframes != [None]:
        for name in sorted(set(axes_table) & set(AXES)):
            if name.startswith("vehicle."):
                raise ValueError(
                    f"axes.{name}: perturbs the plus quad of flight.preset (its plant_params), not an airframe; "
                    "remove it, or the airframe"
                )
    used = any(k in flight for k in ("airframe", "motor_lag", "reallocate")) or bool(
        {"airframe", "reallocate"} & set(axes_table)
    )
    return airframes, reallocate, motor_lag, used


def _check_rotors(cases: Sequence[tuple], airframes: Sequence[Airframe | None], where: str) -> None:
    """ValueError naming ``where`` for a rotor fault on a rotor an airframe of the campaign does not have."""
    for airframe in airframes:
        if airframe is None:  # the plus quad: its rotors are checked as before, by the loop
            continue
        for _, fault in cases:
            target = dict(fault).get("target")
            if target is None:
                continue
            channel = Channel.parse(target)
            if channel.group is ChannelGroup.ROTOR and channel.index >= airframe.n_rotors:
                raise ValueError(
                    f"{where}: {target!r} is not a rotor of airframe {airframe.name!r}; allowed rotors: "
                    f"rotor1..rotor{airframe.n_rotors}"
                )


def _block_airframes(
    block: Mapping[str, Any], airframes: Sequence[Airframe | None], where: str
) -> frozenset[str] | None:
    """The names of the airframes a ``[[faults]]`` block flies on (its ``airframe``: a name or a non-empty list of
    names of the campaign's airframes), None without the key (every airframe); ValueError naming ``where``."""
    if "airframe" not in block:
        return None
    names = [a.name for a in airframes if a is not None]
    if not names:
        raise ValueError(f"{where}: the campaign flies no airframe (set flight.airframe or axes.airframe)")
    chosen = []
    for key, value in _entries(where, block["airframe"]):
        if value not in names:
            raise ValueError(f"{key}: {value!r} is not an airframe of this campaign; allowed: {names}")
        chosen.append(value)
    return frozenset(chosen)


def _run_id(parameters: Mapping[str, Any]) -> str:
    text = json.dumps({k: v for k, v in parameters.items() if k not in ("run_id", "index")}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def parse_campaign(data: Mapping[str, Any], *, base_dir: str | Path | None = None) -> CampaignSpec:
    """Build a :class:`CampaignSpec` from a parsed TOML mapping; errors name the key path and what is allowed.

    ``base_dir`` resolves relative policy paths of ``controllers`` (the campaign file's folder).
    """
    check_keys(data, _SCHEMA, "", what="campaign")
    if "name" not in data:
        raise ValueError("name: required (the campaign's name)")
    flight = data.get("flight", {})
    params = prefixed("flight", lambda: QuadParams.preset(flight.get("preset", "paper"), **flight.get("overrides", {})))
    duration = _number("flight.duration", flight.get("duration", 20.0), 0.01, 3600.0)
    control_dt = _number("flight.control_dt", flight.get("control_dt", 0.01), 1e-4, 1.0)
    physics_dt = _number("flight.physics_dt", flight.get("physics_dt", DEFAULT_PHYSICS_DT), 1e-5, control_dt)
    substeps = control_dt / physics_dt
    if abs(substeps - round(substeps)) > 1e-9:
        raise ValueError(
            f"flight.physics_dt: control_dt ({control_dt:g} s) must be a whole multiple of physics_dt, "
            f"got {physics_dt:g}"
        )
    fly_away = _number("flight.fly_away", flight.get("fly_away", FLY_AWAY), 0.0, 1e6) or None
    ref = flight.get("reference", {})
    reference = tuple(
        _number(f"flight.reference.{a}", ref.get(a, HOVER_HEIGHT if a == "z" else 0.0))
        for a in ("z", "phi", "theta", "psi")
    )

    names = data.get("controllers", ["pid+ftc"])
    if not names:
        raise ValueError("controllers: expected a non-empty list")
    controllers = tuple(
        prefixed(f"controllers[{i}]", lambda c=c: parse_controller(c, base_dir=base_dir)) for i, c in enumerate(names)
    )
    seen: dict[str, int] = {}
    for i, c in enumerate(controllers):
        if seen.setdefault(c.name, i) != i:
            raise ValueError(f"controllers[{i}]: name {c.name!r} is already controllers[{seen[c.name]}]'s")

    sampling = data.get("sampling", {})
    method = sampling.get("method", "latin_hypercube")
    if method not in _METHODS:
        raise ValueError(f"sampling.method: unknown method {method!r}; allowed: {list(_METHODS)}")
    seed = sampling.get("seed", 0)
    if seed < 0:
        raise ValueError(f"sampling.seed: must be an integer >= 0, got {seed!r}")

    metrics_table = data.get("metrics", {})
    band_table = metrics_table.get("band", {})
    band = tuple(_number(f"metrics.band.{k}", band_table.get(k, v), 1e-9) for k, v in DEFAULT_BAND.items())
    recovery_hold = _number("metrics.recovery_hold", metrics_table.get("recovery_hold", 1.0), 0.0, 60.0)
    detection_table = metrics_table.get("detection", {})
    for key in detection_table:
        if key not in DEFAULT_DETECTION:
            raise ValueError(f"metrics.detection.{key}: unknown channel; allowed: {list(DEFAULT_DETECTION)}")
    detection = tuple(
        (k, _number(f"metrics.detection.{k}", detection_table.get(k, v), 1e-12)) for k, v in DEFAULT_DETECTION.items()
    )
    settle = _number("metrics.settle", metrics_table.get("settle", 2.0), 0.0)
    detection_window = _number("metrics.detection_window", metrics_table.get("detection_window", 0.2), 0.0, 60.0)

    axes_table = data.get("axes", {})
    airframes, reallocations, motor_lag, vehicle_columns = _vehicles(flight, axes_table, base_dir)
    if airframes != [None]:
        for i, c in enumerate(controllers):
            if c.kind == "policy":
                raise ValueError(
                    f"controllers[{i}]: {c.name!r} is designed on the plus quad's QuadParams; the airframes of this "
                    "campaign fly the PID (pid, pid+observer, pid+ftc) and factories (package.module:factory)"
                )
    axis_values = {}
    for name, value in axes_table.items():
        if name not in ("samples", "airframe", "reallocate"):
            _, _, (lo, hi), _ = AXES[name]
            axis_values[name] = _values(f"axes.{name}", value, lo, hi)
    samples = axes_table.get("samples")
    if "seed" in axis_values:
        if isinstance(axis_values["seed"], tuple) or any(s != int(s) for s in axis_values["seed"]):
            raise ValueError("axes.seed: expected whole numbers (a list), not a range")
    points = _points(axis_values, samples, method, [seed, 0], "axes")

    blocks = data.get("faults", [{"kind": "none"}])
    if not blocks:
        raise ValueError("faults: expected a non-empty list of [[faults]] blocks")
    cases = []
    vehicles = len(airframes) * len(reallocations)
    flies_on: list[frozenset[str] | None] = []  # per case, the airframes its block flies on (None: all)
    for i, block in enumerate(blocks):
        on = _block_airframes(block, airframes, f"faults[{i}].airframe") if isinstance(block, Mapping) else None
        block = {k: v for k, v in block.items() if k != "airframe"} if on is not None else block
        block_cases = _fault_cases(block, f"faults[{i}]", method, seed, i)
        _check_rotors(block_cases, [a for a in airframes if on is None or a.name in on], f"faults[{i}].target")
        cases += block_cases
        flies_on += [on] * len(block_cases)
        if len(controllers) * vehicles * len(cases) * len(points) > MAX_RUNS:
            raise ValueError(
                f"faults[{i}]: the campaign expands to more than {MAX_RUNS} runs (controllers x airframes x "
                "reallocations x fault cases x axes points)"
            )

    runs: list[Run] = []
    where_of: dict[str, int] = {}
    for controller, airframe, reallocate, ((family, fault), on), point in itertools.product(
        controllers, airframes, reallocations, zip(cases, flies_on, strict=True), points
    ):
        if on is not None and airframe.name not in on:
            continue
        axes = tuple(
            (column, float(point.get(name, duration if name == "duration" else default)))
            for name, (column, default, _, _) in AXES.items()
        )
        vehicle = ()
        if vehicle_columns:
            lagged = params.motor_tau > 0 if airframe is None else airframe.motor_lagged and motor_lag is not False
            vehicle = (("airframe", "" if airframe is None else airframe.name), ("motor_lag", bool(lagged)),
                       ("reallocate", reallocate))  # fmt: skip
        common = {"controller": controller.name, "observer": controller.observer, "ftc": controller.ftc,
                  "family": family, "fault": fault, "axes": axes, "vehicle": vehicle}  # fmt: skip
        partial = Run(index=len(runs), run_id="", **common)
        run_id = _run_id(partial.parameters())
        if run_id in where_of:
            raise ValueError(
                f"runs {where_of[run_id]} and {len(runs)} are identical ({partial.parameters()}): a block or an axis "
                "repeats a value"
            )
        where_of[run_id] = len(runs)
        runs.append(Run(index=len(runs), run_id=run_id, **common))
    if not runs:
        raise ValueError("the campaign expands to no run")
    for run in runs:
        if dict(run.axes)["duration"] < control_dt:
            raise ValueError(f"axes.duration: {dict(run.axes)['duration']:g} s is shorter than one control period")
    chunk_size = int(data.get("chunk_size", 64))
    if not 1 <= chunk_size <= 4096:
        raise ValueError(f"chunk_size: must lie in [1, 4096], got {chunk_size}")
    metrics = MetricSettings(
        band=band, recovery_hold=recovery_hold, detection=detection, detection_window=detection_window, settle=settle
    )
    document = {"data": _canonical(data), "controllers": [c.fingerprint() for c in controllers],
                "runs": [r.run_id for r in runs], "metrics": metrics.__dict__}  # fmt: skip
    flown = tuple(a for a in airframes if a is not None)
    if flown:  # the airframes by content (a TOML file's too); a campaign without one keeps its digest
        document["airframes"] = [a.to_dict() for a in flown]
    canonical = json.dumps(document, sort_keys=True)
    return CampaignSpec(
        name=data["name"], version=data.get("version", "1"), description=data.get("description", ""),
        controllers=controllers, chunk_size=chunk_size, params=params, duration=duration, control_dt=control_dt,
        physics_dt=physics_dt, fly_away=fly_away, reference=reference,
        metrics=metrics, runs=tuple(runs),
        digest=hashlib.sha256(canonical.encode()).hexdigest(), airframes=flown, motor_lag=motor_lag,
    )  # fmt: skip


def _canonical(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, Sequence) and not isinstance(value, str):
        return [_canonical(v) for v in value]
    return value


def load_campaign(source: str | Path) -> CampaignSpec:
    """A campaign from a TOML file, or a shipped one by name (:func:`available_campaigns`)."""
    return load_document(source, "campaigns", "campaign", lambda data, _name, base: parse_campaign(data, base_dir=base))


def available_campaigns() -> tuple[str, ...]:
    """Names of the campaigns shipped in ``quadsim/assets/campaigns`` (the benchmark's among them)."""
    return shipped_documents("campaigns")
