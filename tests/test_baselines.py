"""``quadsim train --env ID``: the PPO and SAC baselines on the registered ids (short runs: the pipeline, not the
learning, which README "Baselines" measures)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from stable_baselines3 import PPO, SAC

from quadsim.cli import main
from quadsim.experiments.baselines import BaselineConfig, baseline_config, evaluate_success


@pytest.mark.parametrize(
    ("env_id", "algo", "steps", "n_envs", "cls"),
    [("QuadFaultHover-v0", "ppo", 2048, 16, PPO), ("QuadFaultRotors-v0", "sac", 2100, 4, SAC)],
)
def test_train_env_writes_models_and_success_rates(tmp_path, capsys, env_id, algo, steps, n_envs, cls):
    out = tmp_path / "run"
    argv = ["train", "--env", env_id, "--algo", algo, "--total-steps", str(steps), "--n-envs", str(n_envs),
            "--eval-episodes", "8", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    summary = json.loads((out / "summary.json").read_text())
    assert printed["env_id"] == summary["env_id"] == env_id and summary["env_steps"] >= steps
    for result in summary["evaluations"]:
        assert 0.0 <= result["success_rate"] <= 1.0 and result["episodes"] == 8
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == algo and config["command"].startswith("quadsim train --env")
    model = cls.load(out / "best_model.zip", device="cpu")
    action, _ = model.predict(np.zeros((1, *model.observation_space.shape), dtype=np.float32), deterministic=True)
    assert action.shape == (1, 4)
    assert (out / "final_model.zip").is_file()


def test_evaluation_counts_each_env_once():
    result = evaluate_success(_Zero(), "QuadFaultHover-v0", episodes=4)  # hovers at the start, misses the target
    assert result["episodes"] == 4 and result["terminated"] == 0 and result["success_rate"] == 0.0
    assert result["mean_return"] > 0


def test_train_env_errors(tmp_path, capsys):
    assert main(["train", "--env", "QuadFaultNope-v0", "--out", str(tmp_path / "x")]) == 2
    assert "env id must be one of" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--algo", "ppo", "--out", str(tmp_path / "y")])
    assert "--algo ppo trains the --env baselines" in capsys.readouterr().err
    with pytest.raises(ValueError, match="algo must be"):
        BaselineConfig(algo="a2c", n_envs=1)
    with pytest.raises(ValueError, match="n_envs"):
        BaselineConfig(algo="ppo", n_envs=0)
    with pytest.raises(ValueError, match=r"clip_range must be in \(0, 1\)"):
        BaselineConfig(algo="ppo", n_envs=1, clip_range=0.0)
    with pytest.raises(ValueError, match=r"gae_lambda must be in \(0, 1\]"):
        BaselineConfig(algo="ppo", n_envs=1, gae_lambda=1.5)


def test_shipped_rotor_fault_policy_holds_station_through_rotor_faults():
    """The shipped PPO policy of QuadFaultRotors-v0 on 16 held-out episodes (each with one rotor losing up to 40 %
    of its effectiveness): every episode ends flying and within 0.1 m of the start (64 of 64 when it was trained,
    assets/policies/rotors_ppo.json)."""
    from quadsim.assets import rotor_fault_policy

    meta = json.loads(rotor_fault_policy().with_suffix(".json").read_text())
    assert meta["env_id"] == "QuadFaultRotors-v0" and meta["evaluation"]["success_rate"] == 1.0
    model = PPO.load(rotor_fault_policy(), device="cpu")
    result = evaluate_success(model, "QuadFaultRotors-v0", episodes=16, seed=20_000)
    assert result["terminated"] == 0 and result["success_rate"] >= 0.9
    zero = evaluate_success(_Zero(), "QuadFaultRotors-v0", episodes=16, seed=20_000)
    assert zero["success_rate"] < 0.5  # open-loop hover thrusts do not survive the faults: the policy does the work


class _Zero:
    """a = 0: the hover thrusts, open loop."""

    def predict(self, obs, deterministic=True):
        return np.zeros((len(obs), 4), dtype=np.float32), None


def test_ppo_minibatches_follow_the_rollout_on_other_env_counts():
    """The recipe's minibatches per epoch on any --n-envs (the hover recipe: 4 of 1 024 from 64 x 64 transitions),
    never a minibatch larger than the rollout, which is an error naming the bound."""
    recipe = baseline_config("QuadFaultHover-v0", "ppo")
    assert (recipe.n_envs, recipe.n_steps, recipe.batch_size) == (64, 64, 1024)
    for n_envs, batch in ((4, 64), (16, 256), (128, 2048)):
        cfg = baseline_config("QuadFaultHover-v0", "ppo", n_envs=n_envs)
        assert cfg.batch_size == batch and cfg.n_steps * cfg.n_envs // cfg.batch_size == 4
    assert baseline_config("QuadFault-v0", "ppo", n_envs=8).batch_size == 256  # 8 x 128 in 4 minibatches
    assert baseline_config("QuadFault-v0", "ppo", n_envs=8, batch_size=512).batch_size == 512  # as given
    with pytest.raises(ValueError, match=r"batch_size must be at most n_steps \* n_envs = 1024"):
        baseline_config("QuadFault-v0", "ppo", n_envs=8, batch_size=2048)
