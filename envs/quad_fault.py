"""``QuadFault-v0``: one axis of the quadcopter driven by an agent, the others held by PID, faults injected.

The paper's learning task (§V-VI, NOTES items 6-8) by default: the agent drives the yaw channel psi through a
normalised virtual acceleration (the u_r of eq 27) while PID holds z, phi and theta; the PI observer and the
fault-tolerant compensator run inside the loop (:class:`quadsim.simulation.ClosedLoop`, the same loop as
:func:`quadsim.simulation.simulate`).

Spaces
------
action
    ``Box(-1, 1, (1,))``: virtual acceleration of the axis as a fraction of its limit
    (:func:`quadsim.agents.pid.default_limits`: m/s^2 for z, rad/s^2 for the angles). Actions outside [-1, 1]
    are clipped and reported in ``info["action_clipped"]``; NaN, inf or a wrong shape raise ValueError.
observation
    ``[y_axis, e, integral of e]`` (float32), y the measurement the controllers see (after FTC), e = r - y
    (angles wrapped to [-pi, pi)), the integral over the episode (units x s). Symmetric bounds (NOTES item 6):
    y in [-pi, pi] (z: [-50, 50] m), e in [-pi, pi] (z: [-50, 50] m), integral in +-``integral_limit``;
    the integral is clipped there and ``info["integral_clipped"]`` says so.

Reward
------
``"paper"``: 10 if |e| < ``tolerance`` (0.01) else 1 (NOTES item 7). ``"dense"``: -|e| / e_scale - 0.01 a^2,
e_scale = 1 rad (z: 1 m). ``info["reward_terms"]`` has the parts.

Episodes (NOTES item 8)
-----------------------
``episode_steps`` (1000) agent steps of ``agent_dt`` (0.1 s) = 100 s, a random set-point per episode uniform in
``setpoint_range`` (psi: [-pi/2, pi/2] rad; phi, theta: [-0.3, 0.3] rad; z: [0.5, 2] m). Terminated on a crash
(floor), a flip, a fly-away (50 m from the start) or a non-finite state, with ``info["termination"]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quadsim.agents.pid import ANGLE_AXES, AXES, default_limits
from quadsim.disturbances import WindModel, wind_from_config
from quadsim.fault_sampling import FaultDistribution
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.model import HOVER_HEIGHT
from quadsim.params import QuadParams
from quadsim.rotations import wrap_angle
from quadsim.simulation import ClosedLoop, SimulationConfig

__all__ = ["QuadFaultEnv"]

DEFAULT_SETPOINT_RANGE = {"z": (0.5, 2.0), "phi": (-0.3, 0.3), "theta": (-0.3, 0.3), "psi": (-np.pi / 2, np.pi / 2)}
REWARDS = ("paper", "dense")
FLY_AWAY = 50.0  # m
#: Bound of y and e in the observation: pi on the angles, the fly-away distance on z (m).
OBSERVATION_BOUND = {a: (float(np.pi) if a in ANGLE_AXES else FLY_AWAY) for a in AXES}
ACTUATOR_CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")

FaultsArg = None | str | FaultSchedule | Sequence[FaultSpec] | FaultDistribution


class QuadFaultEnv(gym.Env):
    """Quadcopter axis-control task with fault injection (see the module docstring).

    Parameters
    ----------
    axis
        Channel the agent drives: ``"z"``, ``"phi"``, ``"theta"`` or ``"psi"`` (default, as in the paper).
    faults
        None; a preset name (``"paper-1"``, ``"paper-2"``, ``"paper-3"``); a :class:`FaultSchedule` or a list of
        :class:`FaultSpec`; or a :class:`FaultDistribution` drawn anew each episode from the env's generator.
    observer, ftc
        PI observer (on the four actuator channels) and fault compensation on or off.
    reward
        ``"paper"`` or ``"dense"``.
    agent_dt, control_dt, physics_dt
        Agent, control/observer and physics periods (s); agent_dt a multiple of control_dt.
    episode_steps
        Agent steps per episode before truncation.
    setpoint_range
        (low, high) of the random set-point (m or rad); default per axis in the module docstring.
    sensor_noise_std
        Noise on y = [z, phi, theta, psi] (m, rad); default none
        (:data:`quadsim.disturbances.DEFAULT_SENSOR_NOISE_STD` holds realistic levels).
    wind
        A :mod:`quadsim.disturbances` wind model, or its scenario-file form (``{"kind": "dryden", ...}`` or a
        list of such tables, :func:`quadsim.disturbances.wind_from_config`); seeded from the env's generator.
    params
        Vehicle parameters (default ``paper`` preset).
    tolerance
        |e| below which the paper reward pays 10.
    integral_limit
        Bound of the observed error integral (units x s).
    render_mode
        None, ``"rgb_array"`` (offscreen MuJoCo; headless through EGL: ``MUJOCO_GL=egl`` is set if unset and
        there is no display) or ``"human"`` (the MuJoCo viewer).
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(
        self,
        *,
        axis: str = "psi",
        faults: FaultsArg = None,
        observer: bool = True,
        ftc: bool = True,
        reward: str = "paper",
        agent_dt: float = 0.1,
        control_dt: float = 0.01,
        physics_dt: float = 0.001,
        episode_steps: int = 1000,
        setpoint_range: tuple[float, float] | None = None,
        sensor_noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        wind: WindModel | Mapping | Sequence[Mapping] | None = None,
        params: QuadParams | None = None,
        tolerance: float = 0.01,
        integral_limit: float = 100.0,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
    ) -> None:
        if axis not in AXES:
            raise ValueError(f"QuadFaultEnv: axis must be one of {AXES}, got {axis!r}")
        if reward not in REWARDS:
            raise ValueError(f"QuadFaultEnv: reward must be one of {REWARDS}, got {reward!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"QuadFaultEnv: render_mode must be None or one of {self.metadata['render_modes']}")
        if not (isinstance(episode_steps, int) and episode_steps >= 1):
            raise ValueError(f"QuadFaultEnv: episode_steps must be an integer >= 1, got {episode_steps!r}")
        ratio = agent_dt / control_dt
        if not (agent_dt > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
            raise ValueError(
                f"QuadFaultEnv: agent_dt ({agent_dt}) must be a positive multiple of control_dt ({control_dt})"
            )
        for name, value in (("tolerance", tolerance), ("integral_limit", integral_limit)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"QuadFaultEnv: {name} must be a finite number > 0, got {value!r}")
        self.axis = axis
        self.axis_index = AXES.index(axis)
        self.reward_mode = reward
        self.agent_dt = agent_dt
        self.control_periods = round(ratio)
        self.episode_steps = episode_steps
        self.tolerance = tolerance
        self.integral_limit = integral_limit
        self.render_mode = render_mode
        self._width, self._height = width, height
        self.params = params or QuadParams.preset("paper")
        lo, hi = setpoint_range if setpoint_range is not None else DEFAULT_SETPOINT_RANGE[axis]
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ValueError(
                f"QuadFaultEnv: setpoint_range must be finite (low, high) with low <= high, got {(lo, hi)}"
            )
        self.setpoint_range = (float(lo), float(hi))
        self.action_scale = float(default_limits(self.params)[axis][1])

        self._fault_source = self._parse_faults(faults)
        config = SimulationConfig(
            params=self.params,
            duration=episode_steps * agent_dt,
            physics_dt=physics_dt,
            control_dt=control_dt,
            observer=observer,
            ftc=ftc,
            observer_channels=ACTUATOR_CHANNELS if observer else (),
            sensor_noise_std=tuple(sensor_noise_std),
            wind=wind if wind is None or hasattr(wind, "velocity") else wind_from_config(wind, dt=control_dt),
        )
        self.loop = ClosedLoop(config)

        bound_y = OBSERVATION_BOUND[axis]
        self.observation_space = spaces.Box(
            low=np.array([-bound_y, -bound_y, -integral_limit], dtype=np.float32),
            high=np.array([bound_y, bound_y, integral_limit], dtype=np.float32),
            dtype=np.float32,
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._renderer = None
        self._viewer = None
        self._reset_episode_state()

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _parse_faults(faults: FaultsArg) -> FaultSchedule | FaultDistribution | None:
        if faults is None or isinstance(faults, FaultSchedule | FaultDistribution):
            return faults
        if isinstance(faults, str):
            return preset(faults)
        if isinstance(faults, Sequence) and all(isinstance(f, FaultSpec) for f in faults):
            return FaultSchedule(tuple(faults))
        raise ValueError(
            "QuadFaultEnv: faults must be None, a preset name, a FaultSchedule, a list of FaultSpec or a "
            f"FaultDistribution, got {type(faults).__name__}"
        )

    def _reset_episode_state(self) -> None:
        self._steps = 0
        self._integral = 0.0
        self._setpoint = 0.0
        self._last_obs = np.zeros(3, dtype=np.float32)

    def _reference(self) -> np.ndarray:
        r = np.array([HOVER_HEIGHT, 0.0, 0.0, 0.0])
        r[self.axis_index] = self._setpoint
        return r

    def _error(self, y_axis: float) -> float:
        e = self._setpoint - y_axis
        return wrap_angle(e) if self.axis in ANGLE_AXES else e

    def _observe(self, y_axis: float, e: float) -> np.ndarray:
        y_obs = wrap_angle(y_axis) if self.axis in ANGLE_AXES else y_axis
        return np.array([y_obs, e, self._integral], dtype=np.float32)

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._reset_episode_state()
        options = options or {}
        if "setpoint" in options:
            self._setpoint = float(options["setpoint"])
        else:
            self._setpoint = float(self.np_random.uniform(*self.setpoint_range))
        source = self._fault_source
        schedule = source.sample(self.np_random) if isinstance(source, FaultDistribution) else source
        self.loop.reset(seed=int(self.np_random.integers(2**31)), faults=schedule or FaultSchedule(()))
        y_axis = float(self.loop.controller_view()[self.axis_index])
        obs = self._observe(y_axis, self._error(y_axis))
        self._last_obs = obs
        info = {"setpoint": self._setpoint, "faults": self.loop.faults.name}
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape not in ((1,), ()):
            raise ValueError(f"QuadFaultEnv.step: action must have shape (1,) (a value in [-1, 1]), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"QuadFaultEnv.step: action must be finite, got {action!r}")
        if self.loop.terminated:
            raise RuntimeError("QuadFaultEnv.step called after the episode terminated; call reset()")
        value = float(a.reshape(-1)[0])
        clipped = min(max(value, -1.0), 1.0)
        v = clipped * self.action_scale
        reference = self._reference()
        saturated = 0
        record = None
        for _ in range(self.control_periods):
            record = self.loop.step(reference, override={self.axis_index: v})
            saturated += int(np.any(record["saturation"] != 0))
            if self.loop.terminated:
                break
        termination = self.loop.terminated
        if termination is None and np.max(np.abs(self.loop.plant.position - [0, 0, HOVER_HEIGHT])) > FLY_AWAY:
            termination = f"fly-away: more than {FLY_AWAY:g} m from the start"
        self._steps += 1

        # After a termination the state may be non-finite: observe the last period's measurement instead.
        y_c = record["y_control"] if termination else self.loop.controller_view()
        y_axis = float(y_c[self.axis_index])
        e = self._error(y_axis)
        finite = np.isfinite(e) and np.isfinite(y_axis)
        if finite:
            raw_integral = self._integral + e * self.agent_dt
            self._integral = float(np.clip(raw_integral, -self.integral_limit, self.integral_limit))
            obs = self._observe(
                y_axis, float(np.clip(e, -self.observation_space.high[1], self.observation_space.high[1]))
            )
            self._last_obs = obs
        else:
            raw_integral = self._integral
            termination = termination or "non-finite state"
            obs = self._last_obs
        in_tolerance = bool(finite and abs(e) < self.tolerance)
        if self.reward_mode == "paper":
            terms = {"tracking": 10.0 if in_tolerance else 1.0}
        else:
            terms = {"tracking": -abs(e) if finite else -np.pi, "action": -0.01 * clipped**2}
        reward = float(sum(terms.values()))
        truncated = self._steps >= self.episode_steps and termination is None
        info = {
            "setpoint": self._setpoint,
            "error": float(e) if finite else float("nan"),
            "in_tolerance": in_tolerance,
            "reward_terms": terms,
            "action_clipped": clipped != value,
            "integral_clipped": raw_integral != self._integral,
            "saturated_periods": saturated,
            "termination": termination,
            "t": self.loop.t,
            "f_actuator": record["f_actuator"].copy(),
            "f_sensor": record["f_sensor"].copy(),
            "f_hat": dict(zip((c.value for c in self.loop.channels), record["f_hat"].tolist(), strict=True)),
        }
        if info["error"] != info["error"]:  # keep NaN out of what leaves the env
            info["error"] = None
        if self.render_mode == "human":
            self.render()
        return obs, reward, termination is not None, truncated, info

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                import mujoco  # quadsim/__init__.py chose MUJOCO_GL=egl on a headless machine

                try:
                    self._renderer = mujoco.Renderer(self.loop.plant.model, self._height, self._width)
                except Exception as exc:  # the GL back-end is the usual culprit on headless machines
                    raise RuntimeError(
                        f"offscreen rendering failed ({exc}); on a headless machine set MUJOCO_GL=egl (Mesa EGL) "
                        "or MUJOCO_GL=osmesa (Debian package libosmesa6) before importing mujoco"
                    ) from exc
            self._renderer.update_scene(self.loop.plant.data, camera="chase")
            return self._renderer.render()
        if self.render_mode == "human":
            if self._viewer is None:
                import mujoco.viewer

                self._viewer = mujoco.viewer.launch_passive(self.loop.plant.model, self.loop.plant.data)
            self._viewer.sync()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
