"""DDPG / TD3 / SAC training, the policy controller, the shipped yaw policy, evaluation and the training benchmark."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
import torch

from quadsim.agents.ddpg import ALGORITHMS, DDPG, PolicyController, PolicyLoadError, load_policy
from quadsim.agents.pid import AXES, AttitudeAltitudePID
from quadsim.envs.quad_fault import QuadFaultEnv
from quadsim.experiments.evaluation import (
    EvalSettings,
    default_policy_path,
    run_metrics,
    score_controller,
    settling_time,
)
from quadsim.experiments.training import train
from quadsim.physics.model import HOVER_HEIGHT
from quadsim.physics.params import QuadParams
from quadsim.simulation import ClosedLoop, SimulationConfig, simulate

torch.set_num_threads(1)

# Tiny runs: short episodes, one short evaluation, frequent checkpoints.
SMOKE = {"episode_steps": 100, "learning_starts": 50, "eval_every": 150, "checkpoint_every": 100,
         "eval_setpoints": (0.5,), "eval_duration": 2.0}  # fmt: skip


def _lrs(optimizer) -> set[float]:
    return {group["lr"] for group in optimizer.param_groups}


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_separate_learning_rates_in_effect_after_train_steps(algo):
    env = QuadFaultEnv(episode_steps=50)
    model = ALGORITHMS[algo]("MlpPolicy", env, actor_learning_rate=1e-4, critic_learning_rate=1e-3,
                             learning_starts=20, batch_size=16, seed=0, device="cpu")  # fmt: skip
    assert _lrs(model.actor.optimizer) == {1e-4}  # from construction, before any train step
    model.learn(60)
    assert _lrs(model.actor.optimizer) == {1e-4}
    assert _lrs(model.critic.optimizer) == {1e-3}
    # More training (more train steps, each of which sets the rates): each optimiser keeps its own.
    model.learn(30, reset_num_timesteps=False)
    assert _lrs(model.actor.optimizer) == {1e-4}
    assert _lrs(model.critic.optimizer) == {1e-3}


def test_single_learning_rate_is_refused():
    with pytest.raises(ValueError, match="actor_learning_rate"):
        DDPG("MlpPolicy", QuadFaultEnv(episode_steps=10), learning_rate=1e-3)


def test_train_smoke_saves_loads_predicts_and_resumes(tmp_path):
    out = tmp_path / "run"
    summary = train(out=out, config="paper", total_steps=200, overrides=SMOKE, progress=False, seed=3)
    assert summary["env_steps"] == 200
    for name in ("config.json", "checkpoint.zip", "replay_buffer.pkl", "state.json", "final_model.zip",
                 "best_model.zip", "summary.json"):  # fmt: skip
        assert (out / name).is_file(), name
    assert not list(out.glob("*.tmp*")), "temporary checkpoint files left behind"
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == "ddpg" and config["seed"] == 3
    assert config["config"]["actor_lr"] == 1e-4 and config["config"]["critic_lr"] == 1e-3  # paper §VI
    assert config["config"]["episode_steps"] == SMOKE["episode_steps"]
    assert summary["evaluations"], "no evaluation during training"

    model = load_policy(out / "final_model.zip")
    obs, _ = QuadFaultEnv().reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1,) and -1.0 <= float(action[0]) <= 1.0

    resumed = train(out=out, config="paper", total_steps=350, overrides=SMOKE, progress=False, seed=3, resume=True)
    assert resumed["env_steps"] == 350  # the step counter went on from 200, not from 0
    assert resumed["episodes"] >= summary["episodes"]
    assert load_policy(out / "checkpoint.zip").num_timesteps == 350
    state = json.loads((out / "state.json").read_text())
    assert state["num_timesteps"] == 350


def test_resume_without_checkpoint_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="checkpoint"):
        train(out=tmp_path, config="fast", total_steps=10, resume=True, progress=False)


def _short_run(seed: int) -> DDPG:
    env = QuadFaultEnv(episode_steps=60)
    model = DDPG("MlpPolicy", env, actor_learning_rate=1e-4, critic_learning_rate=1e-3, learning_starts=30,
                 batch_size=16, seed=seed, device="cpu", policy_kwargs={"net_arch": [16, 16]})  # fmt: skip
    model.learn(90)
    return model


def test_fixed_seed_is_deterministic():
    a, b, c = _short_run(7), _short_run(7), _short_run(8)
    obs = np.array([[0.1, -0.2, 0.05], [1.0, 0.5, -0.3]], dtype=np.float32)
    for pa, pb in zip(a.policy.parameters(), b.policy.parameters(), strict=True):
        assert torch.equal(pa, pb)
    np.testing.assert_array_equal(a.predict(obs, deterministic=True)[0], b.predict(obs, deterministic=True)[0])
    assert not all(torch.equal(pa, pc) for pa, pc in zip(a.policy.parameters(), c.policy.parameters(), strict=True))


def test_missing_or_corrupt_policy_file_gives_a_clear_error(tmp_path):
    missing = tmp_path / "nope.zip"
    with pytest.raises(PolicyLoadError, match=re.escape(str(missing))):
        PolicyController.from_path(missing)
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"this is not a zip archive")
    with pytest.raises(PolicyLoadError, match=re.escape(str(corrupt))):
        PolicyController.from_path(corrupt)
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(default_policy_path().read_bytes()[:2000])
    with pytest.raises(PolicyLoadError, match=re.escape(str(truncated))):
        load_policy(truncated)


def test_controller_observation_matches_the_env():
    """The controller in ClosedLoop sees what the env's agent sees, agent step by agent step (no noise)."""
    model = load_policy(default_policy_path())
    setpoint = 0.8
    env = QuadFaultEnv()
    obs, _ = env.reset(seed=0, options={"setpoint": setpoint})
    env_obs = [obs]
    for _ in range(30):
        obs, *_ = env.step(model.predict(obs, deterministic=True)[0])
        env_obs.append(obs)
    controller = PolicyController(model, axis="psi")
    loop = ClosedLoop(SimulationConfig(duration=10.0), controller=controller)
    ref = np.array([HOVER_HEIGHT, 0.0, 0.0, setpoint])
    ctrl_obs = []
    for k in range(31 * 10):
        loop.step(ref)
        if k % 10 == 0:
            ctrl_obs.append(controller.observation[0].copy())  # vehicle 0 of the loop
    np.testing.assert_allclose(np.array(ctrl_obs), np.array(env_obs), atol=1e-6)


def _yaw_runs(setpoints, duration=9.0):
    model = load_policy(default_policy_path())
    return score_controller(lambda: PolicyController(model, axis="psi"), axis="psi", setpoints=setpoints,
                            noise=False, seed=0, settings=EvalSettings(duration=duration))  # fmt: skip


def test_shipped_policy_meets_the_yaw_spec():
    """No noise, no fault: from hover to set-points across [-pi/2, pi/2] (both ends, random ones in between),
    |e| < 0.01 rad within 5 s and after."""
    assert default_policy_path().stat().st_size < 1_000_000
    setpoints = (-1.57, 1.57, -0.34, *np.random.default_rng(5).uniform(-np.pi / 2, np.pi / 2, size=3).round(3))
    for run in _yaw_runs(setpoints):
        assert run["terminated"] is None
        assert run["settling_time"] <= 5.0, run
        assert run["steady_error"] < 0.01, run


@pytest.mark.parametrize("axis", ["phi", "theta"])
def test_yaw_policy_settles_roll_and_pitch_with_the_matched_scale(axis):
    """The yaw policy on roll or pitch (NOTES item 12), without retraining: with its action scaled so that one unit
    gives the axis the steady rate it gives yaw (the damping ratio, `action_scale`), a 0.1-rad step settles into
    |e| < 0.01 rad within 5 s and stays, with no limit cycle (its |e| varies by less than 0.002 rad after 5 s).
    With the axis' own limit ("limit", the former scaling) it keeps cycling: after 3 s |e| swings into the band
    and out again, and it never settles in it."""
    i = AXES.index(axis)
    ref = np.array([HOVER_HEIGHT, 0.0, 0.0, 0.0])
    ref[i] = 0.1
    results = {}
    for scaling in ("matched", "limit"):
        controller = PolicyController.from_path(default_policy_path(), axis=axis, action_scaling=scaling)
        roll = simulate(SimulationConfig(duration=8.0), lambda _t: ref, controller=controller)
        assert roll.terminated is None and abs(roll.position[-1, 2] - HOVER_HEIGHT) < 0.5
        results[scaling] = np.abs(0.1 - roll.y_true[:, i])
    t = np.arange(len(results["matched"])) * 0.01
    assert settling_time(t, results["matched"], 0.01) <= 5.0
    assert np.ptp(results["matched"][t >= 5.0]) < 0.002  # steady: no cycle
    assert np.min(results["limit"][t >= 3.0]) < 0.01 < np.max(results["limit"][t >= 3.0])  # it cycles through
    assert settling_time(t, results["limit"], 0.01) == math.inf


def test_noise_policy_flies_with_the_estimate_it_was_trained_on():
    """The shipped noise policy (psi_ddpg_noise.zip, trained with sensor noise on the "estimate" observation): its
    JSON names the observation, from_path feeds it that one, and with the default sensor noise it settles a yaw
    step and a roll step (no retraining) to |e| < 0.01 rad within 5 s, its output steadier than PID's."""
    from quadsim.experiments.training import CONFIGS

    path = default_policy_path().with_name("psi_ddpg_noise.zip")
    assert path.stat().st_size < 1_000_000
    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["config"]["observation"] == "estimate" and sidecar["config_name"] == "noise-band"
    # the config it was trained with is the noise-band config of this commit (JSON has lists for tuples)
    assert sidecar["config"] == json.loads(json.dumps(dataclasses.asdict(CONFIGS["noise-band"])))
    for axis, setpoint in (("psi", -1.2), ("phi", 0.25)):
        controller = PolicyController.from_path(path, axis=axis)
        assert controller.observation_mode == "estimate"
        runs = {
            name: score_controller(
                factory, axis=axis, setpoints=(setpoint,), noise=True, seed=0, settings=EvalSettings(duration=8.0)
            )[0]
            for name, factory in (
                ("policy", lambda controller=controller: controller),  # one flight: one fresh controller
                ("pid", lambda: AttitudeAltitudePID(QuadParams.preset("paper"))),
            )
        }
        assert runs["policy"]["terminated"] is None
        assert runs["policy"]["settling_time"] <= 5.0, runs["policy"]
        assert runs["policy"]["noise_true"] < runs["pid"]["noise_true"], runs


def test_action_scale_is_the_limit_on_the_trained_axis_and_matched_elsewhere():
    from quadsim.agents.ddpg import action_scale
    from quadsim.agents.pid import default_limits
    from quadsim.control.feedback_linearization import channel_damping

    p = QuadParams.preset("paper")
    limits, damping = default_limits(p), channel_damping(p)
    assert action_scale(p, "psi") == limits["psi"][1]
    assert action_scale(p, "phi") == pytest.approx(limits["psi"][1] * damping[1] / damping[3])
    assert action_scale(p, "phi", scaling="limit") == limits["phi"][1]
    with pytest.raises(ValueError, match="action_scaling"):
        PolicyController(None, axis="phi", action_scaling="wild")


def test_settling_time_and_metrics_are_consistent():
    t = np.arange(0, 10, 0.01)
    e = 0.5 * np.exp(-t)  # |e| < 0.01 from t = ln 50 = 3.91 s on
    assert settling_time(t, e, 0.01) == pytest.approx(math.log(50), abs=0.011)
    assert settling_time(t, np.r_[e[:-1], 0.5], 0.01) == math.inf  # leaves the band at the end: not settled
    m = run_metrics(t, 1.0 - e, 1.0 - e, 1.0, angle=True, settings=EvalSettings())
    assert m["settled_5s"] == 1.0 and m["steady_error"] < 0.01 and m["rmse"] > 0


def test_training_benchmark_smoke():
    from quadsim.benchmarks.training import run

    record = run(algos=("ddpg",), budget=120, eval_every=100, probe_steps=20)
    json.dumps(record)
    assert record["env_steps_per_s"] > 0
    assert record["ddpg"]["env_steps"] == 120
    assert record["ddpg"]["gradient_steps_per_s"] > 0
    assert isinstance(record["ddpg"]["spec_met"], bool)
