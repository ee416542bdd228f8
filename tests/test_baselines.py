"""``quadsim train --env ID``: the PPO and SAC baselines on the registered ids (short runs: the pipeline, not the
learning, which README "Baselines" measures)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from stable_baselines3 import PPO, SAC

from quadsim.cli import main
from quadsim.experiments.baselines import BaselineConfig, evaluate_success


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
    class Hover:  # a = 0 hovers: at the start, a target within 1 m is missed, none is crashed
        def predict(self, obs, deterministic=True):
            return np.zeros((len(obs), 4), dtype=np.float32), None

    result = evaluate_success(Hover(), "QuadFaultHover-v0", episodes=4)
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
