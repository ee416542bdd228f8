"""``quadsim bench training``: one JSON line per shipped recipe, its success against training wall time (a tiny
budget: the contract, not the learning; no wall-time threshold)."""

from __future__ import annotations

import itertools
import json

import pytest

from quadsim.benchmarks.training import RECIPES, main, run_recipe
from quadsim.experiments.baselines import baseline_config


def test_recipe_line_holds_its_curve_contract():
    recipe = baseline_config("QuadFaultHover-v0", "ppo")
    rollout = recipe.n_steps * recipe.n_envs  # env steps between two PPO updates
    line = run_recipe("ppo-hover", seed=3, total_steps=2 * rollout, eval_every=rollout, eval_episodes=4)
    json.dumps(line)
    assert (line["benchmark"], line["recipe"], line["env_id"], line["algo"]) == (
        "training", "ppo-hover", "QuadFaultHover-v0", "ppo"
    )  # fmt: skip
    assert line["seed"] == 3 and line["config"]["total_steps"] == 2 * rollout and line["eval_episodes"] == 4
    curve = line["curve"]
    assert [point[0] for point in curve] == [rollout, 2 * rollout]  # one evaluation per eval_every, one at the end
    walls = [point[1] for point in curve]
    assert all(0 < a <= b for a, b in itertools.pairwise(walls))
    assert all(0.0 <= point[2] <= 1.0 for point in curve)
    assert line["env_steps"] == curve[-1][0] and line["wall_time_s"] == curve[-1][1]
    assert line["final_success"] == curve[-1][2]
    assert line["eval_wall_time_s"] > 0  # reported beside the training time, not in it
    split = line["time_split"]
    assert 0 < split["env_step_s"] and 0 < split["update_s"]
    assert split["env_step_s"] + split["update_s"] <= line["wall_time_s"] + 0.05
    cfg = line["config"]
    assert line["updates"] == 2 * cfg["n_epochs"] * (cfg["n_steps"] * cfg["n_envs"] // cfg["batch_size"])
    assert len(line["load_average"]) == 2


def test_cli_prints_one_line_per_recipe(capsys):
    recipe = baseline_config("QuadFaultHover-v0", "ppo")
    rollout = str(recipe.n_steps * recipe.n_envs)
    argv = ["--recipes", "ppo-hover", "--total-steps", rollout, "--eval-every", rollout, "--eval-episodes", "2"]
    assert main(argv) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["recipe"] == "ppo-hover"
    assert set(RECIPES) == {"ppo-hover", "ddpg-yaw"}
    with pytest.raises(ValueError, match="recipe must be one of"):
        run_recipe("ppo-yaw")
    with pytest.raises(ValueError, match="total_steps must be an integer >= 1"):
        run_recipe("ppo-hover", total_steps=0)
