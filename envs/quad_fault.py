"""``QuadFault-v0``: one axis of the quadcopter driven by an agent, the others held by PID, faults injected.

The task, its spaces, reward and episodes are those of :class:`quadsim.envs.axis_task.AxisTask` (its module
docstring), which this env runs for one vehicle; :class:`quadsim.envs.quad_fault_vector.QuadFaultVectorEnv` runs
the same task for N vehicles in one batch.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym

from quadsim.envs.axis_task import (
    ACTUATOR_CHANNELS,
    DEFAULT_SETPOINT_RANGE,
    OBSERVATION_BOUND,
    OBSERVATIONS,
    REWARDS,
    TASK_KEYWORDS,
    AxisTask,
)
from quadsim.envs.rendering import VehicleRenderer, require_viewer

__all__ = [
    "ACTUATOR_CHANNELS",
    "DEFAULT_SETPOINT_RANGE",
    "OBSERVATIONS",
    "OBSERVATION_BOUND",
    "REWARDS",
    "QuadFaultEnv",
]

RENDER_MODES = ("rgb_array", "human")


class QuadFaultEnv(gym.Env):
    """Quadcopter axis-control task with fault injection (:mod:`quadsim.envs.axis_task`).

    Parameters
    ----------
    axis
        Channel the agent drives: ``"z"``, ``"phi"``, ``"theta"`` or ``"psi"`` (default, as in the paper).
    faults
        None; a preset name (``"paper-1"``, ``"paper-2"``, ``"paper-3"``); a :class:`FaultSchedule` or a list of
        :class:`FaultSpec`; or a :class:`FaultDistribution` drawn anew each episode from the env's generator.
    observer, ftc
        PI observer (on the four actuator channels) and fault compensation on or off.
    action
        What the agent commands (:mod:`quadsim.envs.action_modes`): ``"axis"`` (default, the paper's: one axis's
        virtual acceleration), ``"virtual_accel"`` (all four), ``"thrust_rates"`` (collective thrust and body-rate
        set-points through an inner rate loop) or ``"rotors"`` (the rotor thrusts: four on the plus quad).
    task
        What an episode asks (:mod:`quadsim.envs.tasks`): ``"setpoint"`` (default, the paper's), ``"hover"``,
        ``"trajectory"`` or ``"fault_recovery"``; ``target_range`` (m), ``trajectory`` (``"figure8"`` or
        ``"random"``), ``period`` (s) and ``success_band`` (``info["is_success"]``) shape them.
    reward
        ``"paper"`` or ``"dense"`` on the set-point tasks (default ``"paper"``), ``"position"`` (the default and only
        reward) on the position tasks; its terms are in ``info["reward_terms"]``.
    agent_dt, control_dt, physics_dt
        Agent, control/observer and physics periods (s); agent_dt a multiple of control_dt.
    episode_steps
        Agent steps per episode before truncation.
    setpoint_range
        (low, high) of the random set-point (m or rad); default per axis in the module docstring.
    sensor_noise_std
        Noise on y = [z, phi, theta, psi] (m, rad); default none
        (:data:`quadsim.simulation.disturbances.DEFAULT_SENSOR_NOISE_STD` holds realistic levels).
    wind
        A :mod:`quadsim.simulation.disturbances` wind model, or its scenario-file form (``{"kind": "dryden", ...}`` or a
        list of such tables, :func:`quadsim.simulation.disturbances.wind_from_config`); seeded from the env's generator.
    params
        Vehicle parameters (default ``paper`` preset).
    airframe
        Fly another vehicle than ``params``' plus quad (``SimulationConfig.airframe``): an
        :class:`~quadsim.physics.airframe.Airframe`, a preset name (``"crazyflie2x"``, ``"firefly"``), the path of a
        TOML file or a dict of its fields; not with ``params``. The controllers, the action limits and the rate loop
        use its rigid body and rotor authority, ``action="rotors"`` has one entry per rotor (R,) with a = 0 hovering,
        ``fault_recovery``'s default rotor faults are drawn over its rotors rotor1..rotorR
        (:mod:`quadsim.envs.action_modes`); ``"paper"`` and ``"luukkonen"`` fly exactly as the default env.
    tolerance
        |e| below which the paper reward pays 10.
    integral_limit
        Bound of the observed error integral (units x s).
    sensors, observer_model
        What the vehicle measures and the observer's linear model (``SimulationConfig.sensors`` and
        ``observer_model``): e.g. ``sensors=("z", "phi", "theta", "psi", "x", "y"), observer_model="full"`` flies the
        12-state observer with a horizontal position fix; default the paper's four outputs and 8-state model.
    observation
        What the agent observes (:mod:`quadsim.envs.observation_modes`): ``"paper"`` (or ``"measurement"``, the
        default: the paper's [y, e, integral e] of the axis's measurement), ``"estimate"`` (the same from
        :class:`quadsim.envs.axis_task.AxisEstimator`'s Kalman estimate of the axis, which filters sensor noise as a
        flight controller's estimator would), ``"state"`` (true position, velocity, attitude as a quaternion or,
        ``attitude="matrix"``, rotation-matrix rows, body rates and the errors to the target) or ``"sensors"``
        (the noisy, possibly faulty outputs the controllers see, the gyro and their errors);
        ``observe_fault_estimates`` and ``observe_last_action`` append the observer's actuator-fault estimates and
        the last action.
    render_mode
        None, ``"rgb_array"`` (offscreen MuJoCo; headless through EGL: ``MUJOCO_GL=egl`` is set if unset and
        there is no display) or ``"human"`` (the MuJoCo viewer; without a usable display the constructor raises
        :class:`RuntimeError` saying how to render headless, :func:`quadsim.envs.rendering.require_viewer`).
    """

    metadata: ClassVar[dict] = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(
        self,
        *,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        **kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"QuadFaultEnv: render_mode must be None or one of {list(RENDER_MODES)}")
        if render_mode == "human":
            require_viewer()  # before MuJoCo's viewer can end the process for want of a display
        unknown = sorted(set(kwargs) - TASK_KEYWORDS)
        if unknown:
            raise TypeError(
                f"QuadFaultEnv got unexpected keyword arguments {unknown}; allowed: {sorted(TASK_KEYWORDS)}"
            )
        self.task = AxisTask(n=1, nthread=1, **kwargs)
        task = self.task
        self.loop = task.loop
        self.axis, self.axis_index, self.reward_mode = task.axis, task.axis_index, task.reward_mode
        self.agent_dt, self.control_periods, self.episode_steps = (
            task.agent_dt,
            task.control_periods,
            task.episode_steps,
        )
        self.tolerance, self.integral_limit, self.params = task.tolerance, task.integral_limit, task.params
        self.setpoint_range, self.action_scale = task.setpoint_range, task.action_scale
        self.observation_space, self.action_space = task.observation_space, task.action_space
        self.render_mode = render_mode
        self.renderer = VehicleRenderer(self.loop.plant, width=width, height=height)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.task.rngs[0] = self.np_random
        obs, infos = self.task.reset([0], [options])
        if self.render_mode == "human":
            self.render()
        return obs[0], infos[0]

    def step(self, action):
        task = self.task
        actions = task.check_actions(action)
        obs, reward, terminated, truncated, info = task.step(actions)
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), task.info_of(info, 0)

    def render(self):
        if self.render_mode == "rgb_array":
            return self.renderer.rgb_array(0)
        if self.render_mode == "human":
            self.renderer.show(0)
        return None

    def close(self) -> None:
        self.renderer.close()
