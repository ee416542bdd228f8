"""The autoreset modes of the native vector QuadFault-v0: each as Gymnasium's SyncVectorEnv has it, Gymnasium's vector
wrappers and its NEXT_STEP training loop on the default mode, the live Rerun wrapper in every mode."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import rerun as rr
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import vector as vw

import quadsim  # noqa: F401  registers the env
from quadsim.envs.live_rerun import RerunLiveVector
from quadsim.envs.quad_fault_vector import QuadFaultVectorEnv
from quadsim.faults.sampling import FaultDistribution

from rerun_checks import read_rows

ID = "quadsim:QuadFault-v0"
MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)
SCENARIOS = {
    # faults drawn per episode, sensor noise, Dryden wind: every env truncates at each 4th step
    "noise_wind": {
        "faults": FaultDistribution(probability=1.0, onset=(0.1, 0.3)),
        "sensor_noise_std": (0.01, 0.002, 0.002, 0.004),
        "wind": {"kind": "dryden", "wind_speed_6m": 3.0, "altitude": 5.0},
        "episode_steps": 4,
    },
    # some envs lose 90-95 % of their thrust early and crash mid-episode, the others truncate at their 8th step
    "crashes": {
        "faults": FaultDistribution(channels=("T",), probability=0.5, max_faults=1, alpha=(0.05, 0.1),
                                    beta_fraction=0.0, onset=(0.05, 0.2)),
        "observer": False, "ftc": False, "episode_steps": 8,
    },
}  # fmt: skip
#: The single env's info values compared under their masks (f_hat is a dict per env there, an array here; error is
#: None or a float there, NaN or a float here).
COMPARED = ("setpoint", "faults", "termination", "is_success", "in_tolerance", "t", "f_actuator", "f_sensor",
            "tracking", "saturated_periods")  # fmt: skip


def native(n: int, **kwargs) -> QuadFaultVectorEnv:
    env = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(env, QuadFaultVectorEnv)
    return env


def sync(n: int, mode: AutoresetMode = AutoresetMode.NEXT_STEP, **kwargs) -> gym.vector.SyncVectorEnv:
    return gym.make_vec(ID, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kwargs)


def assert_same_info(expected: dict, got: dict, where: str) -> None:
    """Same keys and masks as the SyncVectorEnv's info (recursively), the same values under the masks."""
    assert sorted(got) == sorted(expected), f"{where}: keys {sorted(set(got) ^ set(expected))}"
    for key, value in expected.items():
        if key.startswith("_"):
            np.testing.assert_array_equal(got[key], value, err_msg=f"{where}: mask {key}")
        elif isinstance(value, dict) and isinstance(got[key], dict):
            assert_same_info(value, got[key], f"{where}[{key}]")
        elif key == "final_obs":
            for i in np.nonzero(expected["_final_obs"])[0]:
                np.testing.assert_array_equal(got[key][i], value[i], err_msg=f"{where}: final_obs[{i}]")
        elif key in COMPARED:
            for i in np.nonzero(expected[f"_{key}"])[0]:
                np.testing.assert_array_equal(got[key][i], value[i], err_msg=f"{where}: {key}[{i}]")


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_every_mode_matches_sync_vector_env_step_for_step(mode, scenario):
    """The native env and Gymnasium's SyncVectorEnv of single envs (env k seeded s + k), same seeds and random
    actions, through several episode ends (time limits and mid-episode crashes): the same observations, rewards,
    terminations, truncations and info keys, masks and values, in each autoreset mode; DISABLED resets the ended
    envs by reset_mask as its user must."""
    kwargs = SCENARIOS[scenario]
    n, steps = 5, 24
    vec, ref = native(n, autoreset_mode=mode, **kwargs), sync(n, mode, **kwargs)
    assert vec.metadata["autoreset_mode"] is ref.metadata["autoreset_mode"] is mode
    obs_v, info_v = vec.reset(seed=4)
    obs_r, info_r = ref.reset(seed=4)
    np.testing.assert_array_equal(obs_v, obs_r)
    assert_same_info(info_r, info_v, "reset")
    actions = np.random.default_rng(2).uniform(-1, 1, (steps, n, 1)).astype(np.float32)
    ends, crashes = 0, 0
    for t, a in enumerate(actions):
        out_v, out_r = vec.step(a), ref.step(a)
        for name, x_v, x_r in zip(("obs", "reward", "terminated", "truncated"), out_v[:4], out_r[:4], strict=True):
            np.testing.assert_array_equal(x_v, x_r, err_msg=f"step {t}: {name}")
            assert x_v.dtype == x_r.dtype and x_v.shape == x_r.shape, name
        assert_same_info(out_r[4], out_v[4], f"step {t}")
        done = out_r[2] | out_r[3]
        ends, crashes = ends + int(done.sum()), crashes + int(out_r[2].sum())
        if mode is AutoresetMode.DISABLED and done.any():
            obs_v, info_v = vec.reset(options={"reset_mask": done.copy()})
            obs_r, info_r = ref.reset(options={"reset_mask": done.copy()})
            np.testing.assert_array_equal(obs_v, obs_r)
            assert_same_info(info_r, info_v, f"reset after step {t}")
    assert ends >= 2 * n  # several episode ends of every env
    assert (crashes > 0) == (scenario == "crashes")


def test_disabled_mode_refuses_to_step_an_ended_env():
    vec = native(3, autoreset_mode="Disabled", episode_steps=2)
    vec.reset(seed=0)
    zeros = np.zeros((3, 1), dtype=np.float32)
    vec.step(zeros)
    _, _, _, truncated, info = vec.step(zeros)
    assert truncated.all() and "final_obs" not in info
    with pytest.raises(RuntimeError, match=r"envs \[0, 1, 2\] ended and autoreset_mode is DISABLED.*reset_mask"):
        vec.step(zeros)
    vec.reset(options={"reset_mask": np.array([True, False, True])})
    with pytest.raises(RuntimeError, match=r"envs \[1\] ended"):
        vec.step(zeros)
    vec.reset(options={"reset_mask": np.array([False, True, False])})
    assert not any(vec.step(zeros)[3])


def test_the_mode_is_a_keyword_declared_per_instance_and_checked():
    default = native(2, episode_steps=3)
    assert default.metadata["autoreset_mode"] is default.autoreset_mode is AutoresetMode.NEXT_STEP
    for value, mode in (("SameStep", AutoresetMode.SAME_STEP), (AutoresetMode.DISABLED, AutoresetMode.DISABLED),
                        ("NextStep", AutoresetMode.NEXT_STEP)):  # fmt: skip
        assert native(2, autoreset_mode=value).metadata["autoreset_mode"] is mode
    assert default.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP  # another instance's mode is its own
    for bad in ("same_step", "NEXT_STEP", None, 1):
        with pytest.raises(ValueError, match=r"autoreset_mode must be one of .*'NextStep'.*'SameStep'.*'Disabled'"):
            native(2, autoreset_mode=bad)


def test_next_step_resets_ended_envs_on_the_next_step_and_ignores_their_action():
    """NEXT_STEP: the ending step returns the episode's last observation; the next one the reset observation with
    reward 0 and no flags, whatever the action, and the reset info; then the new episode runs as a fresh one."""
    kwargs = {"episode_steps": 3}
    vec = native(2, **kwargs)
    vec.reset(seed=1)
    for _ in range(3):
        obs, reward, terminated, truncated, info = vec.step(np.full((2, 1), 0.5, dtype=np.float32))
    assert truncated.all() and "final_obs" not in info and info["_termination"].all()
    assert obs[:, 2].any()  # the episode's last observation: its error integral is not the reset's 0
    reset_obs = []
    for action in (-1.0, 1.0):  # the action of a resetting env is ignored
        other = native(2, **kwargs)
        other.reset(seed=1)
        for _ in range(3):
            other.step(np.full((2, 1), 0.5, dtype=np.float32))
        obs, reward, terminated, truncated, info = other.step(np.full((2, 1), action, dtype=np.float32))
        assert not terminated.any() and not truncated.any() and np.all(reward == 0.0)
        assert np.all(obs[:, 2] == 0.0) and info["_faults"].all() and "error" not in info
        reset_obs.append(obs)
    np.testing.assert_array_equal(reset_obs[0], reset_obs[1])
    single = gym.make(ID, **kwargs)
    single.reset(seed=2)
    for _ in range(3):
        single.step(np.array([0.5], dtype=np.float32))
    np.testing.assert_array_equal(reset_obs[0][1], single.reset()[0])  # env 1 = the single env seeded 1 + 1


def test_a_partial_reset_cancels_the_pending_next_step_reset_as_in_sync_vector_env():
    kwargs = {"episode_steps": 2}
    vec, ref = native(3, **kwargs), sync(3, **kwargs)
    zeros = np.zeros((3, 1), dtype=np.float32)
    for env in (vec, ref):
        env.reset(seed=6)
        env.step(zeros)
        env.step(zeros)  # every env truncates
    mask = np.array([True, False, True])
    out_v, out_r = vec.reset(options={"reset_mask": mask.copy()}), ref.reset(options={"reset_mask": mask.copy()})
    np.testing.assert_array_equal(out_v[0], out_r[0])
    assert_same_info(out_r[1], out_v[1], "reset")
    out_v, out_r = vec.step(np.full((3, 1), 0.7, dtype=np.float32)), ref.step(np.full((3, 1), 0.7, dtype=np.float32))
    for x_v, x_r in zip(out_v[:4], out_r[:4], strict=True):
        np.testing.assert_array_equal(x_v, x_r)
    assert_same_info(out_r[4], out_v[4], "step")
    assert out_v[1][1] == 0.0 and out_v[1][0] != 0.0  # env 1 reset by this step, envs 0 and 2 stepped


WRAPPERS = {
    "NormalizeObservation": lambda env: vw.NormalizeObservation(env),
    "FlattenObservation": lambda env: vw.FlattenObservation(env),
    "TransformObservation": lambda env: vw.TransformObservation(env, lambda obs: 2.0 * obs),
    "ClipAction": lambda env: vw.ClipAction(env),
    "RescaleAction": lambda env: vw.RescaleAction(env, min_action=np.float32(0.0), max_action=np.float32(4.0)),
    "RecordEpisodeStatistics": lambda env: vw.RecordEpisodeStatistics(env),
    "NormalizeReward": lambda env: vw.NormalizeReward(env, gamma=0.9),
}
#: The actions each wrapper is fed (ClipAction: beyond [-1, 1]; RescaleAction: in its [0, 4]).
ACTION_RANGE = {"ClipAction": (-3.0, 3.0), "RescaleAction": (0.0, 4.0)}


@pytest.mark.parametrize("name", sorted(WRAPPERS))
def test_gymnasium_vector_wrappers_on_the_default_mode(name):
    """Each of Gymnasium's vector wrappers wraps the native env as it is made (NEXT_STEP), resets, steps through
    episode ends with finite values, and gives what it gives over Gymnasium's SyncVectorEnv of the same envs."""
    kwargs = {"reward": "dense", "faults": "paper-1", "episode_steps": 5}
    n, steps = 3, 16
    wrap = WRAPPERS[name]
    vec, ref = wrap(native(n, **kwargs)), wrap(sync(n, **kwargs))
    obs_v, _ = vec.reset(seed=9)
    obs_r, _ = ref.reset(seed=9)
    np.testing.assert_allclose(obs_v, obs_r, rtol=1e-6)
    low, high = ACTION_RANGE.get(name, (-1.0, 1.0))
    actions = np.random.default_rng(5).uniform(low, high, (steps, n, 1)).astype(np.float32)
    ends = 0
    for t, a in enumerate(actions):
        obs_v, rew_v, term_v, trunc_v, info_v = vec.step(a)
        obs_r, rew_r, term_r, trunc_r, info_r = ref.step(a)
        assert np.all(np.isfinite(obs_v)) and np.all(np.isfinite(rew_v))
        np.testing.assert_allclose(obs_v, obs_r, rtol=1e-6, err_msg=f"step {t}")
        np.testing.assert_allclose(rew_v, rew_r, rtol=1e-6, err_msg=f"step {t}")
        np.testing.assert_array_equal(term_v | trunc_v, term_r | trunc_r)
        ends += int((term_v | trunc_v).sum())
        if name == "RecordEpisodeStatistics" and (term_v | trunc_v).any():
            np.testing.assert_array_equal(info_v["_episode"], info_r["_episode"])
            np.testing.assert_array_equal(info_v["episode"]["l"], info_r["episode"]["l"])
            np.testing.assert_allclose(info_v["episode"]["r"], info_r["episode"]["r"], rtol=1e-9)
            assert np.all(info_v["episode"]["l"][info_v["_episode"]] == kwargs["episode_steps"])
    assert ends == 2 * n  # steps 5 and 11 end every env (6 and 12 reset them)


def test_next_step_training_loop_as_gymnasium_documents_it():
    """The replay-buffer loop of Gymnasium's autoreset docs (skip the transition after an end, ``autoreset =
    np.logical_or(terminated, truncated)``) collects exactly the transitions of the single envs seeded s + k, each
    episode's steps and nothing across an episode boundary."""
    kwargs = {"faults": FaultDistribution(probability=1.0, onset=(0.1, 0.3)), "episode_steps": 4}
    n, steps, seed = 3, 14, 21
    policy = np.random.default_rng(8)
    envs = native(n, **kwargs)
    replay_buffer = []
    obs, _ = envs.reset(seed=seed)
    autoreset = np.zeros(envs.num_envs, dtype=bool)
    for _ in range(steps):
        actions = policy.uniform(-1, 1, (n, 1)).astype(np.float32)
        next_obs, rewards, terminations, truncations, _infos = envs.step(actions)
        for j in range(envs.num_envs):
            if not autoreset[j]:
                replay_buffer.append((j, obs[j], actions[j], rewards[j], terminations[j], truncations[j], next_obs[j]))
        obs = next_obs
        autoreset = np.logical_or(terminations, truncations)
    policy = np.random.default_rng(8)  # the same actions, to the single envs
    singles = [gym.make(ID, **kwargs) for _ in range(n)]
    obs = [env.reset(seed=seed + k)[0] for k, env in enumerate(singles)]
    expected, restart = [], [False] * n
    for _ in range(steps):
        actions = policy.uniform(-1, 1, (n, 1)).astype(np.float32)
        for j, env in enumerate(singles):
            if restart[j]:
                obs[j], _ = env.reset()
                restart[j] = False
                continue
            next_obs, reward, terminated, truncated, _ = env.step(actions[j])
            expected.append((j, obs[j], actions[j], reward, terminated, truncated, next_obs))
            obs[j], restart[j] = next_obs, terminated or truncated
    assert len(replay_buffer) == len(expected) == n * (steps - steps // (kwargs["episode_steps"] + 1))
    for got, want in zip(replay_buffer, expected, strict=True):
        assert got[0] == want[0] and (got[3], got[4], got[5]) == (want[3], want[4], want[5])
        for x, y in zip(got[1:3] + got[6:], want[1:3] + want[6:], strict=True):
            np.testing.assert_array_equal(x, y)


@pytest.fixture
def rerun_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))


def _events(path: Path, entity: str) -> int:
    """The number of text events logged on ``entity`` (read back by the shared public-reader helper)."""
    return len(read_rows(path, entity, rr.TextLog.descriptor_text())[0])


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_live_rerun_logs_each_start_and_end_once_in_every_mode(mode, tmp_path, rerun_home):
    """RerunLiveVector over the native env, 6-step episodes of which some crash early (95 % thrust loss drawn per
    episode), 12 steps: every episode's start and end is one event, whichever mode resets the envs."""
    kwargs = {"episode_steps": 6, "faults": FaultDistribution(channels=("T",), probability=0.5, max_faults=1,
                                                               alpha=(0.05, 0.05), beta_fraction=0.0, onset=(0.0, 0.0)),
              "observer": False, "ftc": False}  # fmt: skip
    live = RerunLiveVector(native(2, autoreset_mode=mode, **kwargs), path=tmp_path / "vec.rrd", flush_every=3)
    live.reset(seed=0)
    starts, ends, crashes = np.ones(2, dtype=int), np.zeros(2, dtype=int), 0
    pending = np.zeros(2, dtype=bool)
    for _ in range(12):
        if mode is AutoresetMode.DISABLED and pending.any():
            live.reset(options={"reset_mask": pending.copy()})
        _, _, terminated, truncated, _ = live.step(np.zeros((2, 1), dtype=np.float32))
        ended = terminated | truncated
        ends, crashes = ends + ended, crashes + int(terminated.sum())
        starts += ended if mode is AutoresetMode.SAME_STEP else pending  # NEXT_STEP, DISABLED: reset after the end
        pending = ended
    live.close()
    assert ends.min() >= 1 and ends.sum() >= 3 and crashes >= 1
    for i in range(2):
        assert _events(tmp_path / "vec.rrd", f"/vehicles/{i}/events/faults") == starts[i] + ends[i]
