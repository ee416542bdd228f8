"""The Crazyflie 2.x hover baseline: ``quadsim train --env QuadFaultHover-v0 --airframe crazyflie2x`` records and
evaluates the vehicle it trains on, and the shipped policy (``quadsim.assets.crazyflie_hover_policy()``,
``assets/policies/hover_cf2x_ppo.zip``) flies held-out episodes at the success rate its ``.json`` claims."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats
from stable_baselines3 import PPO

from quadsim.cli import main
from quadsim.experiments.baselines import airframe_record, evaluate_success
from quadsim.physics.airframe import Airframe

ENV = "QuadFaultHover-v0"
#: Held-out seeds of the test's episodes: neither training (seeds 0 + i) nor the json's evaluation (10 000 + i).
TEST_SEED = 20_000
TEST_EPISODES = 32


def _floor(successes: int, episodes: int, n: int = TEST_EPISODES) -> int:
    """The fewest successes in ``n`` episodes consistent with ``successes`` of ``episodes`` at training: the 95 %
    Clopper-Pearson lower bound p_lo of the claimed rate, then the 0.1 % quantile of Binomial(n, p_lo)."""
    p_low = stats.beta.ppf(0.025, successes, episodes - successes + 1) if successes else 0.0
    return int(stats.binom.ppf(0.001, n, p_low))


@pytest.fixture(scope="module")
def shipped():
    from quadsim.assets import crazyflie_hover_policy

    path = crazyflie_hover_policy()
    return PPO.load(path, device="cpu"), json.loads(path.with_suffix(".json").read_text())


def test_shipped_policy_says_which_vehicle_it_flies(shipped):
    model, meta = shipped
    assert meta["env_id"] == ENV and meta["algo"] == "ppo" and meta["airframe"] == "crazyflie2x"
    assert "--airframe crazyflie2x" in meta["command"]
    evaluation = meta["evaluation"]
    assert evaluation["episodes"] >= 64 and evaluation["success_rate"] >= 0.95
    assert np.isfinite(evaluation["mean_return"])
    assert model.observation_space.shape == (22,) and model.action_space.shape == (4,)


def test_shipped_policy_hovers_the_crazyflie_at_its_claimed_rate(shipped):
    """32 held-out episodes of crazyflie2x hover (seeds 20 000 + i): at least as many successes as the json's
    evaluation allows within sampling error (:func:`_floor`), none crashed; random actions get nowhere near."""
    model, meta = shipped
    claimed = meta["evaluation"]
    floor = _floor(round(claimed["success_rate"] * claimed["episodes"]), claimed["episodes"])
    assert floor >= 0.8 * TEST_EPISODES  # the check has teeth: a policy at 80 % fails it
    result = evaluate_success(model, ENV, episodes=TEST_EPISODES, seed=TEST_SEED, airframe="crazyflie2x")
    assert result["episodes"] == TEST_EPISODES and result["terminated"] == 0
    assert round(result["success_rate"] * TEST_EPISODES) >= floor, result
    assert result["mean_final_error"] < 0.1  # m: the success band
    random = evaluate_success(_Random(), ENV, episodes=TEST_EPISODES, seed=TEST_SEED, airframe="crazyflie2x")
    assert round(random["success_rate"] * TEST_EPISODES) < floor


def test_train_airframe_is_flown_recorded_and_evaluated_on(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--env", ENV, "--airframe", "crazyflie2x", "--algo", "ppo", "--total-steps", "2048",
            "--n-envs", "16", "--eval-episodes", "8", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    config = json.loads((out / "config.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert printed["airframe"] == config["airframe"] == summary["airframe"] == "crazyflie2x"
    assert "--airframe crazyflie2x" in config["command"]
    # The run's last evaluation is the final model flown on the Crazyflie (seeds 10 000 + i), not on the plus quad.
    model = PPO.load(out / "final_model.zip", device="cpu")
    on_cf2x = evaluate_success(model, ENV, episodes=8, airframe="crazyflie2x")
    on_paper = evaluate_success(model, ENV, episodes=8)
    assert summary["final"]["mean_return"] == pytest.approx(on_cf2x["mean_return"], rel=1e-6)
    assert summary["final"]["mean_return"] != pytest.approx(on_paper["mean_return"], rel=1e-6)


def test_train_without_airframe_records_the_default_vehicle(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--env", ENV, "--total-steps", "512", "--n-envs", "4", "--eval-episodes", "2", "--out",
            str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    assert json.loads((out / "config.json").read_text())["airframe"] is None
    assert json.loads((out / "summary.json").read_text())["airframe"] is None


def test_airframe_record_names_presets_and_spells_out_the_rest():
    assert airframe_record(None) is None
    assert airframe_record("crazyflie2x") == airframe_record(Airframe.preset("crazyflie2x")) == "crazyflie2x"
    heavier = Airframe.preset("crazyflie2x", mass=0.03)
    record = airframe_record(heavier)
    assert isinstance(record, dict) and record["mass"] == 0.03
    assert Airframe.from_dict(json.loads(json.dumps(record))) == heavier  # the json makes the same vehicle


def test_train_airframe_errors(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["train", "--env", ENV, "--airframe", "nope", "--out", str(out), "--no-progress"]) == 2
    assert "airframe" in capsys.readouterr().err and not out.exists()
    with pytest.raises(SystemExit):  # QuadFault-v0's axis training flies the paper's quad only
        main(["train", "--airframe", "crazyflie2x", "--out", str(tmp_path / "y")])
    assert "--airframe applies to the --env baselines" in capsys.readouterr().err


class _Random:
    """Uniform random actions in [-1, 1]^4 (seeded)."""

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def predict(self, obs, deterministic=True):
        return self.rng.uniform(-1.0, 1.0, size=(len(obs), 4)).astype(np.float32), None
