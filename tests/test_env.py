"""QuadFault-v0: registration, the Gymnasium and SB3 checkers, spaces, determinism, faults, bad actions, rendering."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import quadsim  # noqa: F401  registers the env
from quadsim.envs.quad_fault import QuadFaultEnv
from quadsim.faults.sampling import FaultDistribution


def make(**kwargs) -> QuadFaultEnv:
    return gym.make("quadsim:QuadFault-v0", **kwargs).unwrapped


#: Warnings about a library's own future (a release deprecating its API), not about the env under check.
LIBRARY_FUTURE = (DeprecationWarning, PendingDeprecationWarning, FutureWarning)


def complaints(caught: list[warnings.WarningMessage]) -> list[str]:
    """What the checkers (or the env) warned about the env: every warning but a library's deprecation notices,
    which a new release of Gymnasium, SB3 or their dependencies may add inside its own code."""
    return [f"{w.category.__name__}: {w.message}" for w in caught if not issubclass(w.category, LIBRARY_FUTURE)]


@pytest.mark.parametrize("axis", ["psi", "phi", "theta", "z"])
def test_checkers_pass_without_warnings(axis):
    # "human" needs a display, which CI has not: the declared-modes pass is skipped, rgb_array is checked below.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = make(axis=axis, faults="paper-1", episode_steps=20)
        check_env(env, skip_render_check=True)
        sb3_check_env(env)
    assert complaints(caught) == []


def test_rgb_array_rendering():
    env = make(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    env_render_passive_checker(env)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()


def test_make_vec_and_paper_defaults():
    envs = gym.make_vec("quadsim:QuadFault-v0", num_envs=2, vectorization_mode="sync", episode_steps=5)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 3)
    obs, reward, *_ = envs.step(np.zeros((2, 1), dtype=np.float32))
    assert obs.shape == (2, 3) and set(np.unique(reward)) <= {1.0, 10.0}
    envs.close()
    env = make()
    assert env.axis == "psi" and env.agent_dt == 0.1 and env.episode_steps == 1000 and env.reward_mode == "paper"


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, reward, _terminated, _truncated, _info = env.step(a)
        out.append(np.r_[obs, reward])
    return np.concatenate(out)


def test_same_seed_same_rollout():
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 1)).astype(np.float32)
    kwargs = {
        "faults": FaultDistribution(probability=1.0, onset=(0.5, 2.0)),
        "sensor_noise_std": (0.01, 0.002, 0.002, 0.004),
    }
    a = _rollout(make(**kwargs), 7, actions)
    b = _rollout(make(**kwargs), 7, actions)
    c = _rollout(make(**kwargs), 8, actions)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_observation_reward_and_info():
    env = make(episode_steps=3)
    obs, info = env.reset(seed=0, options={"setpoint": 0.3})
    np.testing.assert_allclose(obs, [0.0, 0.3, 0.0], atol=1e-6)
    obs, reward, _terminated, truncated, info = env.step(np.array([1.0], dtype=np.float32))
    assert reward == 1.0 and not info["in_tolerance"]
    assert obs[0] > 0 and obs[1] == pytest.approx(0.3 - obs[0], abs=1e-6)
    assert obs[2] == pytest.approx(obs[1] * 0.1, rel=1e-5)  # integral of e over one agent step
    assert set(info) >= {"error", "reward_terms", "termination", "f_actuator", "f_sensor", "f_hat", "action_clipped"}
    env.step(np.array([0.0], dtype=np.float32))
    *_, truncated, _ = env.step(np.array([0.0], dtype=np.float32))
    assert truncated


def test_agent_reaches_the_tolerance_reward():
    """A proportional-derivative policy on the observation earns the 10-point reward once it settles."""
    env = make(episode_steps=60)
    obs, _ = env.reset(seed=0, options={"setpoint": 0.5})
    rewards = []
    previous = obs[0]
    for _ in range(60):
        rate = (obs[0] - previous) / 0.1
        previous = obs[0]
        action = np.clip([(30 * obs[1] - 8 * rate) / env.action_scale], -1, 1).astype(np.float32)
        obs, reward, *_ = env.step(action)
        rewards.append(reward)
    assert rewards[-1] == 10.0 and abs(obs[1]) < 0.01


def test_actuator_faults_reach_info_and_ftc_estimates_them():
    env = make(faults="paper-2", episode_steps=1000)
    env.reset(seed=0, options={"setpoint": 0.0})
    for _ in range(560):  # 56 s: paper-2 faults on T at 50 s
        *_, info = env.step(np.array([0.0], dtype=np.float32))
    assert info["f_actuator"][0] != 0.0
    assert info["f_hat"]["T"] == pytest.approx(info["f_actuator"][0], rel=0.02)


@pytest.mark.parametrize(
    ("action", "message"),
    [(np.array([np.nan]), "action must be finite"), (np.array([0.1, 0.2]), r"action must have shape \(1,\)")],
)
def test_bad_actions_raise(action, message):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_out_of_range_action_is_clipped_and_reported():
    env = make()
    env.reset(seed=0)
    *_, info = env.step(np.array([3.0]))
    assert info["action_clipped"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"axis": "yaw"}, "axis must be one of"),
        ({"reward": "sparse"}, "reward must be one of"),
        ({"agent_dt": 0.015}, "must be a positive multiple of control_dt"),
        ({"control_dt": 0.0}, r"control_dt must be a finite number > 0 s"),
        ({"faults": 3}, "faults must be None, a preset name"),
        ({"faults": "paper-9"}, "allowed"),
        ({"setpoint_range": (1.0, 0.0)}, "setpoint_range must be finite"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make(**kwargs)


def test_crash_terminates_with_a_finite_observation():
    env = make(axis="z", setpoint_range=(0.5, 0.5))
    env.reset(seed=0)
    for _ in range(100):
        obs, _reward, terminated, _truncated, info = env.step(np.array([-1.0], dtype=np.float32))
        assert np.all(np.isfinite(obs))
        if terminated:
            break
    assert terminated and info["termination"].startswith("crash")
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.array([0.0], dtype=np.float32))


def test_wind_from_its_scenario_form_is_seeded_per_episode():
    kwargs = {"wind": {"kind": "dryden", "wind_speed_6m": 5.0, "altitude": 5.0}, "episode_steps": 20}
    actions = np.zeros((20, 1), dtype=np.float32)
    envs = [make(**kwargs), make(**kwargs), make(episode_steps=20)]
    for env in envs:
        _rollout(env, 3, actions)
    a, b, calm = (env.loop.plant.position for env in envs)
    np.testing.assert_array_equal(a, b)  # wind acts on the translation (the yaw observation does not see it)
    assert np.linalg.norm(a[:2] - calm[:2]) > 1e-3


def test_full_model_keyword_flies_the_12_state_observer():
    """sensors= and observer_model= select the full model in the env; it passes both checkers."""
    env = make(
        faults="paper-1", episode_steps=20, sensors=("z", "phi", "theta", "psi", "x", "y"), observer_model="full"
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
        sb3_check_env(env)
    assert complaints(caught) == []
    group = env.loop._groups[0]
    assert group.observer.design.system.plant.n == 12 and env.loop.width == 8
    obs, _ = env.reset(seed=0)
    obs, reward, *_ = env.step(np.array([0.0], dtype=np.float32))
    assert obs.shape == (3,) and np.isfinite(obs).all() and np.isfinite(reward)
    with pytest.raises(ValueError, match="needs the position fix"):
        make(observer_model="full")
