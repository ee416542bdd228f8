"""The ``quadfault`` domain of the dm_env suite: QuadFault-v0's task as a ``dm_control.rl.control.Environment``.

One implementation, two APIs: the task here is :class:`quadsim.envs.axis_task.AxisTask`, the task of the Gymnasium
env ``QuadFault-v0`` (its N = 1 case), flown in the MuJoCo data of a :class:`Physics` built from the same MJCF
(:func:`quadsim.physics.batch_plant.build_plant_model`: the plus quad of ``params``, or the vehicle of
``airframe=``, any preset, TOML file or :class:`~quadsim.physics.airframe.Airframe`) through
:class:`~quadsim.physics.scene_plant.ScenePlant`. Same seed, same trajectory: with ``task_kwargs={"random": s}`` (an
integer) the episodes equal ``QuadFault-v0``'s after ``reset(seed=s)`` and the resets after it, bit for bit
(``tests/test_suite.py``; for airframes, ``tests/test_suite_airframes.py``), e.g.
``suite.load("quadfault", "yaw", task_kwargs={"random": 0, "airframe": "crazyflie2x"})``.

Seeding
-------
dm_control's convention: an episode's randomness comes from the task's ``random`` (a ``numpy.random.RandomState``)
at ``initialize_episode``, so replacing it (``task._random = RandomState(s)``, as shimmy's
``DmControlCompatibilityV0.reset(seed=s)`` does) or reseeding it (``task.random.seed(s)``) before ``reset()``
gives the same episode for the same s. The episode's generator G (set-point, fault draw, the seeds of its noise,
fault and wind streams: what ``QuadFault-v0`` draws from ``np_random``) follows from the state of ``random`` when
the episode starts:

* ``random`` freshly seeded with an integer s (its state is ``RandomState(s)``'s): G = ``default_rng(s)``, the
  generator of ``QuadFault-v0``'s ``reset(seed=s)``;
* ``random`` as the previous episode left it: G continues from the previous episode, as ``QuadFault-v0``'s
  ``reset()`` without a seed;
* any other state (None at construction, a RandomState seeded otherwise, drawn from elsewhere):
  G = ``default_rng(e)`` with e = ``random.randint(2**32)``.

Every episode draws one number from ``random`` (e above), so an untouched ``random`` advances one draw per
episode, as a dm_control suite task's does.

How a step runs
---------------
``Environment.step(action)`` calls ``task.before_step`` (the agent's action becomes the override of its axis,
:meth:`AxisTask.begin_step`), then ``physics.step(n_sub_steps)`` with ``n_sub_steps = agent_dt / physics_dt``, then
``task.after_step`` (observation, reward, termination, :meth:`AxisTask.end_step`). The vehicle's onboard loop
(sensor faults and noise, FTC, PID with eq 27, actuator faults, mixer, rotor faults, wind, PI observer) runs every
control period, so :meth:`Physics.step` runs it: each ``control_dt / physics_dt`` physics steps are one period of
:class:`quadsim.simulation.ClosedLoop`. (An rl.control Task sets the controls once per agent step and the physics
holds them for ``n_sub_steps``; the vehicle's own 100-Hz loop has to run between those physics steps.)

Spaces
------
action
    ``BoundedArray((1,), float64, -1, 1)``, the normalised virtual acceleration of the task's axis (with another
    ``action=`` of the env, :mod:`quadsim.envs.action_modes`, an array named after the mode: (4,), or (R,) for
    ``rotors`` on an airframe of R rotors).
observation
    An ordered dict of named (1,) float32 arrays: ``measured`` (y of the axis as the controllers see it, m or rad),
    ``error`` (r - y) and ``integral`` (of the error over the episode, units x s), bounded as QuadFault-v0's.
    With another ``observation=`` (:mod:`quadsim.envs.observation_modes`) one named array per part of the env's
    observation (``position``, ``velocity``, ``attitude``, ... ``fault_estimates``, ``last_action``).

Reward as QuadFault-v0's (``reward="paper"``: 10 within 0.01 of the set-point, else 1). Discount 0 when the episode
terminates (crash, flip, fly-away, non-finite state, ``physics.termination``), 1 otherwise; the time limit is
``episode_steps * agent_dt``.
"""

from __future__ import annotations

import collections
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from quadsim.envs.axis_task import AxisTask
from quadsim.faults.sampling import FaultDistribution
from quadsim.physics.airframe import Airframe
from quadsim.physics.batch_plant import build_plant_model
from quadsim.physics.model import DEFAULT_PHYSICS_DT, HOVER_HEIGHT
from quadsim.physics.params import QuadParams
from quadsim.physics.scene_plant import ScenePlant
from quadsim.simulation import SimulationConfig

__all__ = ["SUITE", "Physics", "QuadFaultTask", "fault_recovery", "hover", "pitch", "roll", "yaw"]

#: Observation names and their column in QuadFault-v0's observation.
OBSERVATIONS = ("measured", "error", "integral")


#: MT19937's state length: the position of a freshly seeded RandomState in its key.
_MT_STATE = 624


def _fresh_seed(random: np.random.RandomState) -> int | None:
    """The integer s if ``random`` is in the state ``RandomState(s)`` starts in, else None.

    MT19937 seeded with an integer s in [0, 2**32) starts with key[0] = s at position 624 (Matsumoto and
    Nishimura's ``init_genrand``); the candidate s is checked against the whole state of ``RandomState(s)``.
    """
    state = random.get_state(legacy=False)
    if state["bit_generator"] != "MT19937" or state["has_gauss"] or state["state"]["pos"] != _MT_STATE:
        return None
    seed = int(state["state"]["key"][0])
    fresh = np.random.RandomState(seed).get_state(legacy=False)
    return seed if np.array_equal(fresh["state"]["key"], state["state"]["key"]) else None


def _same_state(a: Any, b: Any) -> bool:
    """Whether two ``RandomState.get_state(legacy=False)`` values are equal (dicts of numbers and arrays)."""
    if isinstance(a, dict) or isinstance(b, dict):
        return (
            isinstance(a, dict)
            and isinstance(b, dict)
            and a.keys() == b.keys()
            and all(_same_state(a[k], b[k]) for k in a)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    return a == b


class Physics(dm_mujoco.Physics):
    """The vehicle's Physics: :meth:`step` runs the onboard closed loop every control period once a task flies it."""

    _flight: AxisTask | None = None

    def fly(self, task: AxisTask | None) -> None:
        """Let ``task`` (an :class:`AxisTask` whose plant is this Physics's data) run its control periods in
        :meth:`step`; None makes :meth:`step` a plain MuJoCo step again."""
        self._flight = task

    def step(self, nstep: int = 1) -> None:
        """``nstep`` physics steps; with a task flying, in whole control periods of its closed loop."""
        task = self._flight
        if task is None:
            super().step(nstep)
            return
        substeps = task.loop._substeps
        if nstep % substeps:
            raise ValueError(
                f"Physics.step: nstep ({nstep}) must be a whole number of control periods ({substeps} steps each)"
            )
        for _ in range(nstep // substeps):
            if not task.run_period():
                break
        mujoco.mj_forward(self.model.ptr, self.data.ptr)  # positions, sensors and contacts of the new state

    @property
    def termination(self) -> str | None:
        """Why the vehicle stopped (crash, flip, fly-away, non-finite state), or None while it flies."""
        return None if self._flight is None else self._flight.loop.terminated[0]


def _flown_vehicle(env_kwargs: dict[str, Any]) -> QuadParams | Airframe:
    """What MuJoCo flies for QuadFault-v0's keywords: ``params`` (the plus quad, default ``paper``), or the vehicle
    of ``airframe=`` as the env's :class:`~quadsim.simulation.SimulationConfig` flies it (its ``plant``: the plus
    quad's QuadParams for an airframe that is the paper's quad with ideal motors, else the airframe)."""
    airframe = env_kwargs.get("airframe")
    if airframe is None:
        params = env_kwargs.get("params")
        return params if isinstance(params, QuadParams) else QuadParams.preset("paper")  # the task names a bad one
    try:
        return SimulationConfig(airframe=dict(airframe) if isinstance(airframe, Mapping) else airframe).plant
    except ValueError:
        AxisTask(n=1, **env_kwargs)  # raises the env's own error, naming the keyword
        raise


class QuadFaultTask(base.Task):
    """QuadFault-v0's task (keyword arguments of :class:`quadsim.envs.quad_fault.QuadFaultEnv`; module docstring).

    ``random``: an integer seed, a ``numpy.random.RandomState`` or None, as every suite task takes; each episode's
    generator follows from its state at ``initialize_episode`` (module docstring, Seeding): an integer s gives the
    episodes of ``QuadFault-v0`` after ``reset(seed=s)`` and the resets after it.
    """

    def __init__(self, *, random: int | np.random.RandomState | None = None, **env_kwargs: Any) -> None:
        super().__init__(random=random)
        #: The state of :attr:`random` after the last episode's draw (None before the first episode).
        self._left: dict | None = None
        vehicle = _flown_vehicle(env_kwargs)
        physics_dt = env_kwargs.get("physics_dt", DEFAULT_PHYSICS_DT)
        try:
            model = build_plant_model(vehicle, physics_dt=physics_dt)
        except (TypeError, ValueError) as err:  # the task below names the keyword; the builder may see it first
            raise ValueError(f"QuadFaultEnv: physics_dt must be a finite number > 0 s, got {physics_dt!r}") from err
        #: The Physics this task flies (the suite's factories hand it to the Environment).
        self.physics = Physics.from_model(dm_mujoco.wrapper.MjModel(model))
        plant = ScenePlant(self.physics.model.ptr, self.physics.data.ptr, vehicle)
        #: QuadFault-v0's task of one env over :attr:`physics` (validates the keywords as the env does).
        self.task = AxisTask(n=1, plant=plant, **env_kwargs)
        self.physics.fly(self.task)
        self._obs = np.zeros(self.task.observation_space.shape, dtype=np.float32)
        #: (name, columns) of the named observation arrays: the paper's three, or each part of the env's layout.
        self._fields = []
        for name, columns in self.task.layout.slices.items():
            if name == "axis":
                self._fields += [
                    (n, slice(columns.start + i, columns.start + i + 1)) for i, n in enumerate(OBSERVATIONS)
                ]
            else:
                self._fields.append((name, columns))
        self._reward = 0.0
        self._terminated = False

    @property
    def control_timestep(self) -> float:
        """The agent's step (s): ``agent_dt``."""
        return self.task.agent_dt

    def _episode_generator(self) -> np.random.Generator:
        """The next episode's generator from the state of :attr:`random` (module docstring, Seeding); draws one
        number from :attr:`random`.

        ``default_rng(s)`` where :attr:`random` is freshly seeded with the integer s, the previous episode's
        generator (continued) where :attr:`random` is as that episode left it, else ``default_rng(e)`` with
        e = ``random.randint(2**32)``.
        """
        random = self.random
        seed = _fresh_seed(random)
        untouched = self._left is not None and _same_state(random.get_state(legacy=False), self._left)
        drawn = int(random.randint(2**32, dtype=np.int64))
        self._left = random.get_state(legacy=False)
        if seed is not None:
            return np.random.default_rng(seed)
        if untouched:
            return self.task.rngs[0]
        return np.random.default_rng(drawn)

    def _check(self, physics: Physics) -> AxisTask:
        if physics is not self.physics:
            raise ValueError("QuadFaultTask flies the Physics it built (task.physics): give the Environment that one")
        return self.task

    def initialize_episode(self, physics: Physics) -> None:
        """Start an episode with the generator that the state of :attr:`random` gives (module docstring, Seeding)."""
        task = self._check(physics)
        task.rngs[0] = self._episode_generator()
        obs, _ = task.reset([0], [None])
        self._obs, self._reward, self._terminated = obs[0], 0.0, False

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        mode = self.task.action_mode
        name = "virtual_acceleration" if mode.name == "axis" else mode.name
        return specs.BoundedArray((mode.dim,), np.float64, -1.0, 1.0, name=name)

    def observation_spec(self, physics: Physics) -> collections.OrderedDict:
        space = self.task.observation_space
        return collections.OrderedDict(
            (name, specs.BoundedArray(space.low[cols].shape, np.float32, space.low[cols], space.high[cols], name=name))
            for name, cols in self._fields
        )

    def before_step(self, action, physics: Physics) -> None:
        task = self._check(physics)
        task.begin_step(task.check_actions(action))

    def after_step(self, physics: Physics) -> None:
        obs, reward, terminated, _, _ = self.task.end_step()
        self._obs, self._reward, self._terminated = obs[0], float(reward[0]), bool(terminated[0])

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        return collections.OrderedDict((name, self._obs[cols].copy()) for name, cols in self._fields)

    def get_reward(self, physics: Physics) -> float:
        return self._reward

    def get_termination(self, physics: Physics) -> float | None:
        return 0.0 if self._terminated else None


def _environment(task: QuadFaultTask, environment_kwargs: dict | None) -> control.Environment:
    n_sub_steps = round(task.task.agent_dt / task.physics.timestep())
    time_limit = task.task.episode_steps * task.task.agent_dt
    kwargs = {"time_limit": time_limit, "n_sub_steps": n_sub_steps, **(environment_kwargs or {})}
    return control.Environment(task.physics, task, **kwargs)


def yaw(random=None, environment_kwargs: dict | None = None, **env_kwargs) -> control.Environment:
    """The paper's task: the agent drives yaw (psi) to a random set-point while PID holds z, phi and theta."""
    return _environment(QuadFaultTask(random=random, **{"axis": "psi", **env_kwargs}), environment_kwargs)


def roll(random=None, environment_kwargs: dict | None = None, **env_kwargs) -> control.Environment:
    """Roll (phi) to a random set-point in [-0.3, 0.3] rad."""
    return _environment(QuadFaultTask(random=random, **{"axis": "phi", **env_kwargs}), environment_kwargs)


def pitch(random=None, environment_kwargs: dict | None = None, **env_kwargs) -> control.Environment:
    """Pitch (theta) to a random set-point in [-0.3, 0.3] rad."""
    return _environment(QuadFaultTask(random=random, **{"axis": "theta", **env_kwargs}), environment_kwargs)


def hover(random=None, environment_kwargs: dict | None = None, **env_kwargs) -> control.Environment:
    """Hold the hover height (1 m) through the thrust channel (axis z), attitude held by PID."""
    kwargs = {"axis": "z", "setpoint_range": (HOVER_HEIGHT, HOVER_HEIGHT), **env_kwargs}
    return _environment(QuadFaultTask(random=random, **kwargs), environment_kwargs)


def fault_recovery(random=None, environment_kwargs: dict | None = None, **env_kwargs) -> control.Environment:
    """Yaw with an actuator fault drawn per episode (:class:`~quadsim.faults.sampling.FaultDistribution`: every
    episode has one to two bias/gain faults, onset in 10-50 s), observer and FTC on."""
    kwargs = {"axis": "psi", "faults": FaultDistribution(probability=1.0, onset=(10.0, 50.0)), **env_kwargs}
    return _environment(QuadFaultTask(random=random, **kwargs), environment_kwargs)


#: The domain's tasks by name.
SUITE = {"yaw": yaw, "roll": roll, "pitch": pitch, "hover": hover, "fault_recovery": fault_recovery}
