"""The task of ``QuadFault-v0`` for N vehicles at once: the one implementation behind the single env, the Gymnasium
vector env and the SB3 VecEnv.

The paper's learning task (§V-VI, NOTES items 6-8) by default: the agent drives the yaw channel psi through a
normalised virtual acceleration (the u_r of eq 27) while PID holds z, phi and theta; the PI observer and the
fault-tolerant compensator run inside the loop (:class:`quadsim.simulation.ClosedLoop`, the same loop as
:func:`quadsim.simulation.simulate`). Every per-step quantity is an array over the N envs; env i has its own
random generator (set-point, fault draw, the seeds of its noise, fault and wind streams), so env i of a batch
flies exactly as a single env with the same seed.

Beyond the paper's task, ``action=`` (:mod:`quadsim.envs.action_modes`: axis, virtual_accel, thrust_rates,
rotors), ``observation=`` (:mod:`quadsim.envs.observation_modes`: paper, estimate, state, sensors, with optional
fault estimates and last action) and ``task=`` (:mod:`quadsim.envs.tasks`: setpoint, hover, trajectory,
fault_recovery) choose what the agent commands, observes and is asked; the spaces, rewards and success of those
modes are in their modules. ``airframe=`` flies any vehicle (``SimulationConfig.airframe``; the QuadFaultEnv
docstring). Below: the paper's (the defaults).

Spaces (per env)
----------------
action
    ``Box(-1, 1, (1,))``: virtual acceleration of the axis as a fraction of its limit
    (:func:`quadsim.agents.pid.default_limits`: m/s^2 for z, rad/s^2 for the angles). Actions outside [-1, 1]
    are clipped and reported in ``info["action_clipped"]``; NaN, inf or a wrong shape raise ValueError.
observation
    ``[y_axis, e, integral of e]`` (float32), y the measurement the controllers see (after FTC), e = r - y
    (angles wrapped to [-pi, pi)), the integral over the episode (units x s). Symmetric bounds (NOTES item 6):
    y in [-pi, pi] (z: [-50, 50] m), e in [-pi, pi] (z: [-50, 50] m), integral in +-``integral_limit``;
    the integral is clipped there and ``info["integral_clipped"]`` says so. With ``observation="estimate"``
    (default ``"measurement"``, the paper's) y is instead the :class:`AxisEstimator`'s estimate of the axis, a
    Kalman filter at the control period over the measurement and the agent's own virtual acceleration, and e and
    the integral are taken from it: what :class:`quadsim.agents.ddpg.PolicyController` feeds a policy trained so.

Reward
------
``"paper"``: 10 if |e| < ``tolerance`` (0.01) else 1 (NOTES item 7). ``"dense"``, at agent step k of
N = ``episode_steps``::

    tracking     -min(|e|, e_max) / e_scale                e_scale = 1 rad (z: 1 m)
    action       -0.01 a^2
    termination  -(N - k) (e_max / e_scale + 0.01)         on the step that ends the episode by a crash, flip,
                                                          fly-away or non-finite state; 0 on every other step

with e_max the observation's bound of e (:data:`OBSERVATION_BOUND`: pi rad, z: 50 m; a non-finite e costs e_max).
A flying step costs at most e_max / e_scale + 0.01, so the termination term charges at least what the N - k steps
the episode had left could have cost: ending an episode early never raises its return (the ``paper`` reward, at
least 1 a step, and the position tasks' reward, positive while flying, ensure the same). Before this term an
episode that crashed early beat one that flew on far from its set-point. ``info["reward_terms"]`` has the parts.

Episodes (NOTES item 8)
-----------------------
``episode_steps`` (1000) agent steps of ``agent_dt`` (0.1 s) = 100 s, a random set-point per episode uniform in
``setpoint_range`` (psi: [-pi/2, pi/2] rad; phi, theta: [-0.3, 0.3] rad; z: [0.5, 2] m). Terminated on a crash
(floor), a flip, a fly-away (50 m from the start) or a non-finite state, with ``info["termination"]``.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from quadsim import kernels
from quadsim.agents.pid import ANGLE_AXES, AXES, default_limits
from quadsim.control.feedback_linearization import channel_damping
from quadsim.envs.action_modes import ACTIONS, action_mode
from quadsim.envs.observation_modes import (
    ATTITUDES,
    BOUNDS,
    ObservationLayout,
    sensors_parts,
    sensors_values,
    state_observation,
    state_parts,
)
from quadsim.envs.tasks import TASKS, TRAJECTORIES, TaskTargets, position_target, reward_and_terms
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.faults.sampling import FaultDistribution, RotorFaultDistribution
from quadsim.physics.airframe import Airframe
from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import wrap_angle
from quadsim.simulation import FLY_AWAY, ClosedLoop, SimulationConfig
from quadsim.simulation.disturbances import WindModel, wind_from_config
from quadsim.simulation.loop import AUX_SENSORS, MAX_SUBSTEPS, PAPER_SENSORS

__all__ = [
    "ACTUATOR_CHANNELS",
    "DEFAULT_SETPOINT_RANGE",
    "ESTIMATOR_PROCESS_NOISE",
    "OBSERVATIONS",
    "OBSERVATION_BOUND",
    "REWARDS",
    "TASK_KEYWORDS",
    "AxisEstimator",
    "AxisTask",
]

DEFAULT_SETPOINT_RANGE = {"z": (0.5, 2.0), "phi": (-0.3, 0.3), "theta": (-0.3, 0.3), "psi": (-np.pi / 2, np.pi / 2)}
REWARDS = ("paper", "dense", "position")
#: Bound of y and e in the observation: pi on the angles, the fly-away distance on z (m).
OBSERVATION_BOUND = {a: (float(np.pi) if a in ANGLE_AXES else FLY_AWAY) for a in AXES}
ACTUATOR_CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")
#: At most MAX_SUBSTEPS (quadsim.simulation.loop) physics steps per control period and control periods per agent
#: step: beyond, one step of the env would take minutes (a physics_dt of 1e-12 s is valid arithmetic, not wall time).
#: Largest ``integral_limit`` (units x s): the bound of a float32 observation, kept far from float32's range.
MAX_INTEGRAL_LIMIT = 1e9


def _is_real(value: Any) -> bool:
    """A real number (not a bool), finite or not."""
    return not isinstance(value, bool | np.bool_) and isinstance(value, int | float | np.integer | np.floating)


def _is_int(value: Any) -> bool:
    return not isinstance(value, bool | np.bool_) and isinstance(value, int | np.integer)


FaultsArg = None | str | FaultSchedule | Sequence[FaultSpec] | FaultDistribution | RotorFaultDistribution
#: The loop signals a step of the task reads.
_HOVER_REFERENCE = np.array([HOVER_HEIGHT, 0.0, 0.0, 0.0])  # [z, phi, theta, psi] of the set-point tasks' other axes
_KEEP = ("y_control", "f_actuator", "f_sensor", "f_hat", "saturation")


def parse_faults(faults: FaultsArg) -> FaultSchedule | FaultDistribution | None:
    """The ``faults`` keyword of the envs: None, a preset name, a schedule, a list of specs or a distribution."""
    if faults is None or isinstance(faults, FaultSchedule | FaultDistribution | RotorFaultDistribution):
        return faults
    if isinstance(faults, str):
        try:
            return preset(faults)
        except ValueError as exc:  # an unknown preset: say which keyword named it
            raise ValueError(f"QuadFaultEnv: faults={faults!r}: {exc}") from None
    if isinstance(faults, Sequence) and all(isinstance(f, FaultSpec) for f in faults):
        return FaultSchedule(tuple(faults))
    raise ValueError(
        "QuadFaultEnv: faults must be None, a preset name, a FaultSchedule, a list of FaultSpec, a "
        f"FaultDistribution or a RotorFaultDistribution, got {type(faults).__name__}"
    )


#: What the agent observes of its axis (``observation`` keyword): the measurement y the controllers see (the paper's
#: x_r, default) or the :class:`AxisEstimator`'s estimate of it.
OBSERVATIONS = ("measurement", "paper", "estimate", "state", "sensors")
#: Process noise of :class:`AxisEstimator` per control period, in units of the measurement-noise variance: on the
#: channel's acceleration and on the random walk of its disturbance.
ESTIMATOR_PROCESS_NOISE = (1e-2, 1e-3)


@functools.lru_cache(maxsize=64)
def _estimator_design(damping: float, dt: float, q_accel: float, q_disturbance: float):
    """(A, B, L) of :class:`AxisEstimator`: the ZOH model and the steady-state Kalman gain (read-only arrays)."""
    from scipy.linalg import solve_discrete_are
    from scipy.signal import cont2discrete

    a_c = np.array([[0.0, 1.0, 0.0], [0.0, -damping, 1.0], [0.0, 0.0, 0.0]])
    b_c = np.array([[0.0], [1.0], [0.0]])
    a_d, b_d, *_ = cont2discrete((a_c, b_c, np.eye(3), np.zeros((3, 1))), dt, method="zoh")
    c = np.array([[1.0, 0.0, 0.0]])
    prior = solve_discrete_are(a_d.T, c.T, np.diag([0.0, q_accel, q_disturbance]), np.eye(1))
    gain = (prior @ c.T / (c @ prior @ c.T + 1.0)).ravel()
    out = (a_d, b_d.ravel(), gain)
    for array in out:
        array.setflags(write=False)
    return out


class AxisEstimator:
    """Kalman estimate of one axis from its measurement and its virtual acceleration: the ``"estimate"`` observation.

    A flight controller does not act on a raw attitude sample; it acts on an estimate that fuses the measurement with
    what the vehicle was commanded to do. Here, per control period ``dt`` and per vehicle, the channel after eq (27),
    ``s_ddot = -a s_dot + v + d`` (a = :func:`~quadsim.control.feedback_linearization.channel_damping` of the axis,
    v the virtual acceleration applied, d an unknown slowly varying disturbance: model error, FTC residue), is
    discretised with a zero-order hold and estimated by a steady-state Kalman filter on x = [s, s_dot, d]:

        correct:  x <- x + L (y - s_hat)      (y the measurement of the period; wrapped to [-pi, pi) on angles)
        predict:  x <- A x + B v              (v the virtual acceleration of the period)

    L solves the filter's Riccati equation with measurement noise 1 and process noise
    :data:`ESTIMATOR_PROCESS_NOISE` (acceleration, disturbance; per period, in units of the measurement-noise
    variance), so the design is the same for every axis relative to its sensor: on the measurement's white noise the
    estimate's error std is about 0.07 of the noise's on yaw and 0.06 on roll and pitch, and the d state removes the
    bias a constant model error would leave, slowly (its mode takes about 10 s: the price of the filtering). Without
    noise the estimate follows the measurement (the innovation is the model error only). :attr:`estimate` is s_hat
    after the last correction.

    Parameters
    ----------
    damping
        a of the channel (1/s).
    dt
        Control period (s).
    n
        Number of vehicles (rows).
    angle
        Wrap the innovation (angles).
    """

    def __init__(self, *, damping: float, dt: float, n: int = 1, angle: bool = True) -> None:
        if not (_is_real(damping) and np.isfinite(damping) and damping >= 0):
            raise ValueError(f"AxisEstimator: damping must be a finite number >= 0 (1/s), got {damping!r}")
        if not (_is_real(dt) and np.isfinite(dt) and dt > 0):
            raise ValueError(f"AxisEstimator: dt must be a finite number > 0 s, got {dt!r}")
        self.A, self.B, self.L = _estimator_design(float(damping), float(dt), *ESTIMATOR_PROCESS_NOISE)
        self.angle = bool(angle)
        self.x = np.zeros((n, 3))

    @property
    def estimate(self) -> np.ndarray:
        """(N,) s_hat of every vehicle."""
        return self.x[:, 0]

    def reset(self, rows, y: np.ndarray) -> None:
        """Start vehicles ``rows`` at rest at their measurement ``y``: x = [y, 0, 0]."""
        self.x[rows] = 0.0
        self.x[rows, 0] = y

    def correct(self, y: np.ndarray, rows=slice(None)) -> np.ndarray:
        """Fold the measurement ``y`` of the period into rows ``rows``; returns their s_hat."""
        innovation = y - self.x[rows, 0]
        if self.angle:
            innovation = wrap_angle(innovation)
        self.x[rows] += innovation[:, None] * self.L
        return self.x[rows, 0].copy()

    def predict(self, v: np.ndarray, rows=slice(None)) -> None:
        """Advance rows ``rows`` over the period under their virtual acceleration ``v``."""
        self.x[rows] = self.x[rows] @ self.A.T + np.asarray(v, dtype=float)[:, None] * self.B


class AxisTask:
    """The QuadFault task of ``n`` envs over one :class:`~quadsim.simulation.ClosedLoop` (module docstring).

    Keyword arguments are those of :class:`quadsim.envs.quad_fault.QuadFaultEnv` (validated here, errors name
    the keyword and the allowed range), plus ``n`` (envs), ``nthread`` (threads of the physics batch) and ``plant``
    (what the vehicles fly in, default a new batch: :class:`~quadsim.simulation.ClosedLoop`'s keyword, through which
    the ``dm_control`` suite flies its Physics).

    :meth:`step` is :meth:`begin_step`, :attr:`control_periods` times :meth:`run_period` (fewer once every env has
    stopped) and :meth:`end_step`; the suite's Physics runs the periods inside its own ``step``.
    """

    def __init__(
        self,
        *,
        n: int = 1,
        axis: str = "psi",
        faults: FaultsArg = None,
        observer: bool = True,
        ftc: bool = True,
        reward: str | None = None,
        agent_dt: float = 0.1,
        control_dt: float = 0.01,
        physics_dt: float = DEFAULT_PHYSICS_DT,
        episode_steps: int = 1000,
        setpoint_range: tuple[float, float] | None = None,
        sensor_noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        wind: WindModel | Mapping | Sequence[Mapping] | None = None,
        params: QuadParams | None = None,
        tolerance: float = 0.01,
        integral_limit: float = 100.0,
        nthread: int = 0,
        plant=None,
        sensors: tuple[str, ...] = PAPER_SENSORS,
        observer_model: str = "paper",
        observation: str = "measurement",
        action: str = "axis",
        task: str = "setpoint",
        attitude: str = "quaternion",
        observe_fault_estimates: bool = False,
        observe_last_action: bool = False,
        target_range: float = 0.5,
        trajectory: str = "figure8",
        period: float = 20.0,
        success_band: float | None = None,
        airframe: Airframe | str | Path | Mapping | None = None,
    ) -> None:
        if not (isinstance(axis, str) and axis in AXES):
            raise ValueError(f"QuadFaultEnv: axis must be one of {AXES}, got {axis!r}")
        if not (isinstance(task, str) and task in TASKS):
            raise ValueError(f"QuadFaultEnv: task must be one of {TASKS}, got {task!r}")
        if not (isinstance(action, str) and action in ACTIONS):
            raise ValueError(f"QuadFaultEnv: action must be one of {ACTIONS}, got {action!r}")
        if not (isinstance(observation, str) and observation in OBSERVATIONS):
            raise ValueError(f"QuadFaultEnv: observation must be one of {OBSERVATIONS}, got {observation!r}")
        observation = "measurement" if observation == "paper" else observation
        #: Whether the task's target is a position (hover, trajectory; fault_recovery off the axis mode).
        self.position_task = task in ("hover", "trajectory") or (task == "fault_recovery" and action != "axis")
        if action == "axis" and task in ("hover", "trajectory"):
            raise ValueError(
                f"QuadFaultEnv: task {task!r} needs an action that commands the whole vehicle "
                f"({[a for a in ACTIONS if a != 'axis']}); action 'axis' leaves x and y to nobody"
            )
        if self.position_task and observation in ("measurement", "estimate"):
            raise ValueError(
                f"QuadFaultEnv: observation {observation!r} is the paper's one-axis observation; task {task!r} "
                f"with action {action!r} needs 'state' or 'sensors'"
            )
        if observation == "estimate" and action != "axis":
            raise ValueError("QuadFaultEnv: observation 'estimate' filters the axis of action 'axis'; use 'state'")
        if reward is None:
            reward = "position" if self.position_task else "paper"
        allowed_rewards = ("position",) if self.position_task else ("paper", "dense")
        if not (isinstance(reward, str) and reward in allowed_rewards):
            raise ValueError(
                f"QuadFaultEnv: reward must be one of {allowed_rewards} for task {task!r} with action {action!r}, "
                f"got {reward!r}"
            )
        if not (isinstance(attitude, str) and attitude in ATTITUDES):
            raise ValueError(f"QuadFaultEnv: attitude must be one of {ATTITUDES}, got {attitude!r}")
        if not (isinstance(trajectory, str) and trajectory in TRAJECTORIES):
            raise ValueError(f"QuadFaultEnv: trajectory must be one of {TRAJECTORIES}, got {trajectory!r}")
        for name, value in (("observe_fault_estimates", observe_fault_estimates),
                            ("observe_last_action", observe_last_action)):  # fmt: skip
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"QuadFaultEnv: {name} must be True or False, got {value!r}")
        if not (_is_real(target_range) and np.isfinite(target_range) and 0 < target_range <= FLY_AWAY / 2):
            raise ValueError(
                f"QuadFaultEnv: target_range must be a number in (0, {FLY_AWAY / 2:g}] m, got {target_range!r}"
            )
        if not (_is_real(period) and np.isfinite(period) and period > 0):
            raise ValueError(f"QuadFaultEnv: period must be a finite number > 0 s, got {period!r}")
        if success_band is not None and not (_is_real(success_band) and np.isfinite(success_band) and success_band > 0):
            raise ValueError(f"QuadFaultEnv: success_band must be a finite number > 0 or None, got {success_band!r}")
        if not isinstance(observer_model, str):
            raise ValueError(f"QuadFaultEnv: observer_model must be 'paper' or 'full', got {observer_model!r}")
        if not (_is_int(episode_steps) and episode_steps >= 1):
            raise ValueError(f"QuadFaultEnv: episode_steps must be an integer >= 1, got {episode_steps!r}")
        if not (_is_int(n) and n >= 1):
            raise ValueError(f"QuadFaultEnv: num_envs must be an integer >= 1, got {n!r}")
        for name, value in (("agent_dt", agent_dt), ("control_dt", control_dt), ("physics_dt", physics_dt)):
            if not (_is_real(value) and np.isfinite(value) and value > 0):
                raise ValueError(f"QuadFaultEnv: {name} must be a finite number > 0 s, got {value!r}")
        ratio = agent_dt / control_dt
        if not (abs(ratio - round(ratio)) < 1e-9 and 1 <= round(ratio) <= MAX_SUBSTEPS):
            raise ValueError(
                f"QuadFaultEnv: agent_dt ({agent_dt}) must be a positive multiple of control_dt ({control_dt}), at "
                f"most {MAX_SUBSTEPS} times it"
            )
        if control_dt / physics_dt > MAX_SUBSTEPS:
            raise ValueError(
                f"QuadFaultEnv: physics_dt must be >= control_dt / {MAX_SUBSTEPS} = {control_dt / MAX_SUBSTEPS:g} s, "
                f"got {physics_dt!r}"
            )
        for name, value in (("tolerance", tolerance), ("integral_limit", integral_limit)):
            if not (_is_real(value) and np.isfinite(value) and value > 0):
                raise ValueError(f"QuadFaultEnv: {name} must be a finite number > 0, got {value!r}")
        if integral_limit > MAX_INTEGRAL_LIMIT:  # the observation is float32
            raise ValueError(f"QuadFaultEnv: integral_limit must be <= {MAX_INTEGRAL_LIMIT:g}, got {integral_limit!r}")
        for name, value in (("observer", observer), ("ftc", ftc)):
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"QuadFaultEnv: {name} must be True or False, got {value!r}")
        if params is not None and not isinstance(params, QuadParams):
            raise ValueError(f"QuadFaultEnv: params must be a QuadParams or None, got {type(params).__name__}")
        if airframe is not None and params is not None:
            raise ValueError("QuadFaultEnv: give params (the plus quad) or airframe (any vehicle), not both")
        vehicle = None  # the airframe resolved once (a name, a TOML path or a dict), shared by every env's config
        if airframe is not None:
            try:
                vehicle = SimulationConfig(airframe=dict(airframe) if isinstance(airframe, Mapping) else airframe)
            except ValueError as exc:
                why = str(exc).removeprefix("SimulationConfig.airframe: ")
                raise ValueError(f"QuadFaultEnv: airframe: {why}") from None
        noise_ok = isinstance(sensor_noise_std, Sequence) and not isinstance(sensor_noise_std, str)
        if not (noise_ok and len(sensor_noise_std) == 4 and all(_is_real(v) for v in sensor_noise_std)):
            raise ValueError(
                f"QuadFaultEnv: sensor_noise_std must be 4 numbers >= 0 (m, rad) on [z, phi, theta, psi], "
                f"got {sensor_noise_std!r}"
            )
        if (
            isinstance(sensors, str)
            or not isinstance(sensors, Sequence)
            or not all(isinstance(x, str) for x in sensors)
        ):
            raise ValueError(f"QuadFaultEnv: sensors must be a sequence of sensor names, got {sensors!r}")
        if setpoint_range is not None:
            pair = isinstance(setpoint_range, Sequence) and not isinstance(setpoint_range, str)
            if not (pair and len(setpoint_range) == 2 and all(_is_real(v) for v in setpoint_range)):
                raise ValueError(
                    f"QuadFaultEnv: setpoint_range must be finite (low, high) with low <= high, got {setpoint_range!r}"
                )
        self.n = n
        self.axis = axis
        self.axis_index = AXES.index(axis)
        self.angle = axis in ANGLE_AXES
        self.reward_mode = reward
        self.agent_dt = agent_dt
        self.control_periods = round(ratio)
        self.episode_steps = episode_steps
        self.tolerance = tolerance
        self.integral_limit = integral_limit
        #: The airframe flown (``airframe=``), or None for the plus quad of ``params``.
        self.airframe = None if vehicle is None else vehicle.airframe
        #: The vehicle's rigid body (QuadParams for the plus quad) and its design (QuadParams or Airframe:
        #: ``SimulationConfig.body`` and ``design``).
        self.params = (params or QuadParams.preset("paper")) if vehicle is None else vehicle.body
        design = self.params if vehicle is None else vehicle.design
        lo, hi = setpoint_range if setpoint_range is not None else DEFAULT_SETPOINT_RANGE[axis]
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ValueError(
                f"QuadFaultEnv: setpoint_range must be finite (low, high) with low <= high, got {(lo, hi)}"
            )
        self.setpoint_range = (float(lo), float(hi))
        self.action_scale = float(default_limits(design)[axis][1])
        self.observation = observation
        #: The estimate the agent observes (``observation="estimate"``), else None.
        self.estimator = (
            AxisEstimator(damping=float(channel_damping(self.params)[self.axis_index]), dt=control_dt, n=n,
                          angle=self.angle)
            if observation == "estimate"
            else None
        )  # fmt: skip
        self.task_name = task
        self.action_mode = action_mode(action, design, axis)
        #: Rotors of the vehicle (4 on the plus quad).
        self.n_rotors = 4 if vehicle is None else vehicle.n_rotors
        if faults is None and task == "fault_recovery":  # the task's default fault distributions (envs.tasks)
            faults = (
                FaultDistribution(probability=1.0, onset=(10.0, 50.0))
                if action == "axis"
                else RotorFaultDistribution.for_rotors(self.n_rotors)
            )
        self.fault_source = parse_faults(faults)
        if success_band is None:
            success_band = 0.1 if self.position_task else (0.05 if task == "fault_recovery" else tolerance)
        self.success_band = float(success_band)
        #: The fault channels the observer estimates (the four actuator channels; none without observer).
        self.estimated = ACTUATOR_CHANNELS if observer else ()
        winds = [
            wind
            if wind is None or hasattr(wind, "velocity")
            else wind_from_config(wind, dt=control_dt, path="QuadFaultEnv: wind")
            for _ in range(n)
        ]
        if n > 1 and wind is not None and hasattr(wind, "velocity"):
            raise ValueError(
                "QuadFaultEnv: a wind model object cannot be shared by several envs (each needs its own stream); "
                "pass its scenario-file form, e.g. {'kind': 'dryden', ...}"
            )
        vehicle_keys = {"params": self.params} if vehicle is None else {"airframe": self.airframe}
        configs = [
            SimulationConfig(
                **vehicle_keys,
                duration=episode_steps * agent_dt,
                physics_dt=physics_dt,
                control_dt=control_dt,
                observer=observer,
                ftc=ftc,
                observer_channels=ACTUATOR_CHANNELS if observer else (),
                sensor_noise_std=tuple(sensor_noise_std),
                wind=winds[i],
                fly_away=FLY_AWAY,
                sensors=tuple(sensors),
                observer_model=observer_model,
            )
            for i in range(n)
        ]
        self.loop = ClosedLoop(configs, nthread=nthread, plant=plant)
        bound_y = OBSERVATION_BOUND[axis]
        self.attitude = attitude
        self.sensors = configs[0].sensors
        self._sensor_columns = np.array([(PAPER_SENSORS + AUX_SENSORS).index(x) for x in self.sensors])
        if observation in ("measurement", "estimate"):
            parts = [("axis", 3, np.array([bound_y, bound_y, integral_limit]))]
        elif observation == "state":
            parts = state_parts(attitude)
        else:
            parts = sensors_parts(self.sensors)
        if observe_fault_estimates:
            parts.append(("fault_estimates", 4, BOUNDS["fault_estimates"]))
        if observe_last_action:
            parts.append(("last_action", self.action_mode.dim, BOUNDS["last_action"]))
        #: The parts of the observation, their slices and bounds (:mod:`quadsim.envs.observation_modes`).
        self.layout = ObservationLayout(parts)
        self.observation_space = self.layout.space
        self.action_space = self.action_mode.space
        self.targets = TaskTargets(task, self.loop.plant.home, target_range=target_range, period=period,
                                   trajectory=trajectory)  # fmt: skip
        self.rngs: list[np.random.Generator] = [seeding.np_random()[0] for _ in range(n)]
        self.steps = np.zeros(n, dtype=np.int64)
        self.integral = np.zeros(n)
        self.setpoint = np.zeros(n)
        self.last_obs = np.zeros((n, self.layout.space.shape[0]), dtype=np.float32)
        self.last_action = np.zeros((n, self.action_mode.dim))
        self._error_sum = np.zeros(n)  # sum of |p* - p| over the episode's agent steps (trajectory success)
        self.fault_names = ["none"] * n
        self._agent_step: dict[str, Any] | None = None

    # ------------------------------------------------------------------ helpers
    def _error(self, y_axis: np.ndarray, rows=slice(None)) -> np.ndarray:
        e = self.setpoint[rows] - y_axis
        return wrap_angle(e) if self.angle else e

    def _observe(self, y_axis: np.ndarray, e: np.ndarray, rows=slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """[y, e, integral] clipped to the observation space (a sensor fault or noise can put y beyond its bound),
        and the flags of the rows whose y or e was clipped (the integral's own limit is ``integral_clipped``)."""
        y_obs = wrap_angle(y_axis) if self.angle else y_axis
        bound = OBSERVATION_BOUND[self.axis]
        clipped = (np.abs(y_obs) > bound) | (np.abs(e) > bound)
        obs = np.stack([np.clip(y_obs, -bound, bound), np.clip(e, -bound, bound), self.integral[rows]], axis=-1)
        return obs.astype(np.float32), clipped

    def reference(self) -> np.ndarray:
        """(N, 4) set-points [z, phi, theta, psi]: hover at 1 m, the episode's set-point on the agent's axis; on a
        position task the target's height and heading now (:mod:`quadsim.envs.tasks`)."""
        r = np.empty((self.n, 4))
        r[:] = _HOVER_REFERENCE
        if self.position_task:
            p_star, _, psi_star = self.targets.at(self.loop.t)
            r[:, 0], r[:, 3] = p_star[:, 2], psi_star
        else:
            r[:, self.axis_index] = self.setpoint
        return r

    def target_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p*, v*, [phi*, theta*, psi*]) of every env now, (N, 3) each (m, m/s, rad): the position task's target,
        or on a set-point task the start's x, y at the set-point height, at rest, at the set-point attitude."""
        if self.position_task:
            return position_target(self.targets, self.loop.t)
        r = self.reference()
        p_star = self.loop.plant.home.copy()
        p_star[:, 2] = r[:, 0]
        return p_star, np.zeros((self.n, 3)), r[:, 1:]

    def _target(self) -> tuple[np.ndarray, ...] | None:
        """:meth:`target_state` where the observation or the reward reads it, else None."""
        needed = self.position_task or self.observation in ("state", "sensors")
        return self.target_state() if needed else None

    def _observation(
        self,
        core: np.ndarray | None,
        y_control: np.ndarray,
        target: tuple[np.ndarray, ...] | None,
        core_clipped: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N, D) observation of every env and (N,) flags of the clipped ones, from the paper's part ``core``
        (N, 3; None in the state and sensors modes) with its flags ``core_clipped`` (:meth:`_observe`), the
        (N, width) outputs the controllers see and the :meth:`target_state` of the period (None in the paper's
        modes, which do not read it)."""
        no_flags = np.zeros(self.n, dtype=bool)
        if self.layout.names == ["axis"]:  # the paper's observation: clipped in _observe
            return core, no_flags if core_clipped is None else core_clipped
        loop, values = self.loop, {}
        if core is None and self.observation == "state":  # the state observation (one function with the campaigns')
            plant = loop.plant
            obs, clipped = state_observation(self.layout, self.attitude, plant.qpos, plant.qvel, plant.home, target,
                                             loop.f_hat, self.last_action)  # fmt: skip
            return obs, clipped if core_clipped is None else clipped | core_clipped
        if core is not None:
            values["axis"] = core
        else:
            p_star, _, att_star = target
            reference = np.column_stack([p_star[:, 2], att_star])  # [z, phi, theta, psi]: :meth:`reference`
            fix = None
            if "x" in self.sensors:  # the target in the position fix's frame: relative to the start, heading-aligned
                rel = p_star[:, :2] - loop.plant.home[:, :2]
                c, s = np.cos(y_control[:, 3]), np.sin(y_control[:, 3])
                fix = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)
            values.update(sensors_values(y_control, self._sensor_columns, self.sensors, loop.plant.qvel[:, 3:6],
                                         reference, fix))  # fmt: skip
        if "fault_estimates" in self.layout.slices:
            values["fault_estimates"] = loop.f_hat[:, :4]
        if "last_action" in self.layout.slices:
            values["last_action"] = self.last_action
        obs, clipped = self.layout.assemble(values)
        return obs, clipped if core_clipped is None else clipped | core_clipped

    # ------------------------------------------------------------------ episodes
    def reset(self, ids: Sequence[int], options: Sequence[dict[str, Any] | None]) -> tuple[np.ndarray, list[dict]]:
        """Start a new episode in envs ``ids`` with their current generators (:attr:`rngs`; the caller seeds
        them); returns their observations (len(ids), D) and one info dict each."""
        ids = np.asarray(ids, dtype=int)
        self._agent_step = None  # an agent step interrupted before its end is dropped
        seeds, schedules = [], []
        for i, opts in zip(ids.tolist(), options, strict=True):
            rng = self.rngs[i]
            opts = opts or {}
            if "setpoint" in opts:
                value = opts["setpoint"]
                if not (_is_real(value) and np.isfinite(value)):
                    raise ValueError(f"QuadFaultEnv.reset: options['setpoint'] must be a finite number, got {value!r}")
                value = float(value)
                self.setpoint[i] = value
            else:
                self.setpoint[i] = float(rng.uniform(*self.setpoint_range))
            source = self.fault_source
            schedule = source.sample(rng) if isinstance(source, FaultDistribution | RotorFaultDistribution) else source
            schedules.append(schedule or FaultSchedule(()))
            seeds.append(int(rng.integers(2**31)))
            self.fault_names[i] = schedules[-1].name
            self.targets.reset(i, rng)
        self.steps[ids] = 0
        self.integral[ids] = 0.0
        self.last_action[ids] = 0.0
        self._error_sum[ids] = 0.0
        self.loop.reset(ids, seeds=seeds, faults=schedules)
        y_control = self.loop.controller_view()
        core = None
        if self.observation in ("measurement", "estimate"):
            y_axis = y_control[ids, self.axis_index]
            if self.estimator is not None:
                self.estimator.reset(ids, y_axis)
                y_axis = self.estimator.correct(y_axis, ids)
            core = np.zeros((self.n, 3), dtype=np.float32)
            core[ids] = self._observe(y_axis, self._error(y_axis, ids), ids)[0]
        obs = self._observation(core, y_control, self._target())[0][ids]
        self.last_obs[ids] = obs
        infos = [{"setpoint": float(self.setpoint[i]), "faults": self.fault_names[i]} for i in ids.tolist()]
        return obs, infos

    def check_actions(self, actions: Any) -> np.ndarray:
        """(N, dim) actions from an (N, dim) array (dim 1: also (N,); one env: also (dim,), and () for dim 1);
        NaN, inf or a wrong shape raise."""
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"QuadFaultEnv.step: action must be real numbers in [-1, 1] (an array like action_space.sample()), "
                f"got {actions!r}"
            ) from None
        dim = self.action_mode.dim
        allowed = {(self.n, dim)} | ({(self.n,)} if dim == 1 else set())
        if self.n == 1:
            allowed |= {(dim,)} | ({()} if dim == 1 else set())
        if a.shape not in allowed:
            if self.n > 1:
                want = f"({self.n}, {dim})"
            else:
                want = "(1,) (a value in [-1, 1])" if dim == 1 else f"({dim},) (values in [-1, 1])"
            raise ValueError(f"QuadFaultEnv.step: action must have shape {want}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"QuadFaultEnv.step: action must be finite, got {actions!r}")
        return a.reshape(self.n, dim)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One agent step of every env from its (N, dim) actions: (obs, reward, terminated, truncated, info) with
        (N, ...) arrays in ``info`` (no reset: the envs decide when)."""
        self.begin_step(actions)
        for _ in range(self.control_periods):
            if not self.run_period():
                break
        return self.end_step()

    def begin_step(self, actions: np.ndarray) -> None:
        """Start an agent step with the (N, dim) ``actions`` (checked by :meth:`check_actions`)."""
        loop = self.loop
        if not loop.active.all():
            stopped = np.nonzero(~loop.active)[0].tolist()
            raise RuntimeError(f"QuadFaultEnv.step called after the episode terminated (envs {stopped}); call reset()")
        actions = np.asarray(actions, dtype=float).reshape(self.n, self.action_mode.dim)
        clipped = np.minimum(np.maximum(actions, -1.0), 1.0)  # np.clip's values, without its Python wrapper
        override, command = (None, None) if self.action_mode.per_period else self.action_mode.hooks(clipped)
        self._agent_step = {
            "actions": actions,
            "clipped": clipped,
            "override": override,
            "command": command,
            "reference": self.reference(),
            "saturated": np.zeros(self.n, dtype=np.int64),
            "frozen": {},  # rows of the envs that stopped before the agent step's last period
            "record": None,
            "periods": 0,
        }

    def run_period(self) -> bool:
        """One control period of the agent step begun; False once every env has stopped (no more to run)."""
        loop, state = self.loop, self._agent_step
        flying = loop.active
        override, command = state["override"], state["command"]
        if self.action_mode.per_period:  # the inner rate loop reads the gyro every period
            override, command = self.action_mode.hooks(state["clipped"], loop.plant.qvel[:, 3:6])
        record = loop.step(state["reference"], override=override, command=command, keep=_KEEP)
        state["record"] = record
        if self.estimator is not None:  # the first period's measurement was folded in when it was observed
            rows = slice(None) if flying.all() else np.nonzero(flying)[0]  # an env that stopped keeps its estimate
            if state["periods"] > 0:
                self.estimator.correct(record["y_control"][rows, self.axis_index], rows)
            self.estimator.predict(override[self.axis_index][rows], rows)
        state["periods"] += 1
        # the periods with a saturated rotor, of the envs that flew it: compiled (quadsim.kernels.count_saturated)
        kernels.count_saturated(record["saturation"], flying, state["saturated"])
        if not loop.all_active:  # rare: keep each stopped env's last flown period
            stopped = flying & ~loop.active
            for key in _KEEP:
                state["frozen"].setdefault(key, record[key].copy())[stopped] = record[key][stopped]
            return bool(loop.active.any())
        return True

    def end_step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Finish the agent step begun: what :meth:`step` returns."""
        loop, state = self.loop, self._agent_step
        if state is None or state["record"] is None:
            raise RuntimeError("AxisTask.end_step: no control period was run since begin_step()")
        self._agent_step = None
        actions, clipped, saturated = state["actions"], state["clipped"], state["saturated"]
        record, frozen = state["record"], state["frozen"]
        last = {key: record[key] for key in _KEEP}
        if frozen:
            gone = ~loop.active
            for key in _KEEP:
                last[key] = np.where(gone.reshape(-1, *([1] * (record[key].ndim - 1))), frozen[key], record[key])
        y_c, f_a, f_s, f_hat = last["y_control"], last["f_actuator"], last["f_sensor"], last["f_hat"]
        #: The last flown control period's signals of every env ((N, ...) arrays: y_control, f_actuator, f_sensor,
        #: f_hat, saturation), for wrappers that log a step (quadsim.envs.live_rerun).
        self.last_signals = last
        termination = loop.terminated.copy()
        done = ~loop.active  # the envs whose loop stopped them: a reason in termination
        self.steps += 1
        self.last_action = clipped
        # After a termination the state may be non-finite: observe the last flown period's measurement instead.
        y_now = loop.controller_view() if not done.all() else y_c
        y_all = np.where(done[:, None], y_c, y_now)
        y_obs = y_all[:, self.axis_index]
        if self.estimator is not None:
            y_obs = self.estimator.correct(y_obs)
        e = self._error(y_obs)
        finite = np.isfinite(e) & np.isfinite(y_obs)
        raw_integral = np.where(finite, self.integral + e * self.agent_dt, self.integral)
        self.integral = np.minimum(np.maximum(raw_integral, -self.integral_limit), self.integral_limit)  # np.clip's
        core = core_clipped = None
        if self.observation in ("measurement", "estimate"):
            core, core_clipped = self._observe(y_obs, e)
        target = self._target()  # the observation's and the reward's, once per step
        new_obs, obs_clipped = self._observation(core, y_all, target, core_clipped)
        if core is None or len(self.layout.names) > 1:
            finite &= np.isfinite(new_obs).all(axis=1)
        obs = np.where(finite[:, None], new_obs, self.last_obs)
        if not finite.all():  # a non-finite observation ends its episode (rare)
            termination[~finite & ~done] = "non-finite state"
            loop.stop(~finite & ~done, "non-finite state")
        self.last_obs = obs.astype(np.float32)
        terminated = done | ~finite  # a reason in termination
        truncated = (self.steps >= self.episode_steps) & ~terminated
        ended = truncated  # a successful episode runs to its end
        if self.position_task:
            plant = loop.plant
            p_star, v_star, _ = target
            norms = np.empty((self.n, 3))  # |p* - p|, |v* - v|, |omega|, a non-finite component as inf (compiled)
            kernels.position_norms(plant.qpos, plant.qvel, np.ascontiguousarray(p_star), np.ascontiguousarray(v_star),
                                   norms)  # fmt: skip
            distance = norms[:, 0]
            in_tolerance = distance < self.success_band
            reward, terms = reward_and_terms(norms, clipped)
            self._error_sum += np.where(np.isfinite(distance), distance, 0.0)
            if self.task_name == "trajectory":
                success = ended & (self._error_sum / np.maximum(self.steps, 1) < self.success_band)
            else:
                success = ended & in_tolerance
            error = np.where(np.isfinite(distance), distance, np.nan)
        else:
            in_tolerance = finite & (np.abs(np.where(finite, e, np.inf)) < self.tolerance)
            if self.reward_mode == "paper":
                terms = {"tracking": np.where(in_tolerance, 10.0, 1.0)}
            else:  # dense (module docstring): the termination term makes ending early never pay
                e_max = OBSERVATION_BOUND[self.axis]
                cost = np.minimum(np.abs(np.where(finite, e, np.inf)), e_max)
                terms = {"tracking": -cost, "action": -0.01 * np.mean(clipped**2, axis=1),
                         "termination": np.where(terminated, -(self.episode_steps - self.steps) * (e_max + 0.01),
                                                 0.0)}  # fmt: skip
            band = self.tolerance if self.task_name == "setpoint" else self.success_band
            success = ended & finite & (np.abs(np.where(finite, e, np.inf)) < band)
            error = np.where(finite, e, np.nan)
            reward = sum(terms.values())
        info = {
            "setpoint": self.setpoint.copy(),
            "error": error,
            "in_tolerance": in_tolerance,
            "is_success": success,
            "reward_terms": terms,
            "action_clipped": (clipped != actions).any(axis=1),
            "integral_clipped": raw_integral != self.integral,
            "observation_clipped": obs_clipped & finite,
            "saturated_periods": saturated,
            "termination": termination,
            "t": loop.t.copy(),
            "f_actuator": f_a,
            "f_sensor": f_s,
            "f_hat": f_hat[:, : len(self.estimated)],  # the observer's channels, :attr:`estimated`
        }
        return self.last_obs.copy(), reward.astype(np.float64), terminated, truncated, info

    def info_of(self, info: dict[str, Any], i: int) -> dict[str, Any]:
        """Env i's entries of a :meth:`step` info, as plain Python values (the single env's ``info``)."""
        error = info["error"][i]
        return {
            "setpoint": float(info["setpoint"][i]),
            "error": None if np.isnan(error) else float(error),  # keep NaN out of what leaves the env
            "in_tolerance": bool(info["in_tolerance"][i]),
            "is_success": bool(info["is_success"][i]),
            "reward_terms": {k: float(v[i]) for k, v in info["reward_terms"].items()},
            "action_clipped": bool(info["action_clipped"][i]),
            "integral_clipped": bool(info["integral_clipped"][i]),
            "observation_clipped": bool(info["observation_clipped"][i]),
            "saturated_periods": int(info["saturated_periods"][i]),
            "termination": info["termination"][i],
            "t": float(info["t"][i]),
            "f_actuator": info["f_actuator"][i].copy(),
            "f_sensor": info["f_sensor"][i].copy(),
            "f_hat": dict(zip(self.estimated, info["f_hat"][i].tolist(), strict=True)),
        }


#: The keywords of the QuadFault envs (those of :class:`AxisTask` but the batch's own ``n``, ``nthread``, ``plant``).
TASK_KEYWORDS = frozenset(inspect.signature(AxisTask.__init__).parameters) - {"self", "n", "nthread", "plant"}
