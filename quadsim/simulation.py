"""The closed loop on the MuJoCo plant: one loop for scenarios, experiments and (later) the Gymnasium env.

One control period k (DESIGN.md, "The data flow")::

    y_k    = [z, phi, theta, psi] of the plant          -> sensor faults (+ noise) -> y_f,k
    y_c    = y_f,k - f_s_hat,k                           (FTC, output side)
    u_cmd  = controller(reference(t_k), y_c)             (PID + eq 27)
    u_k    = u_cmd - f_a_hat,k                           (FTC, input side)
    u_f    = actuator faults(u_k)                        -> mixer eq (26), saturation reported
    thrust = rotor faults(mixer(u_f))                    -> MuJoCo ctrl, control_dt / physics_dt physics steps
    (x_hat, f_hat)_{k+1} = observer.update(u_k, y_f,k)   (PI observer, eq 33)

:class:`ClosedLoop` runs one period at a time (the env's hook); :func:`simulate` runs a whole flight and
returns a :class:`Rollout` holding every signal of every period.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quadsim.agents.ftc import FaultTolerantCompensator
from quadsim.agents.pi_observer import PIObserver, design_pi_observer
from quadsim.agents.pid import AttitudeAltitudePID
from quadsim.augmented import augment
from quadsim.disturbances import WindModel
from quadsim.faults import Channel, ChannelGroup, FaultSchedule
from quadsim.feedback_linearization import generalised_input
from quadsim.linear_model import linear_model
from quadsim.model import HOVER_HEIGHT
from quadsim.params import QuadParams
from quadsim.plant import QuadPlant
from quadsim.rotations import euler_from_quat, wrap_angle

__all__ = ["ClosedLoop", "Rollout", "SimulationConfig", "constant_reference", "simulate"]

Reference = Callable[[float], np.ndarray]


def constant_reference(z: float = HOVER_HEIGHT, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0) -> Reference:
    """A constant set-point r = [z (m), phi, theta, psi (rad)]."""
    r = np.array([z, phi, theta, psi], dtype=float)
    return lambda t: r


@dataclass(frozen=True, kw_only=True)
class SimulationConfig:
    """What :func:`simulate` flies. Times in s; ``sensor_noise_std`` per output channel (m, rad).

    ``wind`` (a :mod:`quadsim.disturbances` model, sampled once per control period) adds the drag of the air's
    motion, A w(t) (N, world frame), to the body: the drag is -A (zeta_dot - w).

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
    wind: WindModel | None = None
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
    y_true: np.ndarray  # (K, 4) fault-free output [z, phi, theta, psi], psi continuous (not wrapped to +-pi)
    y_meas: np.ndarray  # (K, 4) measured output (sensor faults and noise)
    y_control: np.ndarray  # (K, 4) what the controllers saw: y_meas - f_s_hat with FTC on, else y_meas
    u_cmd: np.ndarray  # (K, 4) controller output [T, tau_phi, tau_theta, tau_psi] (N, N m)
    u: np.ndarray  # (K, 4) after FTC input compensation
    u_applied: np.ndarray  # (K, 4) after actuator faults
    thrusts: np.ndarray  # (K, 4) N, rotor thrusts sent to MuJoCo (after saturation and rotor faults)
    saturation: np.ndarray  # (K, 4) N, requested - applied rotor thrust, mixer and rotor faults (0 = not clipped)
    f_true: np.ndarray  # (K, r) true additive faults on the observer's channels
    f_hat: np.ndarray  # (K, r) their estimates used in period k
    f_actuator: np.ndarray  # (K, 4) true additive actuator faults on [T, tau_phi, tau_theta, tau_psi]
    f_sensor: np.ndarray  # (K, 4) true additive sensor faults on [z, phi, theta, psi]
    wind: np.ndarray  # (K, 3) m/s, world-frame wind velocity in the period
    channels: tuple[str, ...]  # names of the r fault channels
    terminated: str | None  # reason of an early stop, None if the run finished
    meta: dict

    def columns(self) -> dict[str, np.ndarray]:
        """Every signal as named 1-D columns (``position_x``, ``f_hat_T``, ...), the layout of :meth:`to_csv`."""
        names = {
            "position": ("x", "y", "z"), "quat": ("w", "x", "y", "z"), "euler": ("phi", "theta", "psi"),
            "velocity": ("x", "y", "z"), "body_rates": ("p", "q", "r"), "wind": ("x", "y", "z"),
            "u_cmd": _U, "u": _U, "u_applied": _U, "f_actuator": _U, "reference": _Y, "y_true": _Y,
            "y_meas": _Y, "y_control": _Y, "f_sensor": _Y, "thrusts": _ROTORS, "saturation": _ROTORS,
            "f_true": self.channels, "f_hat": self.channels,
        }  # fmt: skip
        out = {"t": self.t}
        for key, suffixes in names.items():
            values = getattr(self, key)
            for i, suffix in enumerate(suffixes):
                out[f"{key}_{suffix}"] = values[:, i]
        return out

    def to_csv(self, path: str) -> None:
        """Write :meth:`columns` as a CSV table with a header row (units in the README)."""
        columns = self.columns()
        np.savetxt(path, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns),
                   comments="", fmt="%.10g")  # fmt: skip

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


_RECORDED = (
    "t", "position", "quat", "euler", "velocity", "body_rates", "reference", "y_true", "y_meas", "y_control",
    "u_cmd", "u", "u_applied", "thrusts", "saturation", "f_true", "f_hat", "f_actuator", "f_sensor", "wind",
)  # fmt: skip
_NO_WIND = np.zeros(3)
_U = ("T", "tau_phi", "tau_theta", "tau_psi")
_Y = ("z", "phi", "theta", "psi")
_ROTORS = ("rotor1", "rotor2", "rotor3", "rotor4")


class ClosedLoop:
    """The loop of one control period at a time (module docstring); :func:`simulate` and the env drive it.

    Parameters
    ----------
    config
        What to fly.
    controller
        A :class:`~quadsim.protocols.Controller` (``reset()``, ``virtual_acceleration(reference, y) -> v``;
        default: the PID of :class:`~quadsim.agents.pid.AttitudeAltitudePID`); eq (27) turns v into u.
    """

    def __init__(self, config: SimulationConfig, *, controller=None) -> None:
        self.config = config
        params = config.params
        self.plant = QuadPlant(params, physics_dt=config.physics_dt)
        self.controller = controller or AttitudeAltitudePID(params, config.control_dt)
        self.faults = config.faults or FaultSchedule(())
        self._noise_std = np.asarray(config.sensor_noise_std, dtype=float)
        self.wind = config.wind
        self._drag = np.array(params.translational_drag)
        self._substeps = round(config.control_dt / config.physics_dt)

        faults = self.faults
        if config.observer_channels is None:
            channels = faults.channels(ChannelGroup.ACTUATOR) + faults.channels(ChannelGroup.SENSOR)
        else:
            channels = tuple(Channel.parse(c, field_name="observer_channels") for c in config.observer_channels)
        act = tuple(c for c in channels if c.group is ChannelGroup.ACTUATOR)
        sen = tuple(c for c in channels if c.group is ChannelGroup.SENSOR)
        if len(act) + len(sen) != len(channels):
            raise ValueError(
                "SimulationConfig.observer_channels: the observer estimates actuator and sensor channels only"
            )
        self.channels = act + sen
        self._act_idx, self._sen_idx = [c.index for c in act], [c.index for c in sen]
        self.observer = self.compensator = None
        if config.observer:
            design = _observer_design(params, config.control_dt, act, sen)
            self.observer = PIObserver(design)
            self.compensator = FaultTolerantCompensator(design.system, enabled=config.ftc)
        self.reset()

    def reset(self, seed: int | None = None, *, faults: FaultSchedule | None = None) -> None:
        """Back to the hover keyframe at t = 0; ``seed`` (default: the config's) seeds noise and fault generators.

        ``faults`` replaces the fault schedule for the next run. The observer's channels (:attr:`channels`) are
        fixed at construction: faults on other channels are injected but neither estimated nor compensated.
        """
        seed = self.config.seed if seed is None else seed
        if faults is not None:
            self.faults = faults
        self.plant.reset()
        self.controller.reset()
        self.faults.reset(seed=seed)
        self._rng = np.random.default_rng(seed)
        if self.wind is not None:
            self.wind.reset(seed)
        if self.observer is not None:
            self.observer.reset(x0=np.r_[HOVER_HEIGHT, np.zeros(7)])
        self.f_hat = np.zeros(len(self.channels))
        self.k = 0
        self._measured: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._psi: float | None = None
        self.terminated: str | None = None

    @property
    def t(self) -> float:
        """Time of the next control period (s)."""
        return self.k * self.config.control_dt

    def measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, y_f, f_s) of the current period: true output, measured output (noise and sensor faults) and the
        sensor faults. Drawn once per period: calling it again before :meth:`step` returns the same values."""
        if self._measured is None:
            qpos = self.plant.data.qpos
            y = np.concatenate([qpos[2:3], euler_from_quat(qpos[3:7])])
            # Continuous yaw: euler_from_quat wraps psi to (-pi, pi]; the linear observer (and a yaw rate seen by
            # the controllers) must not see the 2 pi jump when the vehicle turns past +-pi.
            if self._psi is not None:
                y[3] = self._psi + wrap_angle(y[3] - self._psi)
            self._psi = y[3]
            noisy = y + self._noise_std * self._rng.standard_normal(4) if self._noise_std.any() else y
            y_f, f_s = self.faults.apply_sensor(self.t, noisy)
            self._measured = (y, y_f, f_s)
        return self._measured

    def controller_view(self) -> np.ndarray:
        """y_c of the current period: the measurement after FTC output compensation (what controllers see)."""
        _, y_f, _ = self.measure()
        return self.compensator.output(y_f, self.f_hat) if self.compensator else y_f

    def step(self, reference: np.ndarray, *, override: dict[int, float] | None = None) -> dict[str, np.ndarray]:
        """One control period with set-point ``reference``; returns what was measured and applied.

        ``override`` replaces the controller's virtual acceleration of some channels ({index: v}, index 0-3 of
        [z, phi, theta, psi]; m/s^2 or rad/s^2): the hook through which an agent drives one axis.
        """
        if self.terminated:
            raise RuntimeError(f"the run has terminated ({self.terminated}); call reset()")
        plant, t = self.plant, self.t
        y, y_f, f_s = self.measure()
        y_c = self.controller_view()
        r = np.asarray(reference, dtype=float)
        v = self.controller.virtual_acceleration(r, y_c)
        for i, value in (override or {}).items():
            v[i] = value
        u_cmd = generalised_input(v, y_c[1:], self.config.params)
        u = self.compensator.input(u_cmd, self.f_hat) if self.compensator else u_cmd
        u_f, f_a = self.faults.apply_actuator(t, u)
        mix = plant.mixer.mix(u_f)
        faulty, _ = self.faults.apply_rotor(t, mix.thrusts)
        # A rotor fault (e.g. stuck at a value) may leave the limits: clip again and report it with the mixer's.
        thrusts = np.minimum(np.maximum(faulty, plant.mixer.thrust_min), plant.mixer.thrust_max)
        qpos, qvel = plant.data.qpos, plant.data.qvel
        record = {
            "t": t, "position": qpos[0:3].copy(), "quat": qpos[3:7].copy(), "euler": y[1:],
            "velocity": qvel[0:3].copy(), "body_rates": qvel[3:6].copy(), "reference": r, "y_true": y,
            "y_meas": y_f, "y_control": y_c, "u_cmd": u_cmd, "u": u, "u_applied": u_f, "thrusts": thrusts,
            "saturation": mix.saturation.excess + (faulty - thrusts),
            "f_true": np.concatenate([f_a[self._act_idx], f_s[self._sen_idx]]), "f_hat": self.f_hat.copy(),
            "f_actuator": f_a, "f_sensor": f_s,
        }  # fmt: skip
        if self.wind is not None:
            wind = self.wind.velocity(t)
            plant.set_external_force(self._drag * wind)  # wind_force(w, params) of quadsim.disturbances
            record["wind"] = wind
        else:
            record["wind"] = _NO_WIND
        plant.apply_thrusts(thrusts)
        plant.step(self._substeps)
        if self.observer is not None:
            _, self.f_hat = self.observer.update(u, y_f)
        self.k += 1
        self._measured = None
        self.terminated = _termination(plant)
        return record


@functools.lru_cache(maxsize=64)
def _observer_design(params: QuadParams, dt: float, act: tuple[Channel, ...], sen: tuple[Channel, ...]):
    """PI observer gains for the linear model and fault channels, computed once per process (pole placement on
    the decoupled sub-model takes about a second; the design is immutable)."""
    system = augment(linear_model(params, dt=dt), actuator_channels=act, sensor_channels=sen)
    return design_pi_observer(system)


def simulate(
    config: SimulationConfig, reference: Reference | None = None, *, controller=None, progress: bool = False
) -> Rollout:
    """Fly ``config`` from the hover keyframe; stop early if the vehicle crashes, flips or goes non-finite.

    ``progress`` shows a tqdm progress bar over the control periods.
    """
    reference = reference or constant_reference()
    loop = ClosedLoop(config, controller=controller)
    rec: dict[str, list] = {k: [] for k in _RECORDED}
    periods = range(round(config.duration / config.control_dt))
    if progress:
        from tqdm import tqdm

        periods = tqdm(periods, desc="simulating", unit=" sim-s", unit_scale=config.control_dt, mininterval=0.5)
    for _ in periods:
        for key, value in loop.step(reference(loop.t)).items():
            rec[key].append(value)
        if loop.terminated:
            break
    arrays = {k: np.array(v, dtype=float).reshape(len(v), -1) if k != "t" else np.array(v) for k, v in rec.items()}
    return Rollout(
        **arrays,
        channels=tuple(c.value for c in loop.channels),
        terminated=loop.terminated,
        meta={"faults": loop.faults.name, "observer": config.observer, "ftc": config.ftc, "seed": config.seed},
    )


def _termination(plant: QuadPlant) -> str | None:
    qpos, qvel = plant.data.qpos, plant.data.qvel
    if not math.isfinite(qpos.sum() + qvel.sum()):  # any NaN or inf makes the sum non-finite
        return "non-finite state"
    if qpos[2] <= 0.05:
        return "crash: hit the floor"
    up = 1.0 - 2.0 * (qpos[4] ** 2 + qpos[5] ** 2)  # body z . world z, from the quaternion (w, x, y, z)
    if up <= 0.0:
        return "flip: body z points down"
    return None
