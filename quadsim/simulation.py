"""The closed loop on the MuJoCo plant: one loop for scenarios, experiments and (later) the Gymnasium env.

One control period k (DESIGN.md, "The data flow")::

    y_k    = [z, phi, theta, psi] of the plant          -> sensor faults (+ noise) -> y_f,k
    y_c    = y_f,k - f_s_hat,k                           (FTC, output side)
    u_cmd  = controller(reference(t_k), y_c)             (PID + eq 27)
    u_k    = u_cmd - f_a_hat,k                           (FTC, input side)
    u_f    = actuator faults(u_k)                        -> mixer eq (26), saturation reported
    thrust = rotor faults(mixer(u_f))                    -> MuJoCo ctrl, control_dt / physics_dt physics steps
    (x_hat, f_hat)_{k+1} = observer.update(u_k, y_f,k)   (PI observer, eq 33)

:func:`simulate` returns a :class:`Rollout` holding every signal of every period.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quadsim.agents.ftc import FaultTolerantCompensator
from quadsim.agents.pi_observer import PIObserver, design_pi_observer
from quadsim.agents.pid import AttitudeAltitudePID
from quadsim.augmented import augment
from quadsim.faults import Channel, ChannelGroup, FaultSchedule
from quadsim.linear_model import linear_model
from quadsim.model import HOVER_HEIGHT
from quadsim.params import QuadParams
from quadsim.plant import QuadPlant

__all__ = ["Rollout", "SimulationConfig", "constant_reference", "simulate"]

Reference = Callable[[float], np.ndarray]


def constant_reference(z: float = HOVER_HEIGHT, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0) -> Reference:
    """A constant set-point r = [z (m), phi, theta, psi (rad)]."""
    r = np.array([z, phi, theta, psi], dtype=float)
    return lambda t: r


@dataclass(frozen=True, kw_only=True)
class SimulationConfig:
    """What :func:`simulate` flies. Times in s; ``sensor_noise_std`` per output channel (m, rad).

    ``observer_channels`` names the fault channels the PI observer estimates (default: every actuator and sensor
    channel of ``faults``); :func:`quadsim.augmented.augment` raises if they fail the rank conditions, e.g. a
    constant sensor bias on an angle, indistinguishable from a real attitude offset.
    """

    params: QuadParams = field(default_factory=lambda: QuadParams.preset("paper"))
    duration: float = 10.0
    physics_dt: float = 0.001
    control_dt: float = 0.01
    faults: FaultSchedule | None = None
    observer: bool = True
    ftc: bool = True
    observer_channels: tuple[str, ...] | None = None
    sensor_noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("duration", "physics_dt", "control_dt"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"SimulationConfig.{name} must be a finite number > 0 s, got {value!r}")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"SimulationConfig.control_dt ({self.control_dt}) must be a whole multiple of physics_dt "
                f"({self.physics_dt})"
            )
        if len(self.sensor_noise_std) != 4 or any(not (np.isfinite(s) and s >= 0) for s in self.sensor_noise_std):
            raise ValueError(f"SimulationConfig.sensor_noise_std must be 4 numbers >= 0, got {self.sensor_noise_std}")
        if self.ftc and not self.observer:
            raise ValueError("SimulationConfig.ftc needs observer=True: the compensation uses its fault estimates")


@dataclass(frozen=True)
class Rollout:
    """Every signal of a closed-loop run, one row per control period (arrays documented in the README)."""

    t: np.ndarray  # (K,) s, start of each period
    position: np.ndarray  # (K, 3) m, world
    quat: np.ndarray  # (K, 4) (w, x, y, z)
    euler: np.ndarray  # (K, 3) rad
    velocity: np.ndarray  # (K, 3) m/s, world
    body_rates: np.ndarray  # (K, 3) rad/s, body
    reference: np.ndarray  # (K, 4) m, rad
    y_true: np.ndarray  # (K, 4) fault-free output [z, phi, theta, psi]
    y_meas: np.ndarray  # (K, 4) measured output (sensor faults and noise)
    u_cmd: np.ndarray  # (K, 4) controller output [T, tau_phi, tau_theta, tau_psi] (N, N m)
    u: np.ndarray  # (K, 4) after FTC input compensation
    u_applied: np.ndarray  # (K, 4) after actuator faults
    thrusts: np.ndarray  # (K, 4) N, rotor thrusts sent to MuJoCo (after saturation and rotor faults)
    saturation: np.ndarray  # (K, 4) N, requested - applied rotor thrust (0 = not clipped)
    f_true: np.ndarray  # (K, r) true additive faults on the observer's channels
    f_hat: np.ndarray  # (K, r) their estimates used in period k
    channels: tuple[str, ...]  # names of the r fault channels
    terminated: str | None  # reason of an early stop, None if the run finished
    meta: dict

    def save(self, path: str) -> None:
        """Write every array to a compressed ``.npz`` (channel names and metadata as string arrays)."""
        arrays = {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}
        np.savez_compressed(
            path,
            **arrays,
            channels=np.array(self.channels, dtype=str),
            terminated=np.array(self.terminated or ""),
            meta=np.array(repr(self.meta)),
        )


def simulate(config: SimulationConfig, reference: Reference | None = None, *, controller=None) -> Rollout:
    """Fly ``config`` from the hover keyframe; stop early if the vehicle crashes, flips or goes non-finite."""
    params = config.params
    reference = reference or constant_reference()
    plant = QuadPlant(params, physics_dt=config.physics_dt)
    controller = controller or AttitudeAltitudePID(params, config.control_dt)
    controller.reset()
    faults = config.faults or FaultSchedule(())
    faults.reset(seed=config.seed)
    rng = np.random.default_rng(config.seed)
    noise_std = np.asarray(config.sensor_noise_std, dtype=float)

    if config.observer_channels is None:
        channels = faults.channels(ChannelGroup.ACTUATOR) + faults.channels(ChannelGroup.SENSOR)
    else:
        channels = tuple(Channel.parse(c, field_name="observer_channels") for c in config.observer_channels)
    act = tuple(c for c in channels if c.group is ChannelGroup.ACTUATOR)
    sen = tuple(c for c in channels if c.group is ChannelGroup.SENSOR)
    if len(act) + len(sen) != len(channels):
        raise ValueError("SimulationConfig.observer_channels: the observer estimates actuator and sensor channels only")
    channels = act + sen
    act_idx, sen_idx = [c.index for c in act], [c.index for c in sen]
    observer = compensator = None
    if config.observer:
        system = augment(linear_model(params, dt=config.control_dt), actuator_channels=act, sensor_channels=sen)
        observer = PIObserver(design_pi_observer(system))
        observer.reset(x0=np.r_[HOVER_HEIGHT, np.zeros(7)])
        compensator = FaultTolerantCompensator(system, enabled=config.ftc)

    substeps = round(config.control_dt / config.physics_dt)
    periods = round(config.duration / config.control_dt)
    rec = {
        k: []
        for k in (
            "t",
            "position",
            "quat",
            "euler",
            "velocity",
            "body_rates",
            "reference",
            "y_true",
            "y_meas",
            "u_cmd",
            "u",
            "u_applied",
            "thrusts",
            "saturation",
            "f_true",
            "f_hat",
        )
    }
    f_hat = np.zeros(len(channels))
    terminated = None
    for k in range(periods):
        t = k * config.control_dt
        euler = plant.euler
        y = np.concatenate([[plant.position[2]], euler])
        y_noisy = y + noise_std * rng.standard_normal(4) if noise_std.any() else y
        y_f, f_s = faults.apply_sensor(t, y_noisy)
        y_c = compensator.output(y_f, f_hat) if compensator else y_f
        r = np.asarray(reference(t), dtype=float)
        u_cmd = controller.update(r, y_c)
        u = compensator.input(u_cmd, f_hat) if compensator else u_cmd
        u_f, f_a = faults.apply_actuator(t, u)
        mix = plant.mixer.mix(u_f)
        thrusts, _ = faults.apply_rotor(t, mix.thrusts)
        thrusts = np.clip(thrusts, plant.mixer.thrust_min, plant.mixer.thrust_max)

        rec["t"].append(t)
        rec["position"].append(plant.position)
        rec["quat"].append(plant.quat)
        rec["euler"].append(euler)
        rec["velocity"].append(plant.velocity)
        rec["body_rates"].append(plant.body_rates)
        rec["reference"].append(r)
        rec["y_true"].append(y)
        rec["y_meas"].append(y_f)
        rec["u_cmd"].append(u_cmd)
        rec["u"].append(u)
        rec["u_applied"].append(u_f)
        rec["thrusts"].append(thrusts)
        rec["saturation"].append(mix.saturation.excess)
        rec["f_true"].append(np.r_[f_a[act_idx], f_s[sen_idx]])
        rec["f_hat"].append(f_hat.copy())

        plant.apply_thrusts(thrusts)
        plant.step(substeps)
        if observer is not None:
            _, f_hat = observer.update(u, y_f)
        terminated = _termination(plant)
        if terminated:
            break

    arrays = {k: np.array(v, dtype=float).reshape(len(v), -1) if k != "t" else np.array(v) for k, v in rec.items()}
    return Rollout(
        **arrays,
        channels=tuple(c.value for c in channels),
        terminated=terminated,
        meta={"faults": faults.name, "observer": config.observer, "ftc": config.ftc, "seed": config.seed},
    )


def _termination(plant: QuadPlant) -> str | None:
    state = np.concatenate([plant.position, plant.quat, plant.velocity, plant.body_rates])
    if not np.all(np.isfinite(state)):
        return "non-finite state"
    if plant.position[2] <= 0.05:
        return "crash: hit the floor"
    up = 1.0 - 2.0 * (plant.quat[1] ** 2 + plant.quat[2] ** 2)  # body z . world z
    if up <= 0.0:
        return "flip: body z points down"
    return None
