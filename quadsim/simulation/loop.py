"""The closed loop on the MuJoCo plant, for N >= 1 vehicles at once: one loop for scenarios, experiments, campaigns
and the Gymnasium envs (single and vector).

One control period k, for every vehicle i at once (DESIGN.md, "The data flow")::

    y_k    = [z, phi, theta, psi] of the plant          -> sensor noise, sensor faults -> y_f,k
    y_c    = y_f,k - f_s_hat,k                           (FTC, output side)
    u_cmd  = controller(reference(t_k), y_c)             (PID + eq 27)
    u_k    = u_cmd - f_a_hat,k                           (FTC, input side)
    u_f    = actuator faults(u_k)                        -> mixer eq (26), clipped at the rotor limits, reported
    thrust = rotor faults(mixer(u_f))                    -> MuJoCo ctrl, control_dt / physics_dt physics steps
    (x_hat, f_hat)_{k+1} = observer.update(u_k, y_f,k)   (PI observer, eq 33)

Any airframe (``SimulationConfig.airframe``, :class:`~quadsim.physics.airframe.Airframe`): the same period with
the airframe's R rotors. Its rigid body (mass, inertia tensor, drag) gives the PID's channels, eq (27) and the
observer's linear model; its rotors the PID's limits (:func:`~quadsim.agents.pid.default_limits`) and the
allocation in place of the mixer: u_f -> :class:`~quadsim.physics.allocation.Allocator` -> R thrusts within their
limits, the unconstrained minimum-norm thrusts less the allocated ones reported as the saturation (R columns), and
with ``reallocate`` the known-failed rotors dropped from B. The paper's plus quad with ideal motors (the ``paper``
and ``luukkonen`` airframes) keeps eq (26) and today's arithmetic, byte for byte. Vehicles of one MuJoCo model
layout (rotors, flywheel, motor lag: :func:`~quadsim.physics.batch_plant.model_layout`) share a ClosedLoop;
:func:`simulate_batch` flies configs of several layouts as one batch per layout.

Every stage works on arrays with a leading vehicle axis (N, ...), in NumPy, with no Python loop over vehicles:
the plant is one :class:`mujoco.batch.Batch` (:class:`~quadsim.physics.batch_plant.BatchPlant`), the faults one
:class:`~quadsim.faults.bank.FaultBank`, noise and wind per-vehicle streams drawn in blocks
(:class:`~quadsim.simulation.random_streams.NormalStreams`, :class:`~quadsim.simulation.disturbances.WindBatch`), so
that vehicle i's
numbers do not depend on the others. Vehicles whose observer differs (fault channels, nominal parameters, FTC on
or off) are estimated by one :class:`~quadsim.agents.pi_observer.PIObserver` per distinct design; everything
else is per-vehicle arrays. Termination (crash, flip, fly-away, non-finite state) is per vehicle: a terminated
vehicle stops being stepped, the others fly on, and a NaN in one vehicle's row never reaches another's.

:class:`ClosedLoop` runs one period at a time (the envs' hook); :func:`simulate` flies one configuration and
returns a :class:`Rollout`, :func:`simulate_batch` flies many in one batch and returns one Rollout each.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import os
import zipfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadsim import kernels
from quadsim.agents.altitude_filter import AltitudeFilter
from quadsim.agents.ftc import FaultTolerantCompensator, basic_index
from quadsim.agents.pi_observer import PIObserver, design_pi_observer, noise_weighted_design
from quadsim.agents.pid import AttitudeAltitudePID
from quadsim.agents.position_hold import PositionHold
from quadsim.control.augmented import augment
from quadsim.control.feedback_linearization import MIN_TILT_COSINE, coupled_torques, generalised_input
from quadsim.control.protocols import accepts, command_level
from quadsim.control.rate_loop import RateLoop
from quadsim.faults import Channel, ChannelGroup, FaultKind, FaultSchedule
from quadsim.faults.bank import FaultBank
from quadsim.physics.airframe import Airframe
from quadsim.physics.allocation import Allocator
from quadsim.physics.batch_plant import BatchPlant, model_layout
from quadsim.physics.linear_model import MODELS, SENSORS, linear_model
from quadsim.physics.mixer import Mixer
from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT
from quadsim.physics.params import QuadParams, RigidBodyParams, stack_params
from quadsim.physics.vehicle_arrays import VehicleArrays
from quadsim.simulation.atomic import replacing
from quadsim.simulation.disturbances import WindBatch, WindModel
from quadsim.simulation.isolation import ACTUATOR_CHANNELS as ISOLATION_ACTUATORS
from quadsim.simulation.isolation import OnlineIsolator
from quadsim.simulation.random_streams import NormalStreams

__all__ = [
    "ALL_CHANNELS",
    "AUX_SENSORS",
    "FLY_AWAY",
    "PAPER_SENSORS",
    "REALLOCATE",
    "RECORDED",
    "ClosedLoop",
    "Rollout",
    "RolloutFileError",
    "SimulationConfig",
    "constant_reference",
    "simulate",
    "simulate_batch",
]

Reference = Callable[[float], np.ndarray]
#: Distance from the start (m) beyond which QuadFault-v0 ends an episode as a fly-away (SimulationConfig.fly_away).
FLY_AWAY = 50.0
#: Height (m) at or below which the vehicle has hit the floor.
CRASH_HEIGHT = 0.05
_ONE_PERIOD = np.array(1, dtype=np.int64)  # k += 1 as a 0-d int64: NumPy 2 adds it faster than a Python int
#: Second entropy word of the wind's seed sequence, SeedSequence([seed, 1]): independent of the sensor noise.
_WIND_STREAM = 1
#: ... and of the accelerometer noise of the altitude filter, SeedSequence([seed, 2]), and of the optional sensors'
#: noise, SeedSequence([seed, 3]) (the paper's four keep default_rng(seed), whatever else the batch flies).
_ACCEL_STREAM = 2
_AUX_STREAM = 3
#: At most this many physics steps per control period, and control periods per run (a 1e-12 s step or a 1e300 s
#: duration is valid arithmetic but would never finish).
MAX_SUBSTEPS = 10_000
MAX_PERIODS = 1e9
#: The reason simulate_batch gives a vehicle that flew its whole duration, so that it is no longer stepped.
_DONE = "flew its duration"
#: The paper's measured outputs y = [z, phi, theta, psi], and the optional sensors after them: a horizontal position
#: fix (x, y in the heading-aligned frame, m), a barometer (z_baro, m) and a magnetometer (psi_mag, rad).
PAPER_SENSORS = ("z", "phi", "theta", "psi")
AUX_SENSORS = ("x", "y", "z_baro", "psi_mag")
_LAYOUT = tuple(SENSORS)  # the columns of the measured vector: PAPER_SENSORS, then AUX_SENSORS when any is flown
#: Choices of SimulationConfig.reallocate: what tells the allocation that a rotor has failed (None: nothing).
REALLOCATE = (None, "oracle", "isolated")


def constant_reference(z: float = HOVER_HEIGHT, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0) -> Reference:
    """A constant set-point r = [z (m), phi, theta, psi (rad)]."""
    r = np.array([z, phi, theta, psi], dtype=float)
    return lambda t: r


@dataclass(frozen=True, kw_only=True)
class SimulationConfig:
    """What one vehicle flies. Times in s; ``sensor_noise_std`` per output channel (m, rad).

    ``params`` are the vehicle parameters the controllers and the observer are designed with; ``plant_params``
    (default: the same) the vehicle MuJoCo flies, so a run can fly parameter uncertainty or parameter faults.

    ``wind`` (a :mod:`quadsim.simulation.disturbances` model, sampled once per control period) adds the drag of the
    air's
    motion, A w(t) (N, world frame, A of the plant), to the body: the drag is -A (zeta_dot - w).

    ``fly_away`` (m, or None: no limit) ends a run that flies farther than that from its start in any world axis.
    The paper's loop has no horizontal position control, so a tilted vehicle drifts: scenario runs and the
    experiments fly without a limit; ``QuadFault-v0`` ends episodes at :data:`FLY_AWAY` (50 m).

    ``observer_channels`` names the fault channels the PI observer estimates (default: every actuator and sensor
    channel of ``faults``); :func:`quadsim.control.augmented.augment` raises if they fail the rank conditions, e.g. a
    constant sensor bias on an angle, indistinguishable from a real attitude offset on the paper's model.

    ``sensors`` are what the vehicle measures: the paper's four, and optionally the position fix ``x``, ``y`` (the
    horizontal position relative to the start, in the heading frame of the previous period's measured heading as
    the controllers saw it, m),
    ``z_baro`` (a barometer, m) and ``psi_mag`` (a magnetometer, rad), each with its own noise (``aux_noise_std``
    on [x, y, z_baro, psi_mag]) and its own fault channel. ``observer_model`` is the linear model the PI observer is
    designed on (:mod:`quadsim.physics.linear_model`): ``"paper"`` (the 8-state sub-model, y = [z, phi, theta,
    psi]) or ``"full"`` (12 states, measuring every sensor of ``sensors``; needs the position fix), on which sensor
    biases on phi and theta are estimable, and on z and psi with a second source. ``observer_method`` is how its
    gains are designed (:func:`~quadsim.agents.pi_observer.design_pi_observer`): ``"place"`` (pole placement, the
    paper model's default) or ``"lqr"`` (the dual LQR, a steady-state Kalman predictor; the full model's default:
    pole placement with the default poles gives it a transient of 0.77 rad in theta on paper-3's sensor bias,
    the Kalman predictor 0.014 rad), or ``"kalman"`` (the design for noisy outputs,
    :func:`~quadsim.agents.pi_observer.noise_weighted_design`: two dual-LQR observers weighted by this config's
    sensor noise, a slow one on the fault walk and a fast one that takes over after a jump or a large thrust loss).

    ``altitude_filter``: where the altitude noise (``sensor_noise_std[0]``) is > 0, the controllers see the
    estimate of :class:`~quadsim.agents.altitude_filter.AltitudeFilter` (the altitude sensor fused with the IMU's
    vertical acceleration, its own noise seeded by ``SeedSequence([seed, 2])``) in place of the measured z (False:
    the raw measurement, which the z PID differentiates). ``altitude_rate`` (off by default) also hands the filter's
    climb rate to controllers whose ``virtual_acceleration`` takes ``rates`` (the Controller protocol; the PID and
    the PID inside a policy controller) for the z PID's rate term, in place of the differentiated estimate: the
    thrust command 4x quieter, the true height's noise about 17 % larger (README, "Altitude noise").

    ``hold_position`` (x, y) (m, world frame, relative to the start; needs the position fix) holds the vehicle
    there: the outer loop of :class:`~quadsim.agents.position_hold.PositionHold` replaces the roll and pitch
    set-points of the reference with the tilts that bring the measured position to it.

    ``airframe`` flies another vehicle than ``params``' plus quad: an :class:`~quadsim.physics.airframe.Airframe`, a
    preset name (``"firefly"``), the path of a TOML file, or a dict of its fields (:meth:`Airframe.load`,
    :meth:`Airframe.from_dict`); None (default) flies ``params``. It replaces ``params`` and ``plant_params``
    (give neither with it): the controllers, eq (27) and the observer are designed on its rigid body
    (:meth:`Airframe.rigid_body`: mass, inertia, drag), the PID's limits on its rotors' authority
    (:func:`~quadsim.agents.pid.default_limits`), and the rotor thrusts come from its allocation
    (:class:`~quadsim.physics.allocation.Allocator`). An airframe that is the paper's plus quad without motor lag
    (``"paper"``, ``"luukkonen"``) flies exactly as ``params=airframe.to_quad_params()``: today's model and mixer,
    bit for bit. ``motor_lag`` (None: on where the airframe has a motor time constant, tau_up or tau_down > 0;
    False: ideal motors) switches the airframe's first-order rotor lag (:mod:`quadsim.physics.batch_plant`).

    ``reallocate`` says what tells the allocation that a rotor has failed, so that it drops that rotor's column
    of the effectiveness matrix and makes the wrench with the others (a hexacopter keeps flying with a rotor off):
    ``"oracle"`` takes the fault schedule's ``rotor_off`` faults as known from their onset (for studies: no
    detection delay or error); ``"isolated"`` drops the rotor that the observer's estimate isolates, from the
    period after it is isolated (:class:`~quadsim.simulation.isolation.OnlineIsolator`: the blame of
    :func:`~quadsim.simulation.isolation.isolate` held 0.3 s, on the campaigns' default detection thresholds; it
    needs the observer on the four actuator channels); None (default) never reallocates. A quad that has lost a
    rotor cannot hold thrust, roll, pitch and yaw at once (rank 3): its reallocation gives up yaw (thrust and tilt
    torques only).
    """

    params: QuadParams = field(default_factory=lambda: QuadParams.preset("paper"))
    plant_params: QuadParams | None = None
    duration: float = 10.0
    physics_dt: float = DEFAULT_PHYSICS_DT
    control_dt: float = 0.01
    faults: FaultSchedule | None = None
    observer: bool = True
    ftc: bool = True
    observer_channels: tuple[str, ...] | None = None
    wind: WindModel | None = None
    sensor_noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    seed: int = 0
    fly_away: float | None = None
    sensors: tuple[str, ...] = PAPER_SENSORS
    aux_noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    observer_model: str = "paper"
    observer_method: str | None = None
    hold_position: tuple[float, float] | None = None
    altitude_filter: bool = True
    altitude_rate: bool = False
    airframe: Airframe | str | Path | dict | None = None
    motor_lag: bool | None = None
    reallocate: str | None = None

    def __post_init__(self) -> None:
        self._check_airframe()
        for name in ("duration", "physics_dt", "control_dt"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"SimulationConfig.{name} must be a finite number > 0 s, got {value!r}")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-9 or not 1 <= round(ratio) <= MAX_SUBSTEPS:
            raise ValueError(
                f"SimulationConfig.control_dt ({self.control_dt}) must be a whole multiple of physics_dt "
                f"({self.physics_dt}), at most {MAX_SUBSTEPS} times it"
            )
        if self.duration / self.control_dt > MAX_PERIODS:
            raise ValueError(
                f"SimulationConfig.duration must be at most {MAX_PERIODS:g} control periods "
                f"({MAX_PERIODS * self.control_dt:g} s), got {self.duration!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise ValueError(f"SimulationConfig.seed must be an integer >= 0, got {self.seed!r}")
        if not isinstance(self.observer_model, str):
            raise ValueError(
                f"SimulationConfig.observer_model must be one of {list(MODELS)}, got {self.observer_model!r}"
            )
        if len(self.sensor_noise_std) != 4 or any(not (np.isfinite(s) and s >= 0) for s in self.sensor_noise_std):
            raise ValueError(f"SimulationConfig.sensor_noise_std must be 4 numbers >= 0, got {self.sensor_noise_std}")
        if self.ftc and not self.observer:
            raise ValueError("SimulationConfig.ftc needs observer=True: the compensation uses its fault estimates")
        if self.fly_away is not None and not (np.isfinite(self.fly_away) and self.fly_away > 0):
            raise ValueError(f"SimulationConfig.fly_away must be a distance > 0 m or None, got {self.fly_away!r}")
        if self.plant_params is not None and not isinstance(self.plant_params, QuadParams):
            raise ValueError(f"SimulationConfig.plant_params must be a QuadParams or None, got {self.plant_params!r}")
        sensors = tuple(self.sensors)
        extra = [x for x in sensors if x not in PAPER_SENSORS]
        if sensors[:4] != PAPER_SENSORS or any(x not in AUX_SENSORS for x in extra) or len(set(extra)) != len(extra):
            raise ValueError(
                f"SimulationConfig.sensors must be {list(PAPER_SENSORS)} followed by any of {list(AUX_SENSORS)}, "
                f"got {list(sensors)}"
            )
        if ("x" in extra) != ("y" in extra):
            raise ValueError("SimulationConfig.sensors: the position fix measures x and y together; give both")
        object.__setattr__(self, "sensors", PAPER_SENSORS + tuple(x for x in AUX_SENSORS if x in extra))
        if len(self.aux_noise_std) != 4 or any(not (np.isfinite(v) and v >= 0) for v in self.aux_noise_std):
            raise ValueError(f"SimulationConfig.aux_noise_std must be 4 numbers >= 0, got {self.aux_noise_std}")
        if self.observer_model not in MODELS:
            raise ValueError(
                f"SimulationConfig.observer_model must be one of {list(MODELS)}, got {self.observer_model!r}"
            )
        if self.observer_method is None:
            object.__setattr__(self, "observer_method", "place" if self.observer_model == "paper" else "lqr")
        if self.observer_method not in ("place", "lqr", "kalman"):
            raise ValueError(
                f"SimulationConfig.observer_method must be 'place', 'lqr' or 'kalman', got {self.observer_method!r}"
            )
        if self.hold_position is not None:
            hold = tuple(self.hold_position)
            if len(hold) != 2 or not all(np.isfinite(v) for v in hold):
                raise ValueError(f"SimulationConfig.hold_position must be (x, y) in m or None, got {hold}")
            if "x" not in self.sensors:
                raise ValueError("SimulationConfig.hold_position needs the position fix: add 'x', 'y' to sensors")
            object.__setattr__(self, "hold_position", (float(hold[0]), float(hold[1])))
        if self.observer_model == "full" and "x" not in self.sensors:
            raise ValueError("SimulationConfig.observer_model 'full' needs the position fix: add 'x', 'y' to sensors")
        for spec in self.faults.faults if self.faults is not None else ():
            if spec.target.group is ChannelGroup.SENSOR and spec.target.value not in self.sensors:
                raise ValueError(
                    f"SimulationConfig.faults: a fault on sensor {spec.target.value!r}, which the vehicle does not "
                    f"measure (sensors {list(self.sensors)})"
                )
        check_rotor_faults(self.faults, self.n_rotors, self.vehicle_name, where="SimulationConfig.faults")

    def _check_airframe(self) -> None:
        """Normalise ``airframe`` to an Airframe and check it against params, plant_params, motor_lag and
        reallocate (each error names its field)."""
        if self.reallocate not in REALLOCATE:
            raise ValueError(f"SimulationConfig.reallocate must be one of {list(REALLOCATE)}, got {self.reallocate!r}")
        if self.reallocate == "isolated":
            act = _channels_of(self)[0] if self.observer else ()
            missing = [c for c in ISOLATION_ACTUATORS if Channel(c) not in act]
            if missing:
                raise ValueError(
                    "SimulationConfig.reallocate='isolated' takes the rotor the observer's estimate isolates: it needs "
                    f"observer=True estimating the four actuator channels {list(ISOLATION_ACTUATORS)} "
                    f"(observer_channels), which miss {missing}"
                )
        if self.motor_lag is not None and not isinstance(self.motor_lag, bool):
            raise ValueError(f"SimulationConfig.motor_lag must be True, False or None, got {self.motor_lag!r}")
        if not isinstance(self.params, QuadParams):
            raise ValueError(
                f"SimulationConfig.params must be a QuadParams (give another vehicle as airframe=), got "
                f"{type(self.params).__name__}"
            )
        airframe = self.airframe
        if airframe is None:
            if self.motor_lag is not None:
                raise ValueError(
                    "SimulationConfig.motor_lag applies to an airframe; the plus quad of params has its "
                    "QuadParams.motor_tau"
                )
            return
        try:
            if isinstance(airframe, str | Path):
                airframe = Airframe.load(airframe)
            elif isinstance(airframe, dict):
                airframe = Airframe.from_dict(airframe)
            elif not isinstance(airframe, Airframe):
                raise ValueError(
                    "must be an Airframe, a preset name, a TOML path or a dict of fields, got "
                    f"{type(airframe).__name__}"
                )
        except (ValueError, OSError) as exc:
            raise ValueError(f"SimulationConfig.airframe: {exc}") from None
        object.__setattr__(self, "airframe", airframe)
        if self.plant_params is not None:
            raise ValueError(
                "SimulationConfig.plant_params: not with an airframe (it is the vehicle flown); give one or the other"
            )
        if self.motor_lag and not airframe.motor_lagged:
            raise ValueError(
                f"SimulationConfig.motor_lag: airframe {airframe.name!r} has no motor time constant (tau_up = tau_down "
                "= 0); allowed: None or False"
            )
        own = self.flown_airframe.to_quad_params() if self.quad_path else None
        if self.params != QuadParams.preset("paper") and self.params != own:
            raise ValueError(
                f"SimulationConfig.params: not with airframe {airframe.name!r} (it replaces params); give one or the "
                "other"
            )
        if own is not None:
            object.__setattr__(self, "params", own)  # the plus quad flies today's QuadParams path, bit for bit

    @property
    def quad_path(self) -> bool:
        """Whether the vehicle flies as the paper's plus quad (QuadParams, the mixer of eq 26): no airframe, or
        one that is that quad with ideal motors (:meth:`Airframe.plus_quad_mismatch`)."""
        if self.airframe is None:
            return True
        return self.airframe.plus_quad_mismatch() == "" and not self.flown_airframe.motor_lagged

    @property
    def flown_airframe(self) -> Airframe | None:
        """The airframe MuJoCo flies (its motor lag as ``motor_lag`` says), or None without an airframe."""
        if self.airframe is None:
            return None
        return self.airframe.without_motor_lag() if self.motor_lag is False else self.airframe

    @property
    def design(self) -> QuadParams | Airframe:
        """What the controllers and the observer are designed with: ``params``, or the airframe."""
        return self.params if self.quad_path else self.airframe

    @property
    def body(self) -> QuadParams | RigidBodyParams:
        """The design's rigid body (eq 27, the PID's channels, the position hold, the observer's linear model)."""
        return self.params if self.quad_path else self.airframe.rigid_body()

    @property
    def n_rotors(self) -> int:
        """Rotors of the vehicle (4 for the plus quad)."""
        return 4 if self.quad_path else self.airframe.n_rotors

    @property
    def vehicle_name(self) -> str:
        """The airframe's name, or ``"QuadParams"`` for the plus quad of params."""
        return "QuadParams" if self.airframe is None else self.airframe.name

    @property
    def observer_noise(self) -> tuple[float, ...]:
        """The sensor noise (m, rad) of each output of the observer's model."""
        noise = dict(zip(PAPER_SENSORS + AUX_SENSORS, (*self.sensor_noise_std, *self.aux_noise_std), strict=True))
        return tuple(float(noise[o]) for o in self.observer_outputs)

    @property
    def observer_outputs(self) -> tuple[str, ...]:
        """The sensors the observer's model measures: the paper's four, or every sensor (full model)."""
        return PAPER_SENSORS if self.observer_model == "paper" else self.sensors

    @property
    def plant(self) -> QuadParams | Airframe:
        """The vehicle MuJoCo flies: ``plant_params`` or ``params`` (the plus quad), or the airframe
        (:attr:`flown_airframe`)."""
        if not self.quad_path:
            return self.flown_airframe
        return self.plant_params or self.params


def check_rotor_faults(faults: FaultSchedule | None, n_rotors: int, vehicle: str, *, where: str) -> None:
    """ValueError naming ``where`` and the vehicle's rotors when a fault of ``faults`` targets a rotor the vehicle
    (``n_rotors`` rotors, named ``vehicle``) does not have."""
    for spec in faults.faults if faults is not None else ():
        if spec.target.group is ChannelGroup.ROTOR and spec.target.index >= n_rotors:
            raise ValueError(
                f"{where}: a fault on {spec.target.value!r}, which {vehicle} does not have; allowed rotors: "
                f"rotor1..rotor{n_rotors}"
            )


#: Every signal a period records, the fields of :class:`Rollout` (``f_hat`` in the layout of :data:`ALL_CHANNELS`).
RECORDED = (
    "t", "position", "quat", "euler", "velocity", "body_rates", "reference", "y_true", "y_meas", "y_control",
    "u_cmd", "u", "u_applied", "thrusts", "saturation", "f_hat", "f_actuator", "f_sensor", "wind",
)  # fmt: skip
#: The eight fault channels in the loop's layout of f_hat: actuator [T, tau_phi, tau_theta, tau_psi], then sensor.
ALL_CHANNELS = (
    Channel.T, Channel.TAU_PHI, Channel.TAU_THETA, Channel.TAU_PSI, Channel.Z, Channel.PHI, Channel.THETA, Channel.PSI,
    Channel.X, Channel.Y, Channel.Z_BARO, Channel.PSI_MAG,
)  # fmt: skip
#: Where the state signals of RECORDED are: (BatchPlant array, columns).
_STATE_SIGNALS = {
    "position": ("qpos", slice(0, 3)), "quat": ("qpos", slice(3, 7)),
    "velocity": ("qvel", slice(0, 3)), "body_rates": ("qvel", slice(3, 6)),
}  # fmt: skip
_U = ("T", "tau_phi", "tau_theta", "tau_psi")
_Y = ("z", "phi", "theta", "psi")
_ROTORS = ("rotor1", "rotor2", "rotor3", "rotor4")


def _rotor_names(values: np.ndarray) -> tuple[str, ...]:
    """``rotor1..rotorR`` for the R columns of a thrust record (the paper's four when it holds fewer columns)."""
    return tuple(f"rotor{i + 1}" for i in range(max(values.shape[1] if values.ndim == 2 else 0, 4)))


class RolloutFileError(ValueError):
    """A rollout ``.npz`` is missing, corrupt or not a quadsim rollout (the message names the file)."""


@dataclass(frozen=True)
class Rollout:
    """Every signal of one vehicle's closed-loop run, one row per control period (arrays documented in the README).

    A run that records only some signals (``simulate(..., record=...)``) holds empty (0, ...) arrays for the rest.
    """

    t: np.ndarray  # (K,) s, start of each period
    position: np.ndarray  # (K, 3) m, world
    quat: np.ndarray  # (K, 4) (w, x, y, z)
    euler: np.ndarray  # (K, 3) rad
    velocity: np.ndarray  # (K, 3) m/s, world
    body_rates: np.ndarray  # (K, 3) rad/s, body
    reference: np.ndarray  # (K, 4) m, rad
    y_true: np.ndarray  # (K, P) fault-free output [z, phi, theta, psi (+ x, y, z_baro, psi_mag)], psi continuous
    y_meas: np.ndarray  # (K, P) measured output (sensor faults and noise)
    y_control: np.ndarray  # (K, P) what the controllers saw: y_meas - f_s_hat with FTC on, else y_meas
    u_cmd: np.ndarray  # (K, 4) controller output [T, tau_phi, tau_theta, tau_psi] (N, N m)
    u: np.ndarray  # (K, 4) after FTC input compensation
    u_applied: np.ndarray  # (K, 4) after actuator faults
    thrusts: np.ndarray  # (K, R) N, rotor thrusts sent to MuJoCo (after saturation and rotor faults); R = 4 rotors
    saturation: np.ndarray  # (K, R) N, requested - applied rotor thrust, mixer/allocation and rotor faults (0 = none)
    f_true: np.ndarray  # (K, r) true additive faults on the observer's channels
    f_hat: np.ndarray  # (K, r) their estimates used in period k
    f_actuator: np.ndarray  # (K, 4) true additive actuator faults on [T, tau_phi, tau_theta, tau_psi]
    f_sensor: np.ndarray  # (K, P) true additive sensor faults on the sensors of y
    wind: np.ndarray  # (K, 3) m/s, world-frame wind velocity in the period
    channels: tuple[str, ...]  # names of the r fault channels
    terminated: str | None  # reason of an early stop, None if the run finished
    meta: dict

    def columns(self) -> dict[str, np.ndarray]:
        """Every signal as named 1-D columns (``position_x``, ``f_hat_T``, ...), the layout of :meth:`to_csv`."""
        names = {
            "position": ("x", "y", "z"), "quat": ("w", "x", "y", "z"), "euler": ("phi", "theta", "psi"),
            "velocity": ("x", "y", "z"), "body_rates": ("p", "q", "r"), "wind": ("x", "y", "z"),
            "u_cmd": _U, "u": _U, "u_applied": _U, "f_actuator": _U, "reference": _Y, "y_true": _LAYOUT,
            "y_meas": _LAYOUT, "y_control": _LAYOUT, "f_sensor": _LAYOUT, "thrusts": _rotor_names(self.thrusts),
            "saturation": _rotor_names(self.saturation),
            "f_true": self.channels, "f_hat": self.channels,
        }  # fmt: skip
        out = {"t": self.t}
        for key, suffixes in names.items():
            values = getattr(self, key)
            if len(values) != len(self.t):
                continue  # not recorded
            for i, suffix in enumerate(suffixes[: values.shape[1]]):
                out[f"{key}_{suffix}"] = values[:, i]
        return out

    def to_csv(self, path: str) -> None:
        """Write :meth:`columns` as a CSV table with a header row (units in the README)."""
        columns = self.columns()
        np.savetxt(path, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns),
                   comments="", fmt="%.10g")  # fmt: skip

    def save(self, path: str | os.PathLike) -> None:
        """Write every array to a compressed ``.npz`` (channel names and metadata as string arrays).

        ``.npz`` is appended to a path without it (as :func:`numpy.savez_compressed` does). The archive is written
        to a temporary file beside ``path`` and moved over it only when complete (``os.replace``): a failed or
        killed save leaves an existing file untouched. :meth:`load` reads it back.
        """
        target = Path(path)
        if target.suffix != ".npz":
            target = target.with_name(target.name + ".npz")
        arrays = {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}
        with replacing(target) as tmp, tmp.open("wb") as fh:
            np.savez_compressed(
                fh,
                **arrays,
                channels=np.array(self.channels, dtype=str),
                terminated=np.array(self.terminated or ""),
                meta=np.array(repr(self.meta)),
            )

    @classmethod
    def load(cls, path: str | os.PathLike) -> Rollout:
        """Read a rollout written by :meth:`save`.

        The metadata comes back as the dict it was when it holds only Python literals; otherwise as
        ``{"repr": text}``.

        Raises
        ------
        RolloutFileError
            If the file is missing, is not a whole ``.npz`` archive (truncated, corrupt or another format), lacks
            a field of :class:`Rollout`, or holds arrays whose row counts disagree with ``t``. The message names the
            file and the field.
        """
        path = Path(path)
        if not path.is_file():
            raise RolloutFileError(f"rollout file {path} does not exist (write one with `quadsim run` or Rollout.save)")
        names = [f.name for f in dataclasses.fields(cls)]
        try:
            with np.load(path, allow_pickle=False) as archive:
                missing = [n for n in names if n not in archive.files]
                if missing:
                    raise RolloutFileError(
                        f"rollout file {path} lacks the field(s) {missing}: not a quadsim rollout (Rollout.save)"
                    )
                data = {n: archive[n] for n in names}  # reads and checks every member (zip CRC, zlib stream)
        except RolloutFileError:
            raise
        except (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error) as exc:
            raise RolloutFileError(
                f"rollout file {path} is not a whole .npz archive (truncated or corrupt: {type(exc).__name__}: {exc})"
            ) from exc
        rows = len(data["t"])
        for name in names:
            value = data[name]
            if name in ("channels", "terminated", "meta"):
                continue
            if value.ndim == 0 or len(value) not in (rows, 0):
                raise RolloutFileError(
                    f"rollout file {path}: field {name!r} has shape {value.shape}, expected {rows} rows (those of t) "
                    "or 0 (not recorded)"
                )
        text = str(data["meta"])
        try:
            meta = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            meta = {"repr": text}
        data["channels"] = tuple(str(c) for c in data["channels"])
        data["terminated"] = str(data["terminated"]) or None
        data["meta"] = meta if isinstance(meta, dict) else {"repr": text}
        return cls(**data)


@dataclass(frozen=True)
class _ObserverGroup:
    """Vehicles estimated with one design: their rows, the observer, the compensator and f_hat's columns."""

    rows: np.ndarray
    observer: PIObserver
    compensator: FaultTolerantCompensator
    columns: np.ndarray  # columns of the design's channels in the loop's (N, 12) f_hat
    cols: slice | np.ndarray  # the same columns, a slice where they are consecutive (basic_index: a view)
    all_rows: bool
    outputs: np.ndarray | None  # columns of the measured vector the observer reads (None: the first four)
    x0: np.ndarray  # the observer's initial state (hover)


def _channels_of(config: SimulationConfig) -> tuple[tuple[Channel, ...], tuple[Channel, ...]]:
    """(actuator, sensor) fault channels the observer of ``config`` estimates."""
    faults = config.faults or FaultSchedule(())
    if config.observer_channels is None:
        channels = faults.channels(ChannelGroup.ACTUATOR) + faults.channels(ChannelGroup.SENSOR)
    else:
        channels = tuple(Channel.parse(c, field_name="observer_channels") for c in config.observer_channels)
    act = tuple(c for c in channels if c.group is ChannelGroup.ACTUATOR)
    sen = tuple(c for c in channels if c.group is ChannelGroup.SENSOR)
    if len(act) + len(sen) != len(channels):
        raise ValueError("SimulationConfig.observer_channels: the observer estimates actuator and sensor channels only")
    unseen = [c.value for c in sen if c.value not in config.observer_outputs]
    if unseen:
        raise ValueError(
            f"SimulationConfig.observer_channels: sensor channels {unseen} are not outputs of the observer's model "
            f"({config.observer_model!r}, measuring {list(config.observer_outputs)})"
        )
    return act, sen


class ClosedLoop:
    """The loop of one control period at a time for N vehicles (module docstring); the simulators and envs drive it.

    Parameters
    ----------
    configs
        What each vehicle flies: one :class:`SimulationConfig` (one vehicle) or a sequence (one per vehicle). All
        share ``physics_dt`` and ``control_dt`` (one batch, one clock).
    controller
        A :class:`~quadsim.control.protocols.Controller` for all N vehicles (``reset(ids)``,
        ``virtual_acceleration(reference, y) -> v`` on (N, 4) arrays; default: the PID of
        :class:`~quadsim.agents.pid.AttitudeAltitudePID` with each vehicle's ``params``); eq (27) turns v into u.
    nthread
        Threads of the physics batch (0: all CPUs).
    plant
        What the vehicles fly in (default: a :class:`~quadsim.physics.batch_plant.BatchPlant` of the configs'
        ``plant`` parameters): any plant of the same interface for ``len(configs)`` vehicles with those parameters
        and ``physics_dt``, e.g. the :class:`~quadsim.physics.scene_plant.ScenePlant` of an arena
        (:func:`quadsim.physics.arena.build_arena`) or of a ``dm_control`` Physics (:mod:`quadsim.suite`).

    Attributes
    ----------
    n
        Number of vehicles.
    k
        (N,) control periods flown by each vehicle since its reset.
    terminated
        (N,) object array: the reason a vehicle stopped (crash, flip, fly-away, non-finite state), or None.
    channels
        Per vehicle, the fault channels its observer estimates.
    """

    def __init__(
        self,
        configs: SimulationConfig | Sequence[SimulationConfig],
        *,
        controller=None,
        nthread: int = 0,
        plant: VehicleArrays | None = None,
    ):
        configs = [configs] if isinstance(configs, SimulationConfig) else list(configs)
        if not configs or not all(isinstance(c, SimulationConfig) for c in configs):
            raise ValueError("ClosedLoop needs one SimulationConfig or a non-empty sequence of them")
        first = configs[0]
        for i, c in enumerate(configs):
            if abs(c.physics_dt - first.physics_dt) > 1e-15 or abs(c.control_dt - first.control_dt) > 1e-15:
                raise ValueError(
                    f"ClosedLoop: configs[{i}] has physics_dt {c.physics_dt} and control_dt {c.control_dt}; a batch "
                    f"shares configs[0]'s ({first.physics_dt}, {first.control_dt})"
                )
        self.configs = configs
        self.n = n = len(configs)
        self.control_dt = first.control_dt
        self._substeps = round(first.control_dt / first.physics_dt)
        vehicles = tuple(c.plant for c in configs)
        layouts = [model_layout(v) for v in vehicles]
        for i, layout in enumerate(layouts):
            if layout != layouts[0]:
                raise ValueError(
                    f"ClosedLoop: configs[{i}] ({configs[i].vehicle_name}) and configs[0] ({first.vehicle_name}) fly "
                    "MuJoCo models of different layouts (rotors, flywheel, motor lag), which one batch cannot hold: "
                    "fly them in separate ClosedLoops (simulate_batch does so by itself)"
                )
        #: Whether every vehicle flies as the paper's plus quad (QuadParams and the mixer, today's arithmetic).
        self.quad_path = all(c.quad_path for c in configs)
        self.params = stack_params([c.body for c in configs], n)
        if plant is None:
            plant = BatchPlant(list(vehicles), physics_dt=first.physics_dt, nthread=nthread)
        elif plant.n != n or tuple(plant.vehicles) != vehicles:
            raise ValueError(
                f"ClosedLoop: plant must hold the {n} vehicles of the configs, with their plant parameters in order; "
                f"it has {plant.n} vehicles{'' if plant.n != n else ' with other parameters'}"
            )
        elif abs(plant.physics_dt - first.physics_dt) > 1e-15:
            raise ValueError(
                f"ClosedLoop: plant steps {plant.physics_dt} s, the configs' physics_dt is {first.physics_dt} s"
            )
        self.plant = plant
        #: Rotors per vehicle (4 on the plus quad): the width of the thrusts and saturation records.
        self.n_rotors = plant.n_rotors
        #: The plus quads' mixer of eq (26) (None when the vehicles are airframes: they are allocated).
        self.mixer = Mixer(self.params) if self.quad_path else None
        self._setup_allocation()
        self.controller = controller or AttitudeAltitudePID([c.design for c in configs], first.control_dt, n=n)
        # where the altitude is noisy the controllers see its Kalman estimate from the altitude sensor and the IMU's
        # vertical acceleration (agents.altitude_filter), as a flight controller's estimator gives it
        z_noise = np.array([c.sensor_noise_std[0] if c.altitude_filter else 0.0 for c in configs])
        self.altitude = AltitudeFilter(first.control_dt, z_noise) if z_noise.any() else None
        self._accel_noise = NormalStreams(n, 1) if self.altitude is not None else None
        # ... and its climb rate for the z PID's rate term (altitude_rate), to controllers taking `rates` (Controller
        # protocol)
        self._climb = np.array([c.altitude_rate for c in configs]) & (z_noise > 0)
        #: What the controller commands (quadsim.control.protocols.COMMAND_LEVELS): virtual accelerations through
        #: eq (27), collective thrust and body rates through the rate loop, or the rotor thrusts.
        self.command_level = command_level(self.controller)
        self._rates = bool(self._climb.any()) and accepts(self.controller, "rates")  # others are called as before
        self._gyro = accepts(self.controller, "gyro")  # the body rates, to a controller that takes them
        self._state_in = accepts(self.controller, "state")  # the true state (N, 13), to one that takes it
        self._faults_in = accepts(self.controller, "fault_estimates")  # the observer's actuator estimates (N, 4)
        #: The rate loop of a thrust_rates controller (quadsim.control.rate_loop), None for the other levels.
        self.rate_loop = RateLoop([c.body for c in configs]) if self.command_level == "thrust_rates" else None
        # non-finite, crash, flip, away: _terminate's (4, N) masks, and their rows as views, taken once
        self._termination_masks = np.empty((4, n), dtype=bool)
        self._termination_rows = tuple(self._termination_masks)
        self.schedules = [c.faults or FaultSchedule(()) for c in configs]
        self.faults = FaultBank(self.schedules)
        #: Width of the measured vector: the paper's four outputs, or all eight when any vehicle flies more sensors.
        self.width = 8 if any(len(c.sensors) > 4 for c in configs) else 4
        self._noise_std = np.array([(*c.sensor_noise_std, *c.aux_noise_std)[: self.width] for c in configs])
        self._noisy = bool(self._noise_std.any())
        self._noise = NormalStreams(n, 4)
        self._aux_noise = NormalStreams(n, 4) if self.width > 4 else None
        self._heading = np.zeros(n)  # the frame of the position fix: the heading measured in the previous period
        self._holding = np.array([c.hold_position is not None for c in configs])
        self._hold = np.array([c.hold_position or (0.0, 0.0) for c in configs])
        self.position_hold = PositionHold(self.params, first.control_dt) if self._holding.any() else None
        owners: dict[int, int] = {}
        for i, c in enumerate(configs):
            if c.wind is not None and owners.setdefault(id(c.wind), i) != i:
                raise ValueError(
                    f"ClosedLoop: configs[{i}].wind is the same object as configs[{owners[id(c.wind)]}].wind; each "
                    "vehicle needs its own wind model (its own random stream and time): make one per config"
                )
        self.wind = WindBatch([c.wind for c in configs], dt=first.control_dt)
        self._drag = self.plant.params.translational_drag  # (N, 3) kg/s of the flown vehicle
        # The flown vehicles' rotor limits (N) as (N, R) arrays, the shape of the thrusts: NumPy clips faster on equal
        # shapes than with the plant's (N, 1) broadcast, to the same values.
        if plant.thrust_min.shape[1] == 1:
            self._thrust_lo = np.repeat(plant.thrust_min, self.n_rotors, axis=1)
            self._thrust_hi = np.repeat(plant.thrust_max, self.n_rotors, axis=1)
        else:
            self._thrust_lo, self._thrust_hi = plant.thrust_min.copy(), plant.thrust_max.copy()
        #: Rows whose inertia tensor has products of inertia: eq (27)'s torques from coupled_torques.
        self._coupled = np.array([bool(getattr(c.body, "has_products", False)) for c in configs])
        self._any_coupled = bool(self._coupled.any())
        if self._any_coupled:
            self._inertia = np.array([c.body.inertia_matrix if self._coupled[i] else np.eye(3)
                                      for i, c in enumerate(configs)])  # fmt: skip
        self._start = plant.home.copy()  # (N, 3) m
        self._fly_away = np.array([np.inf if c.fly_away is None else c.fly_away for c in configs])
        self._limited = bool(np.isfinite(self._fly_away).any())
        self._fly_away3 = np.repeat(self._fly_away[:, None], 3, axis=1)  # (N, 3): the test per axis, equal shapes

        groups: dict[tuple, list[int]] = {}
        self.channels: list[tuple[Channel, ...]] = []
        for i, c in enumerate(configs):
            act, sen = _channels_of(c)
            self.channels.append(act + sen)
            if c.observer:
                noise = c.observer_noise if c.observer_method == "kalman" else None
                fed = noise is not None and z_noise[i] > 0 and Channel.Z not in sen  # fed the altitude estimate
                altitude = float(z_noise[i]) if fed else None
                key = (c.body, act, sen, c.ftc, c.observer_model, c.observer_outputs, c.observer_method, noise,
                       altitude, float(plant.home[i, 2]))  # fmt: skip
                groups.setdefault(key, []).append(i)
        #: Vehicles whose observer is fed the altitude filter's estimate of z (end_period), not the measured z.
        self._fed_z = (z_noise > 0) & np.array([Channel.Z not in ch for ch in self.channels])
        self._groups = []
        for (params, act, sen, ftc, model, outputs, method, noise, altitude, height), rows in groups.items():
            design = _observer_design(params, first.control_dt, act, sen, model, outputs, method, noise, altitude)
            x0 = np.zeros(design.system.plant.n)
            x0[0 if model == "paper" else 2] = height  # z among the states: the vehicles' start height (m)
            columns = np.array([ALL_CHANNELS.index(ch) for ch in act + sen], dtype=int)
            self._groups.append(
                _ObserverGroup(
                    rows=np.array(rows),
                    observer=PIObserver(design, n=len(rows)),
                    compensator=FaultTolerantCompensator(design.system, enabled=ftc),
                    columns=columns,
                    cols=basic_index(columns),
                    all_rows=len(rows) == n,
                    outputs=None if outputs == PAPER_SENSORS else np.array([_LAYOUT.index(o) for o in outputs]),
                    x0=x0,
                )
            )
        self.seeds = [c.seed for c in configs]
        self.k = np.zeros(n, dtype=np.int64)
        self.terminated = np.full(n, None, dtype=object)
        self._flying = np.ones(n, dtype=bool)
        self._all_flying = self._any_flying = True  # _flying.all() and .any(), kept by stop() and reset()
        self._k_max = 0  # int(k.max()), kept by end_period and reset: the latest clock, for the idle-fault tests
        self._t: np.ndarray | None = None  # t of the period, computed once per period when asked for
        #: Whether any vehicle's observer is fed the altitude estimate (fixed at construction: a bool once, not an
        #: array test per period).
        self._feeds_z = bool(self._fed_z.any())
        self._still_air = np.zeros((n, 3))
        self._no_fault = np.zeros((n, 4))
        self._no_fault.flags.writeable = False
        self._still_air.flags.writeable = False
        self.f_hat = np.zeros((n, len(ALL_CHANNELS)))
        self._psi = np.zeros(n)
        self._measured: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._pending: tuple | None = None  # what end_period needs of the period begun
        self._effectiveness: np.ndarray | None = None  # (N, 4, R): _command_input's B of rotor-level controllers
        self._setup_isolation()
        self._setup_chain()
        self._setup_end_chain()
        self.reset()

    # ------------------------------------------------------------------ episodes
    def reset(
        self,
        ids: Sequence[int] | np.ndarray | None = None,
        *,
        seeds: Sequence[int] | None = None,
        faults: Sequence[FaultSchedule] | None = None,
    ) -> None:
        """Vehicles ``ids`` (default: all) back to the hover keyframe at t = 0.

        ``seeds`` (one per vehicle; default: the seeds of their previous reset, at first each config's) seed their
        sensor noise (``default_rng(seed)``), fault
        (``SeedSequence(seed).spawn``, as :meth:`FaultSchedule.reset`) and wind (``SeedSequence([seed, 1])``)
        streams: three independent streams.
        ``faults`` (one schedule per vehicle) replaces their fault schedules for the next run. The observers'
        channels (:attr:`channels`) are fixed at construction: faults on other channels are injected but neither
        estimated nor compensated.
        """
        ids = np.arange(self.n) if ids is None else np.asarray(ids, dtype=int)
        seeds = [self.seeds[i] for i in ids] if seeds is None else [int(s) for s in seeds]
        if len(seeds) != len(ids) or (faults is not None and len(faults) != len(ids)):
            raise ValueError(f"ClosedLoop.reset: need one seed and one fault schedule per vehicle of ids ({len(ids)})")
        if faults is not None:
            for j, i in enumerate(ids.tolist()):
                check_rotor_faults(
                    faults[j], self.n_rotors, self.configs[i].vehicle_name, where=f"ClosedLoop.reset: faults[{j}]"
                )
        for j, i in enumerate(ids.tolist()):
            self.seeds[i] = seeds[j]
            if faults is not None:
                self.schedules[i] = faults[j]
        if self._oracle is not None:
            for i in ids.tolist():
                oracle = self.configs[i].reallocate == "oracle"
                self._oracle[i] = _known_rotor_losses(self.schedules[i]) if oracle else ()
                if i in self._isolators:
                    self._isolators[i].reset()
                    self._dropped[i] = None
            self._oracle_rows = [i for i in range(self.n) if self._oracle[i] or i in self._isolators]
        if faults is None:
            self.faults.reset(ids, seeds)
        else:
            self.faults.set_schedules(ids, faults, seeds)
        self.plant.reset(ids)
        if len(ids) < self.n:
            self.controller.reset(ids)
        else:
            self.controller.reset()  # every vehicle: the Controller protocol's plain reset()
        if self.position_hold is not None:
            self.position_hold.reset(ids if len(ids) < self.n else None)
        if self.altitude is not None:
            self.altitude.reset(ids if len(ids) < self.n else None)
            self._accel_noise.reset(ids, [np.random.SeedSequence([seed, _ACCEL_STREAM]) for seed in seeds])
        if self._noisy:
            self._noise.reset(ids, seeds)
            if self._aux_noise is not None:
                self._aux_noise.reset(ids, [np.random.SeedSequence([seed, _AUX_STREAM]) for seed in seeds])
        # the wind from a stream of its own: default_rng(seed) is the sensor noise's
        self.wind.reset(ids, [np.random.SeedSequence([seed, _WIND_STREAM]) for seed in seeds])
        for g in self._groups:
            mine = np.nonzero(np.isin(g.rows, ids))[0]
            if mine.size:
                g.observer.reset(x0=g.x0, ids=None if mine.size == len(g.rows) else mine)
        self.f_hat[ids] = 0.0
        self._pending = None  # a period begun and not ended (an interrupted step) is dropped
        self.k[ids] = 0
        self._k_max = int(self.k.max())
        self.terminated[ids] = None
        self._flying[ids] = True
        self._flying_changed()
        self._t = None
        self._psi[ids] = np.nan
        self._heading[ids] = 0.0
        if self._measured is not None:  # the others keep this period's measurement (drawn once per period)
            self._sense(ids)

    @property
    def t(self) -> np.ndarray:
        """(N,) time of each vehicle's next control period (s)."""
        return self.k * self.control_dt

    @property
    def active(self) -> np.ndarray:
        """(N,) bool: the vehicles still flying."""
        return self._flying.copy()

    @property
    def isolated(self) -> tuple[str | None, ...]:
        """Per vehicle, the rotor its allocation dropped on isolation (``rotorN``; "" for none yet), None for a
        vehicle that does not reallocate on isolation (``SimulationConfig.reallocate``)."""
        return tuple(
            None if i not in self._isolators else ("" if self._dropped[i] is None else f"rotor{self._dropped[i] + 1}")
            for i in range(self.n)
        )

    @property
    def all_active(self) -> bool:
        """Whether every vehicle is still flying."""
        return bool(self._flying.all())

    def stop(self, mask: np.ndarray, reason: str) -> None:
        """Terminate the still-flying vehicles of the (N,) bool ``mask`` with ``reason``."""
        hit = mask & self._flying
        if hit.any():
            self.terminated[hit] = reason
            self._flying &= ~hit
            self._flying_changed()

    def _flying_changed(self) -> None:
        """Refresh the bools of :attr:`_flying` that each period reads (after stop() or reset() changed it)."""
        self._all_flying = bool(self._flying.all())
        self._any_flying = bool(self._flying.any())

    def _time(self) -> np.ndarray:
        """:attr:`t` of the current period, computed once per period (for the fault bank and the record)."""
        if self._t is None:
            self._t = self.k * self.control_dt
        return self._t

    @property
    def _t_max(self) -> float:
        """max(:attr:`t`) (s), from the Python int of the latest k: float(k) dt, the same product NumPy forms (and
        k dt is monotonic in k), without an array operation each period."""
        return self._k_max * self.control_dt

    # ------------------------------------------------------------------ one period
    def measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, y_f, f_s) of the current period, (N, :attr:`width`) each: true output, measured output (noise and
        sensor faults) and the sensor faults, on [z, phi, theta, psi] (and x, y, z_baro, psi_mag when any vehicle flies
        them). Drawn once per period: calling it again before :meth:`step` returns the same."""
        if self._measured is None:
            self._measured = self._sense(None)
        return self._measured

    def _sense(self, rows: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measure every vehicle, or update the cached measurement of vehicles ``rows`` (after their reset)."""
        qpos = self.plant.qpos
        y = np.empty((self.n, self.width))
        # z and the attitude, with a continuous yaw (the linear observer, and a yaw rate seen by the controllers,
        # must not see the 2 pi jump when the vehicle turns past +-pi; after a reset psi_prev is NaN: as measured)
        kernels.attitude_output(qpos, self._psi, y)
        if self.width > 4:  # the position fix in the heading frame, the barometer and the magnetometer
            dx, dy = qpos[:, 0] - self._start[:, 0], qpos[:, 1] - self._start[:, 1]
            c, s = np.cos(self._heading), np.sin(self._heading)
            y[:, 4], y[:, 5] = c * dx + s * dy, -s * dx + c * dy
            y[:, 6], y[:, 7] = y[:, 0], y[:, 3]
        if rows is None:
            self._psi = y[:, 3].copy()
            noisy = y + self._noise_std * self._draw_noise(None) if self._noisy else y
            t_max = self._t_max
            if self.faults.idle(ChannelGroup.SENSOR, t_max):
                return y, noisy.copy() if noisy is y else noisy, np.zeros(y.shape)
            return (y, *self.faults.apply(ChannelGroup.SENSOR, self._time(), noisy, t_max=t_max))
        self._psi[rows] = y[rows, 3]
        noisy = y.copy()
        if self._noisy:
            noisy[rows] += self._noise_std[rows] * self._draw_noise(rows)
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        y_f, f_s = self.faults.apply(ChannelGroup.SENSOR, self.t, noisy, rows=mask)
        cached = self._measured
        for old, new in zip(cached, (y, y_f, f_s), strict=True):
            old[rows] = new[rows]
        return cached

    def _draw_noise(self, rows: np.ndarray | None) -> np.ndarray:
        """Standard normals for the measured vector of ``rows`` (default all): the paper's four outputs from their
        stream, the optional sensors from theirs."""
        draw = self._noise.draw(rows)
        return draw if self._aux_noise is None else np.hstack([draw, self._aux_noise.draw(rows)])

    def controller_view(self) -> np.ndarray:
        """y_c of the current period, (N, :attr:`width`): the measurement after FTC output compensation, with the
        altitude filter's estimate in place of z where the altitude is noisy (its first four columns are what the
        controllers see). Calling it again in the same period gives the same (the filter's estimate of a period's
        measurement does not change its state twice)."""
        _, y_f, _ = self.measure()
        y_c = y_f
        for g in self._groups:
            if g.compensator.enabled and len(g.compensator.sensor_indices):
                if g.all_rows:  # the one group: its compensated copy is y_c
                    y_c = g.compensator.output(y_f, self.f_hat[:, g.cols])
                    continue
                y_c = y_c.copy() if y_c is y_f else y_c
                y_c[g.rows] = g.compensator.output(y_f[g.rows], self.f_hat[g.rows][:, g.cols])
        if self.altitude is not None:  # the controllers see the altitude estimate where the altitude is noisy
            y_c = y_c.copy() if y_c is y_f else y_c
            y_c[:, 0] = self.altitude.estimate(y_c[:, 0])
        return y_c

    def step(
        self,
        reference: np.ndarray,
        *,
        override: dict[int, np.ndarray | float] | None = None,
        command: dict[int, np.ndarray | float] | np.ndarray | None = None,
        keep: Sequence[str] | None = None,
    ) -> dict:
        """One control period with set-points ``reference`` ((N, 4) or (4,) for all); returns what was measured
        and applied, one (N, ...) array per signal of :data:`RECORDED`.

        ``override`` replaces the controller's virtual acceleration of some channels ({index: v}, index 0-3 of
        [z, phi, theta, psi]; v (N,) or one number; m/s^2 or rad/s^2): the hook through which an agent drives an
        axis. ``command`` replaces channels of the generalised input u after eq (27) ({index: u}, index 0-3 of
        [T, tau_phi, tau_theta, tau_psi]; N, N m; or an (N, 4) array: all four): the hook of an agent that commands
        thrust or torques (or, through
        :meth:`quadsim.physics.mixer.Mixer.wrench`, the rotor thrusts); FTC input compensation, actuator faults, the
        mixer's saturation and rotor faults act on it as on the controller's. ``keep`` names the signals of
        :data:`RECORDED` to return (default: all; ``()`` for none, the cheapest). Terminated vehicles are not stepped
        (their rows repeat their last state); stepping when every vehicle has terminated raises RuntimeError.

        Later periods do not write into the returned arrays, but some are the loop's own within the period (the
        cached measurement: ``y_true``, ``y_meas``) or read-only zeros (``f_actuator`` before any actuator fault,
        ``wind`` in still air): copy one before changing it.

        It is :meth:`begin_period` (sensing, control, FTC, faults, mixer: the rotor commands set), the period's
        physics (:meth:`advance`) and :meth:`end_period` (observer, estimators, termination); a caller that steps the
        physics itself (the ``dm_control`` suite) calls the two halves around its own step.
        """
        record = self.begin_period(reference, override=override, command=command, keep=keep)
        self.advance()
        self.end_period()
        return record

    def begin_period(
        self,
        reference: np.ndarray,
        *,
        override: dict[int, np.ndarray | float] | None = None,
        command: dict[int, np.ndarray | float] | np.ndarray | None = None,
        keep: Sequence[str] | None = None,
    ) -> dict:
        """The first half of :meth:`step` (same arguments and return): everything before the period's physics."""
        if self._pending is not None:
            raise RuntimeError("ClosedLoop.begin_period: the previous period was not ended (call end_period())")
        if not self._any_flying:
            raise RuntimeError(f"every vehicle has terminated ({self.terminated.tolist()}); call reset()")
        n, plant = self.n, self.plant
        t_max = self._t_max
        y, y_f, f_s = self.measure()
        y_c = self.controller_view()
        y_c4 = y_c if self.width == 4 else y_c[:, :4]
        r = np.empty((n, 4))  # the set-points, one row per vehicle: a copy of ``reference`` that the record owns
        r[...] = reference
        if self.position_hold is not None:  # the outer loop sets roll and pitch from the position fix
            c, s = np.cos(self._heading), np.sin(self._heading)
            hx, hy = self._hold[:, 0], self._hold[:, 1]
            target = np.stack([c * hx + s * hy, -s * hx + c * hy], axis=1)
            tilt = self.position_hold.tilt_reference(target, y_c[:, 4:6])
            r[self._holding, 1:3] = tilt[self._holding]
        rates = {}
        if self._rates:  # z's rate term from the filter's climb rate; NaN: the controller differentiates y there
            rates = {"rates": np.full((n, 4), np.nan)}
            rates["rates"][self._climb, 0] = self.altitude.climb_rate()[self._climb]
        if self._gyro:  # the IMU's gyro: the body rates of the state the period starts from
            rates["gyro"] = plant.qvel[:, 3:6].copy()
        if self._state_in:  # the true state [p, q (wxyz), v, omega] the period starts from
            rates["state"] = np.concatenate([plant.qpos[:, 0:7], plant.qvel[:, 0:6]], axis=1)
        if self._faults_in:  # the observer's estimates of [T, tau_phi, tau_theta, tau_psi]
            rates["fault_estimates"] = self.f_hat[:, :4].copy()
        idle = self.faults.idle(ChannelGroup.ACTUATOR, t_max)
        chain = self._control_chain(r, y_c4, override, command, idle) if self._chain else None
        if chain is not None:  # the stages below in one compiled call, the same kernels and numbers
            u_cmd, u, requested, clipped, nans = chain
        elif self.command_level == "virtual_acceleration":
            v = np.asarray(self.controller.virtual_acceleration(r, y_c4, **rates), dtype=float).reshape(n, 4)
            if override:
                v = v.copy()
                for i, value in override.items():
                    v[:, i] = value
            u_cmd = generalised_input(v, y_c4[:, 1:], self.params)
            if self._any_coupled:  # products of inertia: tau = J v + omega x J omega (the IMU's gyro)
                rows = self._coupled
                u_cmd[rows, 1:] = coupled_torques(v[rows, 1:], self._inertia[rows], plant.qvel[rows, 3:6])
        else:
            if override:
                raise ValueError(
                    f"ClosedLoop.step: override sets virtual accelerations, which a controller of command_level "
                    f"{self.command_level!r} does not make; use command= (channels of u) instead"
                )
            u_cmd = self._command_input(self.controller.command(r, y_c4, **rates))
        if chain is None:
            if isinstance(command, np.ndarray):  # all four channels
                u_cmd = np.array(np.broadcast_to(command, (n, 4)), dtype=float)
            elif command:
                u_cmd = u_cmd.copy()
                for i, value in command.items():
                    u_cmd[:, i] = value
            u = u_cmd
            for g in self._groups:
                if g.compensator.enabled and len(g.compensator.actuator_indices):
                    if g.all_rows:  # the one group: its compensated copy is u
                        u = g.compensator.input(u_cmd, self.f_hat[:, g.cols])
                        continue
                    u = u.copy() if u is u_cmd else u
                    u[g.rows] = g.compensator.input(u_cmd[g.rows], self.f_hat[g.rows][:, g.cols])
        if idle:
            u_f, f_a = u, self._no_fault
        else:
            u_f, f_a = self.faults.apply(ChannelGroup.ACTUATOR, self._time(), u, t_max=t_max)
        # the rotors of the flown vehicle saturate: min(max(f, f_min), f_max) (compiled; with the count of NaNs)
        if chain is not None and idle:  # mixed and saturated in the chain
            pass
        elif chain is not None:  # eq (26) and the limits after the actuator faults, compiled as in the chain
            requested, clipped = np.empty((n, self.n_rotors)), np.empty((n, self.n_rotors))
            nans = kernels.mix_saturate(self._inverse, u_f, self._thrust_lo, self._thrust_hi, requested, clipped)
        elif self._allocators is None:  # plus quads, no reallocation: eq (26), today's arithmetic
            requested = self.mixer.thrusts(u_f)
            clipped, nans = self._saturate(requested)
        else:
            requested, clipped = self._allocate(u_f)
            clipped, nans = self._saturate(clipped)
        if self.faults.idle(ChannelGroup.ROTOR, t_max):
            faulty = thrusts = clipped
        else:
            faulty, _ = self.faults.apply(ChannelGroup.ROTOR, self._time(), clipped, t_max=t_max)
            # A rotor fault (e.g. stuck at a value) may leave the limits: clip again and report it with the mixer's.
            thrusts, nans = self._saturate(faulty)
        wind = self.wind.sample() if self.wind.windy else self._still_air
        if self.wind.windy:
            plant.set_external_force(self._drag * wind)  # wind_force(w, params) of quadsim.simulation.disturbances
        record = {}
        keys = RECORDED if keep is None else keep
        if keys:  # keep=() (a throughput run, the envs' few signals) builds no more than it returns
            signals = {
                "euler": y[:, 1:4], "reference": r, "y_true": y, "y_meas": y_f, "y_control": y_c, "u_cmd": u_cmd,
                "u": u, "u_applied": u_f, "thrusts": thrusts, "f_actuator": f_a, "f_sensor": f_s, "wind": wind,
            }  # fmt: skip
            for key in keys:  # copies only for what is asked for
                if key in signals:
                    record[key] = signals[key]
                elif key == "t":
                    record[key] = self._time()
                elif key == "saturation":
                    record[key] = (requested - clipped) + (faulty - thrusts)
                elif key == "f_hat":
                    record[key] = self.f_hat.copy()
                else:  # the state before this period's physics: position, quat, velocity, body_rates
                    record[key] = self._state_signal(key)
        # A vehicle whose command went non-finite stops here; the others are stepped. The thrusts are NaN or within
        # the rotor limits (clipped above): one count of NaNs in the usual case, the per-vehicle test only when some
        # row has one.
        if nans:
            self.stop(~np.isfinite(thrusts.sum(axis=1)), "non-finite state")
        step = self._flying.copy()
        ids = None if self._all_flying else np.nonzero(step)[0]
        if ids is None:
            plant.apply_thrusts(thrusts, checked=True)
        elif ids.size:
            plant.apply_thrusts(thrusts[ids], ids, checked=True)
        climb = plant.qvel[:, 2].copy() if self.altitude is not None else None
        self._pending = (ids, step, u, y_f, y_c, climb)
        return record

    def _setup_chain(self) -> None:
        """Whether the control stages of a period run as one :func:`~quadsim.kernels.control_chain` call (the same
        kernels as the stages one by one, the same numbers): plus quads with the mixer, the default PID at the
        virtual-acceleration level with no estimated rates, no products of inertia, and FTC input compensation in one
        group of every vehicle or none; and the constant arrays it takes."""
        controller = self.controller
        compensating = [g for g in self._groups if g.compensator.enabled and len(g.compensator.actuator_indices)]
        self._chain = (
            type(controller) is AttitudeAltitudePID
            and self.command_level == "virtual_acceleration"
            and not self._rates
            and self._allocators is None
            and not self._any_coupled
            and (not compensating or (len(compensating) == 1 and compensating[0].all_rows))
        )
        if not self._chain:
            return
        if compensating:
            g = compensating[0]
            actuators = g.compensator.actuator_indices
            self._ftc_u = np.ascontiguousarray(actuators, dtype=np.int64)
            self._ftc_f = np.ascontiguousarray(g.columns[: len(actuators)], dtype=np.int64)
        else:
            self._ftc_u = self._ftc_f = np.zeros(0, dtype=np.int64)
        self._inverse = next(c for a, c in self.mixer._contiguous if a is self.mixer.inverse)
        self._no_mask, self._all_mask = np.zeros(4, dtype=bool), np.ones(4, dtype=bool)
        self._no_values = np.zeros((self.n, 4))

    def _setup_end_chain(self) -> None:
        """Whether the end of a period whose vehicles were all stepped runs as one
        :func:`~quadsim.kernels.end_chain` call (the same kernels as the stages one by one): one observer of every
        vehicle on the measured outputs (or none), no altitude filter, no optional sensors, no online isolation.
        ``_end_chain`` is None where it does not, else the observer group (or False: no observer)."""
        groups = self._groups
        simple = self.altitude is None and not self._feeds_z and self.width == 4 and not self._isolators
        if not simple or len(groups) > 1 or (groups and not (groups[0].all_rows and groups[0].outputs is None)):
            self._end_chain = None
            return
        self._end_chain = groups[0] if groups else False
        self._end_columns = np.ascontiguousarray(groups[0].columns, dtype=np.int64) if groups else np.zeros(0, int)

    def _end_period_compiled(self, u: np.ndarray, y_f: np.ndarray, step: np.ndarray) -> bool:
        """:meth:`end_period` of a period whose vehicles were all stepped, in one compiled call; False (nothing done)
        where the observer's update is more than the kernel does (:meth:`PIObserver.kernel_arrays`)."""
        g = self._end_chain
        arrays = g.observer.kernel_arrays() if g else None
        if g and arrays is None:
            return False
        update, xi, u_trim, no = arrays if g else (_NO_MATRIX, _NO_MATRIX, _NO_VECTOR, 0)
        xi_out = np.empty(xi.shape)
        non_finite, crash, flip, away = self._termination_rows
        bad = kernels.end_chain(bool(g), update, xi, np.ascontiguousarray(u), u_trim, np.ascontiguousarray(y_f),
                                xi_out, no, self.f_hat, self._end_columns, self.k, self.plant.qpos, self.plant.qvel,
                                self._start, self._fly_away3, self._limited, CRASH_HEIGHT, non_finite, crash, flip,
                                away)  # fmt: skip
        if g:
            g.observer.take_estimates(xi_out)
        self._k_max += 1
        self._t = None
        self._measured = None
        self._stop_terminated(step, bad)
        return True

    def _hooks(self, hook: dict | np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(mask (4,), values (N, 4)) of an override or command hook ({index: value}, or an (N, 4) array of all
        four) for the control chain."""
        if isinstance(hook, np.ndarray):
            if hook.shape == (self.n, 4) and hook.dtype == np.float64 and hook.flags.c_contiguous:
                return self._all_mask, hook  # an action mode's (N, 4) command, as it is
            return self._all_mask, np.ascontiguousarray(np.broadcast_to(hook, (self.n, 4)), dtype=float)
        if not hook:
            return self._no_mask, self._no_values
        mask, values = np.zeros(4, dtype=bool), np.empty((self.n, 4))
        for i, value in hook.items():
            mask[i] = True
            values[:, i] = value
        return mask, values

    def _control_chain(self, r, y_c4, override, command, mix):
        """(u_cmd, u, requested, clipped, nans) of the period from :func:`~quadsim.kernels.control_chain`, or None
        where the PID's state has another shape (then the stages run one by one); ``requested`` and ``clipped`` are
        None when not ``mix`` (actuator faults act between u and the mixer)."""
        pid = self.controller.pid
        arrays = pid.kernel_arrays((self.n, 4))
        if arrays is None:
            return None
        n, params = self.n, self.params
        v, saturated = np.empty((n, 4)), np.empty((n, 4), dtype=bool)
        u_cmd, u = np.empty((n, 4)), np.empty((n, 4))
        requested, clipped = (np.empty((n, self.n_rotors)), np.empty((n, self.n_rotors))) if mix else (v, v)
        o_mask, o_values = self._hooks(override)
        c_mask, c_values = self._hooks(command)
        nans = kernels.control_chain(r, np.ascontiguousarray(y_c4), *arrays, v, saturated, o_mask, o_values, params.m,
                                     params.g, params.inertia, MIN_TILT_COSINE, c_mask, c_values, u_cmd, self._ftc_u,
                                     self._ftc_f, self.f_hat, u, mix, self._inverse, requested, self._thrust_lo,
                                     self._thrust_hi, clipped)  # fmt: skip
        pid.saturated = saturated
        return u_cmd, u, (requested if mix else None), (clipped if mix else None), nans

    def _command_input(self, c) -> np.ndarray:
        """u = [T, tau] (N, 4) of a command-level controller's command ``c``: [T, omega*] through the rate loop
        (thrust_rates), or u = B f of rotor thrusts f (rotors; the mixer's eq 8 on plus quads)."""
        width = 4 if self.command_level == "thrust_rates" else self.n_rotors
        what = "[T (N), p*, q*, r* (rad/s)]" if self.command_level == "thrust_rates" else "rotor thrusts (N)"
        try:
            c = np.asarray(c, dtype=float)
        except (TypeError, ValueError):
            c = None
        if c is None or c.shape != (self.n, width):
            got = "something that is not an array of numbers" if c is None else f"shape {c.shape}"
            raise ValueError(
                f"{type(self.controller).__name__}.command (command_level {self.command_level!r}) must return "
                f"({self.n}, {width}) {what}, got {got}"
            )
        if self.command_level == "thrust_rates":
            u = np.empty((self.n, 4))
            u[:, 0] = c[:, 0]
            u[:, 1:] = self.rate_loop.torques(c[:, 1:], self.plant.qvel[:, 3:6])
            return u
        if self.quad_path:
            return self.mixer.wrench(c)
        if self._effectiveness is None:  # (N, 4, R) of each vehicle's design airframe, made on first use
            self._effectiveness = np.ascontiguousarray([cfg.design.effectiveness() for cfg in self.configs])
        return kernels.matrix_product(self._effectiveness, c, self._effectiveness)

    def _saturate(self, thrusts: np.ndarray) -> tuple[np.ndarray, int]:
        """(min(max(f, f_min), f_max), how many of them are NaN) for rotor thrusts ``thrusts`` (N, R) (N)."""
        out = np.empty((self.n, self.n_rotors))
        nans = kernels.saturate(np.asarray(thrusts, dtype=float), self._thrust_lo, self._thrust_hi, out)
        return out, nans

    def advance(self) -> None:
        """The physics of the period begun by :meth:`begin_period`: ``control_dt / physics_dt`` plant steps of the
        vehicles still flying."""
        ids = self._pending[0]
        if ids is None or ids.size:
            self.plant.step(self._substeps, ids)

    def end_period(self) -> None:
        """The second half of :meth:`step`, after the period's physics: the observers and estimators take the
        period's input and measurement, the clock advances and crashed, flipped, flown-away or non-finite vehicles
        stop."""
        if self._pending is None:
            raise RuntimeError("ClosedLoop.end_period: no period was begun (call begin_period())")
        ids, step, u, y_f, y_c, climb = self._pending
        self._pending = None
        plant = self.plant
        if ids is None and self._end_chain is not None and self._end_period_compiled(u, y_f, step):
            return
        if self.altitude is not None:  # the IMU's delta-velocity over the period: the filter's input
            noise = self.altitude.sigma_a * self._accel_noise.draw()[:, 0]
            self.altitude.update((plant.qvel[:, 2] - climb) / self.control_dt + noise)
        if self._feeds_z:  # the observers see the altitude the controllers see: the filter's estimate
            y_f = y_f.copy()
            y_f[self._fed_z, 0] = y_c[self._fed_z, 0]
        for g in self._groups:
            y_o = (
                y_f if g.outputs is None and self.width == 4 else y_f[:, g.outputs if g.outputs is not None else _PAPER]
            )
            if g.all_rows:
                self.f_hat[:, g.cols] = g.observer.update(u, y_o)[1]
            else:
                self.f_hat[np.ix_(g.rows, g.columns)] = g.observer.update(u[g.rows], y_o[g.rows])[1]
        for i, isolator in self._isolators.items():  # the isolation of the estimates the next period flies on
            if step[i] and self._dropped[i] is None:  # until a rotor is dropped (rotor1 is index 0)
                held = isolator.update(self.f_hat[i, self._isolated_columns[i]])
                if held.startswith("rotor"):  # reallocated from the next period on: the estimate restarts
                    self._dropped[i] = int(held[len("rotor") :]) - 1
                    self._clear_fault_estimates(i)
        if self.width > 4:  # the next fix's frame: the heading the controllers saw (FTC-compensated)
            self._heading = y_c[:, 3].copy()
        if ids is None:  # every vehicle was stepped
            self.k += _ONE_PERIOD
            self._k_max += 1
        else:
            self.k[step] += 1
            self._k_max = int(self.k.max())
        self._t = None
        self._measured = None
        self._terminate(step)

    # ------------------------------------------------------------------ allocation
    def _setup_allocation(self) -> None:
        """The allocation of each vehicle: eq (26) for plus quads (today's arithmetic), an
        :class:`~quadsim.physics.allocation.Allocator` of its airframe otherwise, and of the known-failed rotors under
        ``reallocate`` (:class:`SimulationConfig`)."""
        configs = self.configs
        self._reallocating = np.array([c.reallocate is not None for c in configs])
        #: Per vehicle, the (rotor index, rotor_off spec) pairs the oracle knows (set by reset), or None: no oracle.
        self._oracle: list[tuple] | None = [()] * self.n if self._reallocating.any() else None
        self._oracle_rows: list[int] = []
        #: The Allocators made so far, by (airframe index, failed rotors); None: plus quads, eq (26) only.
        self._allocators: dict | None = None if self.quad_path and self._oracle is None else {}
        if self._allocators is None:
            return
        # the airframe each vehicle is allocated on (its design), as an index into the distinct ones
        distinct: dict[Airframe, int] = {}
        airframes = [c.design if not c.quad_path else Airframe.from_quad_params(c.params) for c in configs]
        index = [distinct.setdefault(a, len(distinct)) for a in airframes]
        self._alloc_airframes = list(distinct)
        self._alloc_index = index
        self._base_groups = {}
        if not self.quad_path:  # every airframe vehicle is allocated, healthy unless the oracle knows better
            for i, j in enumerate(index):
                self._base_groups.setdefault(j, []).append(i)
            self._base_groups = {j: np.array(rows) for j, rows in self._base_groups.items()}

    def _allocator(self, airframe: int, failed: tuple[int, ...]) -> Allocator:
        """The Allocator of airframe ``airframe`` (an index of the distinct ones) with rotors ``failed`` (0-based)
        removed.

        Healthy: the redistributed pseudo-inverse (``rpi``, :mod:`quadsim.physics.allocation`). After a loss:
        ``rpi+lsq``, the bounded least-squares wrench where RPI leaves an error: on a hexacopter whose remaining
        rotors cannot hold yaw at hover (Du et al.'s ACAI < 0 with yaw, > 0 without: ``firefly_ppnnpn`` without
        rotor 5 or 6) RPI's greedy fixing loses thrust and tilt with yaw and the vehicle flips, the least-squares
        allocation gives up yaw torque and keeps it hovering (it spins; measured, ``tests/test_airframe_loop.py``).
        Yaw is given up outright when the others cannot set all four axes (rank 3: a quad after a loss); nothing is
        removed when they cannot even hold thrust and tilt."""
        key = (airframe, failed)
        alloc = self._allocators.get(key)
        if alloc is None:
            method = "rpi+lsq" if failed else "rpi"
            for axes in ((0, 1, 2, 3), (0, 1, 2)):
                try:
                    alloc = Allocator(self._alloc_airframes[airframe], failed=list(failed), axes=axes, method=method)
                    break
                except ValueError:
                    continue
            else:
                alloc = self._allocator(airframe, ())
            self._allocators[key] = alloc
        return alloc

    def _setup_isolation(self) -> None:
        """An :class:`~quadsim.simulation.isolation.OnlineIsolator` of each vehicle that reallocates on isolation,
        on its observer's channels and its design's effectiveness matrix B."""
        #: Per vehicle that reallocates on isolation (``reallocate="isolated"``), its isolator.
        self._isolators: dict[int, OnlineIsolator] = {}
        self._isolated_columns: dict[int, np.ndarray] = {}
        #: Per vehicle that reallocates on isolation, the rotor (0-based) dropped from its allocation, or None.
        self._dropped: dict[int, int | None] = {}
        for i, c in enumerate(self.configs):
            if c.reallocate != "isolated":
                continue
            design = c.design if not c.quad_path else Airframe.from_quad_params(c.params)
            names = [ch.value for ch in self.channels[i]]
            self._isolators[i] = OnlineIsolator(names, dt=self.control_dt, effectiveness=design.effectiveness())
            self._isolated_columns[i] = np.array([ALL_CHANNELS.index(ch) for ch in self.channels[i]])

    def _clear_fault_estimates(self, i: int) -> None:
        """Zero vehicle ``i``'s fault estimates (its observer's and :attr:`f_hat`'s): the allocation now flies
        around the rotor they blamed, so what they compensated is gone (FTC would otherwise subtract a stale
        estimate while the observer unlearns it)."""
        for g in self._groups:
            mine = np.nonzero(g.rows == i)[0]
            if mine.size:
                g.observer.clear_faults(mine)
        self.f_hat[i] = 0.0

    def _failed_now(self, i: int) -> tuple[int, ...]:
        """The rotors (0-based) vehicle ``i``'s allocation takes as failed at its current time (``reallocate``)."""
        if i in self._isolators:  # the rotor isolated so far, if one is
            rotor = self._dropped[i]
            return () if rotor is None else (rotor,)
        t = float(self.k[i]) * self.control_dt
        return tuple(sorted({rotor for rotor, spec in self._oracle[i] if spec.is_active(t)}))

    def _allocate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(requested, allocated) rotor thrusts (N, R) for the wrenches ``u`` (N, 4): the unconstrained solution and
        what the allocation makes within the rotor limits (their difference is the saturation record)."""
        moved: dict[tuple[int, tuple[int, ...]], list[int]] = {}
        for i in self._oracle_rows:
            failed = self._failed_now(i)
            if failed:
                moved.setdefault((self._alloc_index[i], failed), []).append(i)
        if self.quad_path:  # eq (26) for every plus quad, an Allocator where a rotor is known to have failed
            requested = self.mixer.thrusts(u)
            applied = np.minimum(np.maximum(requested, self._thrust_lo), self._thrust_hi)
        elif not moved and len(self._base_groups) == 1:  # one airframe, no known loss: one call for every row
            return self._allocator(next(iter(self._base_groups)), ()).thrusts(u)
        else:
            requested = np.empty((self.n, self.n_rotors))
            applied = np.empty((self.n, self.n_rotors))
            taken = np.zeros(self.n, dtype=bool)
            for rows in moved.values():
                taken[rows] = True
            for j, rows in self._base_groups.items():
                rows = rows[~taken[rows]] if moved else rows
                if rows.size:
                    requested[rows], applied[rows] = self._allocator(j, ()).thrusts(u[rows])
        for (j, failed), rows in moved.items():
            requested[rows], applied[rows] = self._allocator(j, failed).thrusts(u[rows])
        return requested, applied

    def _state_signal(self, key: str) -> np.ndarray:
        """A copy of the state signal ``key`` of :data:`RECORDED` (position, quat, velocity, body_rates), (N, ...)."""
        array, columns = _STATE_SIGNALS[key]
        return getattr(self.plant, array)[:, columns].copy()

    def _terminate(self, stepped: np.ndarray) -> None:
        """Mark the vehicles stepped this period that crashed, flipped, flew away or went non-finite."""
        # non-finite, crash, flip (body z . world z = 1 - 2 (x^2 + y^2) <= 0) and fly-away (some axis of the offset
        # from the start beyond the limit), compiled over the vehicles: kernels.termination
        non_finite, crash, flip, away = self._termination_rows  # (N,) bool each, written by the kernel each period
        bad = kernels.termination(self.plant.qpos, self.plant.qvel, self._start, self._fly_away3, self._limited,
                                  CRASH_HEIGHT, non_finite, crash, flip, away)  # fmt: skip
        self._stop_terminated(stepped, bad)

    def _stop_terminated(self, stepped: np.ndarray, bad: int) -> None:
        """Stop the vehicles of ``stepped`` that the termination kernel's masks (``bad`` of them failing some test)
        or MuJoCo's instability warnings (non-finite state) condemn."""
        non_finite, crash, flip, away = self._termination_rows
        failed = self.plant.failed()
        # np.count_nonzero: a direct C call, several times cheaper than .any() on a few vehicles
        if not bad and not np.count_nonzero(failed):
            return
        non_finite = non_finite | failed
        away = away if self._limited else None
        for mask, reason in (
            (non_finite, "non-finite state"),
            (crash, "crash: hit the floor"),
            (flip, "flip: body z points down"),
        ):
            self.stop(stepped & mask, reason)
        for limit in np.unique(self._fly_away[away & stepped]) if away is not None else ():
            self.stop(stepped & away & (self._fly_away == limit), f"fly-away: more than {limit:g} m from the start")


_PAPER = np.arange(4)
_NO_MATRIX, _NO_VECTOR = np.zeros((0, 0)), np.zeros(0)  # kernels.end_chain's observer arrays where none runs


def _known_rotor_losses(schedule: FaultSchedule) -> tuple[tuple[int, object], ...]:
    """The (rotor index, spec) pairs of the schedule's ``rotor_off`` faults: what ``reallocate="oracle"`` knows."""
    return tuple(
        (f.target.index, f)
        for f in schedule.faults
        if f.target.group is ChannelGroup.ROTOR and f.kind is FaultKind.ROTOR_OFF
    )


@functools.lru_cache(maxsize=64)
def _observer_design(
    params: QuadParams,
    dt: float,
    act: tuple[Channel, ...],
    sen: tuple[Channel, ...],
    model: str = "paper",
    outputs: tuple[str, ...] = PAPER_SENSORS,
    method: str = "place",
    noise: tuple[float, ...] | None = None,
    altitude: float | None = None,
):
    """PI observer gains for the linear model (``model``, measuring ``outputs``) and fault channels by ``method``
    (``kalman``: the two-rate design weighted by the outputs' ``noise``, with z the altitude filter's estimate of
    an altitude of noise ``altitude`` (m) where that is what the observer is fed), computed once per process (the
    design is immutable)."""
    plant = linear_model(params, dt=dt, model=model, outputs=None if model == "paper" else outputs)
    system = augment(plant, actuator_channels=act, sensor_channels=sen)
    if method == "kalman":
        return noise_weighted_design(system, noise, altitude_std=altitude)
    return design_pi_observer(system, method=method)


#: tqdm's bar for simulated seconds: "12.30/100.00 sim-s" rounded to the 10-ms control period, not the float
#: sum of periods ("36.910000000000004/100.0").
SIM_SECONDS_BAR = "{l_bar}{bar}| {n:.2f}/{total:.2f}{unit} [{elapsed}<{remaining}, {rate_fmt}]"


def simulate_batch(
    configs: Sequence[SimulationConfig],
    reference: Reference | np.ndarray | None = None,
    *,
    controller=None,
    record: Sequence[str] | None = None,
    nthread: int = 0,
    progress: bool = False,
) -> list[Rollout]:
    """Fly every config in one batch from the hover keyframe; one :class:`Rollout` per config, in order.

    Parameters
    ----------
    configs
        One :class:`SimulationConfig` per vehicle (shared physics and control periods). Each flies its own
        ``duration`` and stops early if it crashes, flips, flies away or goes non-finite.
    reference
        Set-points: a function t -> (4,) or (N, 4), an (N, 4) or (4,) array, or None (hover at 1 m).
    controller
        A :class:`~quadsim.control.protocols.Controller` for all N vehicles (default: PID).
    record
        The signals of :data:`RECORDED` to keep (default: all); the others are empty arrays in the rollouts. A
        throughput run records ``()`` and still gets the termination and the flown time of each vehicle.
    nthread
        Threads of the physics batch (0: all CPUs).
    progress
        A tqdm progress bar over the control periods.
    """
    keep = RECORDED if record is None else tuple(record)
    unknown = sorted(set(keep) - set(RECORDED))
    if unknown:
        raise ValueError(f"simulate_batch: record names unknown signals {unknown}; allowed: {list(RECORDED)}")
    configs = list(configs)
    layouts = [model_layout(c.plant) for c in configs]
    if len(set(layouts)) > 1:  # one batch per model layout (one mujoco.batch.Batch holds one), results in order
        if controller is not None:
            raise ValueError(
                "simulate_batch: configs of several model layouts (rotors, flywheel, motor lag) fly as separate "
                "batches, which one controller for all of them cannot serve; give controller=None or one layout"
            )
        groups: dict[tuple, list[int]] = {}
        for i, layout in enumerate(layouts):
            groups.setdefault(layout, []).append(i)
        out: list[Rollout | None] = [None] * len(configs)
        for rows in groups.values():
            part = simulate_batch(
                [configs[i] for i in rows], _reference_rows(reference, rows), record=record, nthread=nthread,
                progress=progress,
            )  # fmt: skip
            for i, rollout in zip(rows, part, strict=True):
                out[i] = rollout
        return out
    loop = ClosedLoop(configs, controller=controller, nthread=nthread)
    if reference is None:
        reference = constant_reference()
    if callable(reference):
        ref_of = reference
    else:
        fixed = np.asarray(reference, dtype=float)
        ref_of = lambda _t: fixed  # noqa: E731
    periods = np.array([round(c.duration / loop.control_dt) for c in loop.configs])
    horizon_len = int(periods.max())
    store: dict[str, np.ndarray] = {}
    ends = set(periods.tolist())
    horizon = range(horizon_len)
    if progress:
        from tqdm import tqdm

        horizon = tqdm(
            horizon, desc="simulating", unit=" sim-s", unit_scale=loop.control_dt, mininterval=0.5,
            bar_format=SIM_SECONDS_BAR,
        )  # fmt: skip
    for k in horizon:
        if k in ends:
            loop.stop(periods <= k, _DONE)  # flew its whole duration: stop stepping it
        if not loop._any_flying:  # loop.active.any() without the copy and the reduction, once per period
            break
        rec = loop.step(ref_of(k * loop.control_dt), keep=keep)
        for key in keep:
            value = rec[key]
            if value.ndim != 2:  # t: (N,) -> (N, 1)
                value = value.reshape(loop.n, -1)
            rows = store.get(key)
            if rows is None:  # (K, N, width): memory 8 bytes x K x N x width per recorded signal
                rows = store[key] = np.zeros((horizon_len, loop.n, value.shape[1]))
            rows[k] = value
    flown = loop.k.copy()  # each vehicle's periods: it is stepped from k = 0 until it stops
    reasons = [None if r == _DONE else r for r in loop.terminated.tolist()]
    out = []
    for i, config in enumerate(loop.configs):
        arrays = {key: store[key][: flown[i], i] if key in store else np.zeros((0, 1)) for key in RECORDED}
        cols = [ALL_CHANNELS.index(c) for c in loop.channels[i]]
        if "f_actuator" in store and "f_sensor" in store:
            f_true = np.hstack([arrays["f_actuator"], arrays["f_sensor"]])[:, cols]
        else:
            f_true = np.zeros((0, len(cols)))
        out.append(
            Rollout(
                t=arrays["t"].reshape(-1),
                **{k: arrays[k] for k in RECORDED if k not in ("t", "f_hat")},
                f_true=f_true,
                f_hat=arrays["f_hat"][:, cols] if "f_hat" in store else np.zeros((0, len(cols))),
                channels=tuple(c.value for c in loop.channels[i]),
                terminated=reasons[i],
                meta={
                    "faults": loop.schedules[i].name,
                    "observer": config.observer,
                    "ftc": config.ftc,
                    "seed": config.seed,
                    "flown_periods": int(flown[i]),
                    **_airframe_meta(config),
                },
            )
        )
    return out


def _reference_rows(reference: Reference | np.ndarray | None, rows: list[int]) -> Reference | np.ndarray | None:
    """The set-points of vehicles ``rows`` of a batch's ``reference`` (one for all, or a row per vehicle)."""
    if reference is None:
        return None

    def pick(r):
        r = np.asarray(r, dtype=float)
        return r[rows] if r.ndim == 2 else r

    return (lambda t: pick(reference(t))) if callable(reference) else pick(reference)


def _airframe_meta(config: SimulationConfig) -> dict:
    """The rollout metadata of an airframe config: its name, rotors, motor lag and reallocation (none without)."""
    if config.airframe is None:
        return {}
    flown = config.flown_airframe
    return {
        "airframe": flown.name,
        "rotors": flown.n_rotors,
        "motor_lag": [flown.tau_up, flown.tau_down] if flown.motor_lagged else None,
        "reallocate": config.reallocate,
    }


def simulate(
    config: SimulationConfig,
    reference: Reference | None = None,
    *,
    controller=None,
    record: Sequence[str] | None = None,
    progress: bool = False,
) -> Rollout:
    """Fly ``config`` from the hover keyframe; stop early if the vehicle crashes, flips, flies away or goes
    non-finite. The one-vehicle case of :func:`simulate_batch` (same arguments)."""
    return simulate_batch([config], reference, controller=controller, record=record, nthread=1, progress=progress)[0]
