"""The ``observation="estimate"`` option of QuadFault-v0 and PolicyController: the env and the controller build the
same observation (with and without sensor noise), the option is validated and recorded, the default is unchanged,
and the estimate filters the measurement's noise."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from quadsim.agents.ddpg import PolicyController, PolicyLoadError, load_policy, trained_observation_of
from quadsim.agents.pid import AXES
from quadsim.control.feedback_linearization import channel_damping
from quadsim.envs.axis_task import ACTUATOR_CHANNELS, AxisEstimator, AxisTask
from quadsim.envs.quad_fault import QuadFaultEnv
from quadsim.experiments.evaluation import default_policy_path
from quadsim.experiments.training import CONFIGS, TrainConfig
from quadsim.physics.model import HOVER_HEIGHT
from quadsim.physics.params import QuadParams
from quadsim.simulation import ClosedLoop, SimulationConfig
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD


@pytest.fixture(scope="module")
def model():
    return load_policy(default_policy_path())


def _fly_env(env, model, setpoint, steps, seed=0):
    obs, _ = env.reset(seed=seed, options={"setpoint": setpoint})
    observations, actions = [obs], []
    for _ in range(steps):
        action = model.predict(obs, deterministic=True)[0]
        actions.append(float(action[0]))
        obs, *_ = env.step(action)
        observations.append(obs)
    return np.array(observations), np.array(actions)


@pytest.mark.parametrize("axis", ["psi", "phi"])
def test_controller_estimate_matches_the_env_in_closed_loop(model, axis):
    """No noise: QuadFault-v0(observation="estimate") and PolicyController(observation="estimate") in ClosedLoop
    fly the same flight and observe the same, agent step by agent step."""
    i = AXES.index(axis)
    setpoint = 0.8 if axis == "psi" else 0.15
    env = QuadFaultEnv(axis=axis, observation="estimate")
    env_obs, _ = _fly_env(env, model, setpoint, 25)
    controller = PolicyController(model, axis=axis, observation="estimate", trained_axis=axis)
    # The env's observer estimates the four actuator channels (and FTC compensates them): the same here.
    loop = ClosedLoop(SimulationConfig(duration=5.0, observer_channels=ACTUATOR_CHANNELS), controller=controller)
    ref = np.array([HOVER_HEIGHT, 0.0, 0.0, 0.0])
    ref[i] = setpoint
    ctrl_obs = []
    for k in range(26 * 10):
        loop.step(ref)
        if k % 10 == 0:
            ctrl_obs.append(controller.observation[0].copy())
    np.testing.assert_allclose(np.array(ctrl_obs), env_obs, atol=1e-6)


def test_controller_estimate_matches_the_env_with_sensor_noise(model):
    """With sensor noise: the controller, fed the measurements the env's vehicle saw each control period, builds
    the env's observations and so takes the env's actions."""
    env = QuadFaultEnv(observation="estimate", sensor_noise_std=DEFAULT_SENSOR_NOISE_STD)
    seen = []
    step = env.task.loop.step

    def recording_step(reference, **kwargs):
        record = step(reference, **kwargs)
        seen.append((np.array(reference, dtype=float)[0].copy(), record["y_control"][0].copy()))
        return record

    env.task.loop.step = recording_step
    env_obs, env_actions = _fly_env(env, model, -0.6, 20, seed=3)
    controller = PolicyController(model, axis="psi", observation="estimate")
    ctrl_obs, ctrl_actions = [], []
    for k, (reference, y) in enumerate(seen):
        controller.virtual_acceleration(reference, y)
        if k % 10 == 0:
            ctrl_obs.append(controller.observation[0].copy())
            ctrl_actions.append(controller.action[0])
    np.testing.assert_allclose(np.array(ctrl_obs), env_obs[:-1], atol=1e-6)
    np.testing.assert_allclose(ctrl_actions, env_actions, atol=1e-6)
    # The noisy measurement and the observation differ: the option is in effect.
    raw = np.array([y[3] for _, y in seen[::10]])
    assert np.max(np.abs(raw - env_obs[:-1, 0])) > 1e-3


def test_default_observation_is_the_measurement():
    """QuadFault-v0's paper task is unchanged: y in the observation is the measurement, with or without noise."""
    env = QuadFaultEnv(sensor_noise_std=DEFAULT_SENSOR_NOISE_STD)
    assert env.task.observation == "measurement" and env.task.estimator is None
    obs, _ = env.reset(seed=1, options={"setpoint": 0.3})
    for _ in range(5):
        obs, *_ = env.step(np.array([0.2]))
        np.testing.assert_allclose(obs[0], env.loop.controller_view()[0, 3], atol=1e-6)


def test_observation_keyword_is_validated():
    with pytest.raises(ValueError, match="observation must be one of"):
        QuadFaultEnv(observation="filtered")
    with pytest.raises(ValueError, match="observation must be one of"):
        AxisTask(observation=None)
    with pytest.raises(ValueError, match="observation must be one of"):
        PolicyController(None, observation="kalman")
    with pytest.raises(ValueError, match="observation must be one of"):
        TrainConfig(name="x", observation="raw")
    with pytest.raises(ValueError, match="damping"):
        AxisEstimator(damping=float("nan"), dt=0.01)
    with pytest.raises(ValueError, match="dt"):
        AxisEstimator(damping=1.0, dt=0.0)


def test_noise_config_trains_on_the_estimate_with_noise():
    cfg = CONFIGS["noise"]
    assert cfg.observation == "estimate" and cfg.sensor_noise and cfg.eval_noise
    assert CONFIGS["batch"].observation == "measurement" and not CONFIGS["batch"].sensor_noise


def test_band_bonus_is_added_inside_the_band():
    """``noise-band``'s reward: the dense reward plus band_bonus on the steps that end with |e| < tolerance."""
    import dataclasses

    from quadsim.experiments.training import make_env

    cfg = dataclasses.replace(CONFIGS["noise-band"], n_envs=2, episode_steps=5)
    env = make_env(axis="psi", config=cfg)
    inner = env.unwrapped  # the QuadFaultVecEnv under VecMonitor(BandBonus(...)), through SB3's public property
    inner.set_options([{"setpoint": 0.0}, {"setpoint": 1.0}])
    env.seed(0)  # the noise of each env's measurement
    env.reset()
    _, reward, _, _ = env.step(np.zeros((2, 1), dtype=np.float32))
    info = inner.last_info
    assert info["in_tolerance"].tolist() == [True, False]
    expected = info["reward_terms"]["tracking"] + info["reward_terms"]["action"] + 0.1 * info["in_tolerance"]
    np.testing.assert_allclose(reward, expected, rtol=1e-6)
    with pytest.raises(ValueError, match="band_bonus"):
        TrainConfig(name="x", band_bonus=-1.0)


def test_from_path_takes_the_observation_from_the_policy_json(tmp_path, model):
    """The observation a policy was trained with is read from its JSON (shipped NAME.json, or a training folder's
    config.json); none means the paper's measurement; an unknown one is refused."""
    shipped = tmp_path / "pol.zip"
    shutil.copyfile(default_policy_path(), shipped)
    assert trained_observation_of(shipped) == "measurement"
    assert PolicyController.from_path(shipped).observation_mode == "measurement"
    (tmp_path / "pol.json").write_text(json.dumps({"axis": "psi", "config": {"observation": "estimate"}}))
    assert PolicyController.from_path(shipped).observation_mode == "estimate"
    assert PolicyController.from_path(shipped, observation="measurement").observation_mode == "measurement"
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(default_policy_path(), run / "best_model.zip")
    (run / "config.json").write_text(json.dumps({"axis": "psi", "config": {"observation": "estimate"}}))
    assert trained_observation_of(run / "best_model.zip") == "estimate"
    (tmp_path / "pol.json").write_text(json.dumps({"config": {"observation": "lowpass"}}))
    with pytest.raises(PolicyLoadError, match="observation"):
        trained_observation_of(shipped)


def test_estimator_filters_white_noise_and_follows_a_constant_acceleration_error():
    """On the ZOH model of the yaw channel: the estimate of a noisy measurement has a fraction of its noise, and a
    constant unmodelled acceleration leaves no steady bias once the disturbance state has caught it (its slow
    mode: about 10 s for this one)."""
    a = float(channel_damping(QuadParams.preset("paper"))[3])
    est = AxisEstimator(damping=a, dt=0.01, n=1)
    rng = np.random.default_rng(0)
    sigma = DEFAULT_SENSOR_NOISE_STD[3]
    x = np.zeros(3)
    x[2] = 0.2  # rad/s^2 the estimator is not told about
    errors = []
    est.reset([0], np.array([0.0]))
    for k in range(8000):
        y = x[0] + sigma * rng.standard_normal()
        s_hat = est.correct(np.array([y]))[0]
        errors.append(s_hat - x[0])
        v = 0.5 * np.sin(0.01 * k)  # the applied virtual acceleration, known to both
        est.predict(np.array([v]))
        x = est.A @ x + est.B * v
    errors = np.array(errors)
    assert np.std(errors[6000:]) < 0.15 * sigma
    assert abs(np.mean(errors[6000:])) < 0.02 * sigma
