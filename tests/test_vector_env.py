"""The native vector QuadFault-v0 (Gymnasium) and the SB3 VecEnv over the same batch."""

from __future__ import annotations

import tracemalloc

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnv

import quadsim  # noqa: F401  registers the env
from quadsim.envs.quad_fault_vector import QuadFaultVectorEnv
from quadsim.envs.sb3_vec_env import QuadFaultVecEnv
from quadsim.faults.sampling import FaultDistribution

KWARGS = {
    "faults": FaultDistribution(probability=1.0, onset=(0.2, 0.8)),
    "sensor_noise_std": (0.01, 0.002, 0.002, 0.004),
    "wind": {"kind": "dryden", "wind_speed_6m": 3.0, "altitude": 5.0},
    "episode_steps": 6,
}


def make_vec(n: int, **kwargs) -> QuadFaultVectorEnv:
    env = gym.make_vec("quadsim:QuadFault-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(env, QuadFaultVectorEnv) and isinstance(env, gym.vector.VectorEnv)
    return env


def test_env_k_of_the_vector_env_is_the_single_env_with_seed_plus_k():
    """Faults drawn per episode, sensor noise and Dryden wind: env k of 5, seeded s, flies as the single env
    seeded s + k, step for step and through the episode end (its final_obs is the single env's last obs)."""
    n, seed, k = 5, 11, 3
    vec = make_vec(n, autoreset_mode="SameStep", **KWARGS)
    single = gym.make("quadsim:QuadFault-v0", **KWARGS)
    obs_v, info_v = vec.reset(seed=seed)
    obs_s, info_s = single.reset(seed=seed + k)
    np.testing.assert_array_equal(obs_v[k], obs_s)
    assert info_v["setpoint"][k] == info_s["setpoint"] and info_v["_setpoint"].all()
    actions = np.random.default_rng(0).uniform(-1, 1, (KWARGS["episode_steps"], n, 1)).astype(np.float32)
    for step, a in enumerate(actions, start=1):
        obs_v, rew_v, term_v, trunc_v, info_v = vec.step(a)
        obs_s, rew_s, term_s, trunc_s, info_s = single.step(a[k])
        assert rew_v[k] == rew_s and term_v[k] == term_s and trunc_v[k] == trunc_s
        step_info = info_v["final_info"] if term_s or trunc_s else info_v  # SAME_STEP: an ended env's step info
        for key in ("f_actuator", "f_sensor"):
            np.testing.assert_array_equal(step_info[key][k], info_s[key])
        if step < len(actions):
            np.testing.assert_array_equal(obs_v[k], obs_s)
    assert trunc_v.all() and info_v["_final_obs"].all()  # every env truncated in the same step
    np.testing.assert_array_equal(info_v["final_obs"][k], obs_s)  # autoreset: SAME_STEP
    assert info_v["final_info"]["_termination"][k] and info_v["final_info"]["termination"][k] is None
    assert not np.array_equal(obs_v[k], obs_s)  # the returned observation is the next episode's first
    assert vec.metadata["autoreset_mode"] is gym.vector.AutoresetMode.SAME_STEP
    vec.close()


def test_partial_reset_and_spaces():
    vec = make_vec(3, episode_steps=4)
    obs, _ = vec.reset(seed=0)
    assert vec.observation_space.shape == (3, 3) and vec.action_space.shape == (3, 1)
    assert vec.single_observation_space.contains(obs[0])
    vec.step(np.zeros((3, 1), dtype=np.float32))
    before = obs.copy()
    mask = np.array([False, True, False])
    obs2, info = vec.reset(options={"reset_mask": mask})
    assert info["_setpoint"].tolist() == mask.tolist()
    assert obs2[1, 2] == 0.0 and not np.array_equal(obs2[0], before[0])  # env 0 kept its episode
    with pytest.raises(ValueError, match=r"action must have shape \(3, 1\)"):
        vec.step(np.zeros((2, 1)))
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.full((3, 1), np.nan))


def test_256_envs_step_through_episode_ends_without_leaks():
    """256 envs, 3-step episodes with faults redrawn each episode, the default (NEXT_STEP) autoreset: 90 steps
    (22 autoresets each) keep every observation finite and inside the space, and the traced Python memory does not
    grow with the resets."""
    vec = make_vec(256, faults=FaultDistribution(probability=1.0, onset=(0.0, 0.2)), episode_steps=3)
    vec.reset(seed=0)
    actions = np.zeros((256, 1), dtype=np.float32)
    for _ in range(30):
        vec.step(actions)
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    ends = 0
    for _ in range(60):
        obs, reward, terminated, truncated, _ = vec.step(actions)
        ends += int((terminated | truncated).sum())
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        assert vec.observation_space.contains(obs)
    grown, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert ends == 256 * 15  # NEXT_STEP: 4-step cycles, the 4th resets
    assert grown - base < 2_000_000, grown - base  # bytes; one step's arrays and a fault bank are ~100 kB


def test_sb3_vec_env_matches_the_gymnasium_vector_env_and_trains():
    from quadsim.agents.ddpg import DDPG

    n = 4
    sb3 = QuadFaultVecEnv(n, **KWARGS)
    assert isinstance(sb3, VecEnv) and sb3.num_envs == n
    sb3.seed(7)
    vec = make_vec(n, autoreset_mode="SameStep", **KWARGS)  # SB3's autoreset is SAME_STEP's
    obs_v, _ = vec.reset(seed=7)
    np.testing.assert_array_equal(sb3.reset(), obs_v)
    actions = np.random.default_rng(1).uniform(-1, 1, (KWARGS["episode_steps"], n, 1)).astype(np.float32)
    for a in actions:
        obs_s, rew_s, done_s, infos = sb3.step(a)
        obs_v, rew_v, term_v, trunc_v, info_v = vec.step(a)
        np.testing.assert_array_equal(obs_s, obs_v)
        np.testing.assert_array_equal(rew_s, rew_v.astype(np.float32))
        np.testing.assert_array_equal(done_s, term_v | trunc_v)
    assert all(i["TimeLimit.truncated"] for i in infos)
    np.testing.assert_array_equal(np.stack([i["terminal_observation"] for i in infos]), np.stack(info_v["final_obs"]))
    model = DDPG("MlpPolicy", QuadFaultVecEnv(8, reward="dense", episode_steps=20), learning_starts=40, seed=0)
    model.learn(200)
    assert model.num_timesteps >= 200


def test_an_env_that_crashes_mid_step_reports_its_last_flown_period():
    """Thrust faults drawn per episode (half the envs lose 90-95 % of their thrust early): the envs that crash in
    the middle of an agent step report the observation, termination and faults of their last flown period,
    exactly as the single env with the same seed, while the others fly on."""
    kwargs = {
        "faults": FaultDistribution(channels=("T",), probability=0.5, max_faults=1, alpha=(0.05, 0.1),
                                    beta_fraction=0.0, onset=(0.05, 0.35)),
        "observer": False, "ftc": False, "episode_steps": 12,
    }  # fmt: skip
    n, seed = 6, 3
    vec = make_vec(n, autoreset_mode="SameStep", **kwargs)
    vec.reset(seed=seed)
    singles = [gym.make("quadsim:QuadFault-v0", **kwargs) for _ in range(n)]
    for k, env in enumerate(singles):
        env.reset(seed=seed + k)
    alive = np.ones(n, dtype=bool)
    crashed = 0
    for _ in range(kwargs["episode_steps"]):
        obs_v, _, term_v, trunc_v, info_v = vec.step(np.zeros((n, 1), dtype=np.float32))
        for k in np.nonzero(alive)[0]:
            obs_s, _, term_s, trunc_s, info_s = singles[k].step(np.zeros(1, dtype=np.float32))
            assert term_v[k] == term_s and trunc_v[k] == trunc_s
            if trunc_s:
                np.testing.assert_array_equal(info_v["final_obs"][k], obs_s)
            elif term_s:
                alive[k] = False
                crashed += 1
                np.testing.assert_array_equal(info_v["final_obs"][k], obs_s)
                assert info_v["final_info"]["termination"][k] == info_s["termination"]
                np.testing.assert_array_equal(info_v["final_info"]["f_actuator"][k], info_s["f_actuator"])
            else:
                np.testing.assert_array_equal(obs_v[k], obs_s)
    assert 0 < crashed < n  # some crashed, some flew on


def test_seed_lists_reset_info_of_autoreset_envs_and_shared_wind_models():
    vec = make_vec(3, autoreset_mode="SameStep", faults=FaultDistribution(probability=1.0, onset=(0.0, 0.1)),
                   episode_steps=2)  # fmt: skip
    obs, _ = vec.reset(seed=[5, None, 7])  # a seed per env (None: that env's generator goes on)
    single = gym.make("quadsim:QuadFault-v0", faults=FaultDistribution(probability=1.0, onset=(0.0, 0.1)))
    np.testing.assert_array_equal(obs[2], single.reset(seed=7)[0])
    vec.step(np.zeros((3, 1), dtype=np.float32))
    _, _, _, truncated, info = vec.step(np.zeros((3, 1), dtype=np.float32))
    assert truncated.all()
    # as SyncVectorEnv (SAME_STEP): the reset info at the top level (no env has the step's keys there), the
    # finished step's in final_info
    assert "error" not in info and "_error" not in info and info["final_info"]["_error"].all()
    assert info["_faults"].all() and all(name == "random" for name in info["faults"])
    assert not np.array_equal(info["setpoint"], info["final_info"]["setpoint"])
    from quadsim.disturbances import ConstantWind
    from quadsim.simulation import SimulationConfig, simulate_batch

    wind = ConstantWind(velocity=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"configs\[1\]\.wind is the same object as configs\[0\]\.wind"):
        simulate_batch([SimulationConfig(duration=0.1, wind=wind), SimulationConfig(duration=0.1, wind=wind)])
    with pytest.raises(ValueError, match=r"options\['setpoint'\] must be a finite number"):
        single.reset(options={"setpoint": float("nan")})
