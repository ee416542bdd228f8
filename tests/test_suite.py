"""The dm_env suite (quadsim.suite): dm_env's own conformance tests, the same trajectory as QuadFault-v0, episode
ends and errors."""

from __future__ import annotations

import unittest

import gymnasium as gym
import numpy as np
import pytest
from dm_env import StepType, test_utils

from quadsim import suite
from quadsim.faults import preset
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD


class TestYawConformsToDmEnv(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env.test_utils: reset, steps and action sequences give TimeSteps that conform to the specs."""

    def make_object_under_test(self):
        return suite.load("quadfault", "yaw", task_kwargs={"random": 0, "episode_steps": 5})


class TestFaultRecoveryConformsToDmEnv(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return suite.load("quadfault", "fault_recovery", task_kwargs={"random": 1, "episode_steps": 5})


def _observation(timestep) -> np.ndarray:
    return np.concatenate([timestep.observation[name] for name in ("measured", "error", "integral")])


#: paper-1's four actuator faults moved from 50 s to 1.5 s: inside the 3-s episodes the trajectory test compares.
FAULT_ONSET = 1.5


@pytest.mark.parametrize("task_name", ["yaw", "hover"])
def test_same_seed_same_trajectory_as_quadfault_v0(task_name):
    """With random = s the suite's episodes are QuadFault-v0's after reset(seed=s) and the resets after it, bit for
    bit: observations, rewards, episode ends and the vehicle's state, under paper-1's faults (from 1.5 s of each
    3-s episode) and sensor noise on all four outputs (the altitude filter on)."""
    shift = FAULT_ONSET - preset("paper-1").onsets[0]
    kwargs = {"sensor_noise_std": DEFAULT_SENSOR_NOISE_STD, "episode_steps": 30}
    env = suite.load(
        "quadfault", task_name, task_kwargs={"random": 7, "faults": preset("paper-1", time_shift=shift), **kwargs}
    )
    extra = {"axis": "z", "setpoint_range": (1.0, 1.0)} if task_name == "hover" else {}
    genv = gym.make("quadsim:QuadFault-v0", faults=preset("paper-1", time_shift=shift), **kwargs, **extra)
    rng = np.random.default_rng(0)
    steps = 0
    for episode in range(2):
        timestep = env.reset()
        obs, _ = genv.reset(seed=7 if episode == 0 else None)
        assert timestep.step_type == StepType.FIRST
        np.testing.assert_array_equal(_observation(timestep), obs)
        faulted = 0
        while True:
            action = rng.uniform(-1, 1, size=1).astype(np.float32)
            timestep = env.step(action.astype(np.float64))
            obs, reward, terminated, truncated, info = genv.step(action)
            steps += 1
            faulted += bool(np.any(info["f_actuator"]))
            np.testing.assert_array_equal(_observation(timestep), obs)
            assert timestep.reward == reward
            np.testing.assert_array_equal(env.physics.data.qpos, genv.unwrapped.loop.plant.qpos[0])
            np.testing.assert_array_equal(env.physics.data.qvel, genv.unwrapped.loop.plant.qvel[0])
            assert timestep.last() == (terminated or truncated)
            if timestep.last():
                assert timestep.discount == (0.0 if terminated else 1.0)
                break
        assert faulted == 15  # the faults act over the second half of the compared window
    assert steps == 60
    genv.close()


def test_a_crash_ends_the_episode_with_discount_zero():
    env = suite.load("quadfault", "hover", task_kwargs={"random": 0, "observer": False, "ftc": False})
    env.reset()
    for _ in range(100):
        timestep = env.step(np.array([-1.0]))  # full thrust down
        if timestep.last():
            break
    assert timestep.last() and timestep.discount == 0.0
    assert env.physics.termination.startswith("crash")
    assert np.all(np.isfinite(_observation(timestep)))
    assert env.reset().step_type == StepType.FIRST and env.physics.termination is None


def _flipped(data) -> None:
    data.qpos[3:7] = (0.0, 1.0, 0.0, 0.0)  # quaternion (w, x, y, z): rolled by pi, body z points down


def _far(data) -> None:
    data.qpos[0] += 60.0  # 60 m from the start in x, beyond the 50-m fly-away limit


def _nan_velocity(data) -> None:
    data.qvel[0] = np.nan


@pytest.mark.parametrize(
    ("make_state", "reason"),
    [(_flipped, "flip"), (_far, "fly-away"), (_nan_velocity, "non-finite state")],
    ids=["flip", "fly-away", "non-finite"],
)
def test_flip_fly_away_and_non_finite_end_the_episode_with_discount_zero(make_state, reason):
    """The documented episode ends besides a crash: the vehicle's state set to it after a reset, the next step is
    the last, with discount 0 and env.physics.termination naming why; the next reset starts a new episode."""
    env = suite.load("quadfault", "yaw", task_kwargs={"random": 0})
    env.reset()
    assert env.step(np.zeros(1)).step_type == StepType.MID and env.physics.termination is None
    make_state(env.physics.data)
    timestep = env.step(np.zeros(1))
    assert timestep.step_type == StepType.LAST and timestep.discount == 0.0
    assert env.physics.termination.startswith(reason)
    assert env.reset().step_type == StepType.FIRST and env.physics.termination is None
    assert env.step(np.zeros(1)).step_type == StepType.MID


def test_time_limit_and_control_timestep():
    env = suite.load("quadfault", "roll", task_kwargs={"random": 3, "episode_steps": 4})
    assert env.control_timestep() == pytest.approx(0.1)
    env.reset()
    kinds = [env.step(np.zeros(1)).step_type for _ in range(4)]
    assert kinds == [StepType.MID] * 3 + [StepType.LAST]
    assert env.physics.data.time == pytest.approx(0.4)


def test_specs_are_named_and_bounded():
    env = suite.load("quadfault", "pitch", task_kwargs={"random": 0})
    action = env.action_spec()
    assert action.shape == (1,) and action.minimum == -1.0 and action.maximum == 1.0
    spec = env.observation_spec()
    assert list(spec) == ["measured", "error", "integral"]
    assert float(spec["measured"].maximum[0]) == pytest.approx(np.pi)


def test_every_task_loads_and_steps():
    for domain, task in suite.ALL_TASKS:
        env = suite.load(domain, task, task_kwargs={"random": 0, "episode_steps": 2})
        env.reset()
        assert env.step(np.zeros(1)).step_type == StepType.MID


def test_bad_names_and_keywords_raise_naming_them():
    with pytest.raises(ValueError, match="domain_name must be one of"):
        suite.load("cartpole", "yaw")
    with pytest.raises(ValueError, match="task_name of 'quadfault' must be one of"):
        suite.load("quadfault", "swingup")
    with pytest.raises(ValueError, match="episode_steps"):
        suite.load("quadfault", "yaw", task_kwargs={"episode_steps": 0})
    env = suite.load("quadfault", "yaw", task_kwargs={"random": 0})
    env.reset()
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([np.nan]))


def test_physics_renders_headless():
    env = suite.load("quadfault", "yaw", task_kwargs={"random": 0})
    env.reset()
    env.step(np.zeros(1))
    pixels = env.physics.render(height=48, width=64, camera_id="chase")
    assert pixels.shape == (48, 64, 3) and pixels.std() > 0
