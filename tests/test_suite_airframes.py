"""The dm_env suite flies any airframe: ``task_kwargs={"airframe": ...}`` gives QuadFault-v0's episodes with that
airframe, bit for bit, in the default (axis) action mode and in the rotors mode, whose action has one entry per
rotor; dm_env's own conformance tests pass on them."""

from __future__ import annotations

import unittest

import gymnasium as gym
import numpy as np
import pytest
from dm_env import StepType, test_utils
from test_suite import _observation

from quadsim import suite
from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD

#: Sensor noise on all four outputs (its streams are seeded from each episode's generator) over 3-s episodes.
KWARGS = {"sensor_noise_std": DEFAULT_SENSOR_NOISE_STD, "episode_steps": 30}


class TestCrazyflieRotorsConformsToDmEnv(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env.test_utils on a Crazyflie 2.x commanded rotor by rotor."""

    def make_object_under_test(self):
        kwargs = {"random": 0, "episode_steps": 5, "airframe": "crazyflie2x", "action": "rotors"}
        return suite.load("quadfault", "yaw", task_kwargs=kwargs)


class TestFireflyConformsToDmEnv(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env.test_utils on the Firefly hexacopter (motor lag, flywheel) in the paper's axis mode."""

    def make_object_under_test(self):
        return suite.load("quadfault", "hover", task_kwargs={"random": 1, "episode_steps": 5, "airframe": "firefly"})


def _actions(airframe: str, action: str, rng: np.random.Generator) -> np.ndarray:
    """An agent's float32 action: uniform in [-1, 1] on the axis, or a yaw torque (the rotors of one spin faster,
    the others slower) with a little noise per rotor, around hover, in the rotors mode."""
    if action == "axis":
        return rng.uniform(-1.0, 1.0, size=1).astype(np.float32)
    spins = np.asarray(Airframe.preset(airframe).spins, dtype=float)
    return (0.2 * rng.uniform(-1.0, 1.0) * spins + rng.uniform(-0.01, 0.01, size=spins.shape)).astype(np.float32)


@pytest.mark.parametrize("action", ["axis", "rotors"])
@pytest.mark.parametrize("airframe", ["crazyflie2x", "firefly"])
def test_same_seed_same_trajectory_as_quadfault_v0(airframe, action):
    """With random = s and airframe=, the suite's episodes are QuadFault-v0's (same airframe) after reset(seed=s)
    and the reset after it, bit for bit: observations, rewards, episode ends (and their discount), the vehicle's
    state and its motors' lagged thrusts."""
    kwargs = {"airframe": airframe, "action": action, **KWARGS}
    env = suite.load("quadfault", "yaw", task_kwargs={"random": 7, **kwargs})
    genv = gym.make("quadsim:QuadFault-v0", **kwargs)
    rotors = Airframe.preset(airframe).n_rotors
    spec = env.action_spec()
    assert spec.shape == ((rotors,) if action == "rotors" else (1,)) == genv.action_space.shape
    assert spec.name == ("rotors" if action == "rotors" else "virtual_acceleration")
    plant = genv.unwrapped.loop.plant
    rng = np.random.default_rng(0)
    for episode in range(2):
        timestep = env.reset()
        obs, _ = genv.reset(seed=7 if episode == 0 else None)
        assert timestep.step_type == StepType.FIRST
        np.testing.assert_array_equal(_observation(timestep), obs)
        steps = 0
        while True:
            action_row = _actions(airframe, action, rng)
            timestep = env.step(action_row.astype(np.float64))
            obs, reward, terminated, truncated, _ = genv.step(action_row)
            steps += 1
            np.testing.assert_array_equal(_observation(timestep), obs)
            assert timestep.reward == reward
            np.testing.assert_array_equal(env.physics.data.qpos, plant.qpos[0])
            np.testing.assert_array_equal(env.physics.data.qvel, plant.qvel[0])
            if plant.act is not None:  # the Firefly's motors: the exact lag of the batch's plant
                np.testing.assert_array_equal(env.physics.data.act[:rotors], plant.act[0, :rotors])
            assert timestep.last() == (terminated or truncated)
            if timestep.last():
                assert timestep.discount == (0.0 if terminated else 1.0)
                break
        assert steps >= 15  # the comparison covers most of each 30-step episode


def test_the_paper_airframe_flies_the_paper_quad_bit_for_bit():
    """airframe="paper" is the paper's plus quad with ideal motors: the same episode as without airframe=."""
    plain = suite.load("quadfault", "yaw", task_kwargs={"random": 3, **KWARGS})
    paper = suite.load("quadfault", "yaw", task_kwargs={"random": 3, "airframe": "paper", **KWARGS})
    plain.reset()
    paper.reset()
    for a in np.linspace(-1.0, 1.0, 10):
        np.testing.assert_array_equal(_observation(plain.step(np.array([a]))), _observation(paper.step(np.array([a]))))
    np.testing.assert_array_equal(plain.physics.data.qpos, paper.physics.data.qpos)


def test_bad_airframes_raise_the_envs_error():
    with pytest.raises(ValueError, match="QuadFaultEnv: airframe"):
        suite.load("quadfault", "yaw", task_kwargs={"airframe": "no-such-airframe"})
    both = {"airframe": "firefly", "params": QuadParams.preset("paper")}
    with pytest.raises(ValueError, match="not both"):
        suite.load("quadfault", "yaw", task_kwargs=both)
