"""The dm_env suite's seeding follows dm_control's: an episode's randomness comes from the task's ``random`` at
``initialize_episode``, so replacing it (shimmy's ``reset(seed=s)``) or reseeding it gives the same episode for the
same seed, and a freshly seeded ``random`` gives QuadFault-v0's episode for that seed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from shimmy import DmControlCompatibilityV0

from quadsim import suite
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD

#: Sensor noise on all four outputs: its streams are seeded from the episode's generator, as the set-point is.
KWARGS = {"sensor_noise_std": DEFAULT_SENSOR_NOISE_STD, "episode_steps": 8}
ACTIONS = np.linspace(-1.0, 1.0, 5)


def _flat(observation) -> np.ndarray:
    return np.concatenate([observation[name] for name in ("measured", "error", "integral")])


def _dm_episode(env) -> np.ndarray:
    """The observations of one episode of a suite env under :data:`ACTIONS`, (steps + 1, 3)."""
    rows = [_flat(env.reset().observation)]
    rows += [_flat(env.step(np.array([a])).observation) for a in ACTIONS]
    return np.array(rows)


def _gym_episode(env, seed: int | None) -> np.ndarray:
    """The same from a Gymnasium env (QuadFault-v0 or the shimmy-wrapped suite) after ``reset(seed=seed)``."""
    obs, _ = env.reset(seed=seed)
    rows = [_flat(obs) if isinstance(obs, dict) else obs]
    for a in ACTIONS:
        obs = env.step(np.array([a], dtype=env.action_space.dtype))[0]
        rows.append(_flat(obs) if isinstance(obs, dict) else obs)
    return np.array(rows)


# check_env cannot try the other render modes of an env without a spec (it is not made by gymnasium.make)
@pytest.mark.filterwarnings("ignore:.*alternative render modes:UserWarning")
def test_shimmy_wrapped_suite_passes_gymnasiums_check_env():
    """gymnasium's check_env through shimmy: reset(seed=123) twice, and a step after each, give equal data;
    rendering checked in rgb_array mode (headless, the chase camera)."""
    env = DmControlCompatibilityV0(
        suite.load("quadfault", "yaw", task_kwargs=KWARGS),
        render_mode="rgb_array",
        render_kwargs={"height": 48, "width": 64, "camera_id": "chase"},
    )
    check_env(env)
    env.close()


def test_shimmy_seeds_give_quadfault_v0s_episodes():
    """reset(seed=s) through shimmy is QuadFault-v0's reset(seed=s), bit for bit, and so are the resets without a
    seed after it; the same seed again gives the same episodes, another seed other ones."""
    wrapped = DmControlCompatibilityV0(suite.load("quadfault", "yaw", task_kwargs=KWARGS))
    genv = gym.make("quadsim:QuadFault-v0", **KWARGS)
    episodes = {}
    for seed in (3, 11, 3):
        for follow in (seed, None):
            ours, theirs = _gym_episode(wrapped, follow), _gym_episode(genv, follow)
            np.testing.assert_array_equal(ours, theirs)
            episodes.setdefault((seed, follow is None), []).append(ours)
    np.testing.assert_array_equal(*episodes[3, False])
    np.testing.assert_array_equal(*episodes[3, True])
    assert not np.array_equal(episodes[3, False][0], episodes[11, False][0])
    assert not np.array_equal(episodes[3, False][0], episodes[3, True][0])
    genv.close()
    wrapped.close()


def test_reseeding_the_tasks_random_repeats_the_episode():
    """task.random.seed(s) before reset() (random=None at construction) gives QuadFault-v0's reset(seed=s)."""
    env = suite.load("quadfault", "yaw", task_kwargs={"random": None, **KWARGS})
    genv = gym.make("quadsim:QuadFault-v0", **KWARGS)
    for seed in (5, 5, 6):
        env.task.random.seed(seed)
        np.testing.assert_array_equal(_dm_episode(env), _gym_episode(genv, seed))
    genv.close()


def test_a_random_in_any_state_gives_one_episode_for_that_state():
    """Two tasks whose random is in the same state (not a fresh seeding: drawn from, or seeded from entropy) fly the
    same episodes, and the episodes after them with random untouched are the same again."""
    state = np.random.RandomState(2)
    state.randint(10)  # no longer a freshly seeded state
    first = suite.load("quadfault", "yaw", task_kwargs={"random": None, **KWARGS})
    second = suite.load("quadfault", "yaw", task_kwargs={"random": None, **KWARGS})
    for env in (first, second):
        env.task.random.set_state(state.get_state())
    a = [_dm_episode(first) for _ in range(2)]
    b = [_dm_episode(second) for _ in range(2)]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[0], a[1])
    unseeded = [suite.load("quadfault", "yaw", task_kwargs={"random": None, **KWARGS}) for _ in range(2)]
    assert not np.array_equal(*(_dm_episode(env) for env in unseeded))  # entropy: two different episodes
