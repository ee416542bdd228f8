"""Scenario files: the shipped ones parse and fly, bad files name the field path and what is allowed."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from quadsim.cli import main
from quadsim.simulation.scenario import available_scenarios, load_scenario, parse_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "scenarios"


def test_builtin_and_example_scenarios_parse():
    assert available_scenarios() == ("paper-1", "paper-2", "paper-3", "paper-3-full")
    for name in available_scenarios():
        scenario = load_scenario(name)
        assert scenario.faults.name == name.removesuffix("-full") and scenario.config.duration == 100.0
        example = load_scenario(EXAMPLES / f"{name}.toml")  # examples/scenarios holds the shipped ones too
        assert example.faults.faults == scenario.faults.faults
        assert replace(example.config, faults=None) == replace(scenario.config, faults=None)
    gusty = load_scenario(EXAMPLES / "gusty_yaw_steps.toml")
    assert gusty.config.wind is not None and gusty.config.sensor_noise_std[0] > 0
    r = gusty.reference()
    np.testing.assert_allclose(r(0.0), [1.5, 0, 0, 0.0])
    np.testing.assert_allclose(r(5.0), [1.5, 0, 0, 0.8])
    np.testing.assert_allclose(r(30.0), [1.5, 0, 0, -0.4])


def test_a_policy_axis_in_a_scenario_flies(tmp_path):
    from quadsim.agents.ddpg import PolicyController
    from quadsim.simulation import simulate

    scenario = parse_scenario(
        {"timing": {"duration": 3.0}, "reference": {"psi": 0.4}, "controller": {"psi": "ddpg:shipped"}}
    )
    controller = scenario.make_controller()
    assert isinstance(controller, PolicyController) and controller.axis == "psi"
    rollout = simulate(scenario.config, scenario.reference(), controller=controller)
    assert rollout.terminated is None and abs(rollout.y_true[-1, 3] - 0.4) < 0.05
    assert parse_scenario({}).make_controller() is None


def test_paper_3_scenario_estimates_only_the_actuator_channels():
    assert load_scenario("paper-3").config.observer_channels == ("T", "tau_phi")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"timing": {"duraton": 5.0}}, r"timing\.duraton: unknown key; allowed: \['control_dt', 'duration'"),
        ({"vehicle": {"overrides": {"m": -1.0}}}, r"vehicle: QuadParams\.m must be > 0"),
        ({"vehicle": {"preset": "big"}}, r"vehicle: unknown vehicle preset 'big'"),
        ({"faults": {"preset": "paper-7"}}, r"faults\.preset: unknown preset 'paper-7'; allowed"),
        ({"faults": {"list": [{"target": "tau_x"}]}}, r"faults\.list\[0\]: FaultSpec\.target: unknown channel"),
        ({"faults": {"list": [{"target": "T", "alpah": 0.5}]}}, r"faults\.list\[0\]: .*alpah"),
        ({"faults": {"list": [{"target": "T", "alpha": -1.0}]}}, r"faults\.list\[0\]: FaultSpec\.alpha must lie"),
        ({"controller": {"psi": "ddpg:x.zip"}}, r"controller\.psi: no policy file x\.zip"),
        ({"controller": {"psi": "lqr"}}, r"controller\.psi: unknown controller 'lqr'; allowed"),
        ({"controller": {"psi": "ddpg:shipped", "phi": "ddpg:shipped"}}, r"controller\.phi: a policy already"),
        ({"controller": {"yaw": "pid"}}, r"controller\.yaw: unknown key"),
        ({"reference": {"steps": [{"t": 1.0, "psi": 1.0}, {"t": 0.5}]}}, r"reference\.steps\[1\]\.t: times must"),
        ({"reference": {"steps": [{"t": 1.0, "yaw": 1.0}]}}, r"reference\.steps\[0\]\.yaw: unknown key"),
        ({"disturbances": {"wind": {"kind": "tornado"}}}, r"disturbances\.wind"),
        ({"disturbances": {"sensor_noise_std": "loud"}}, r"disturbances\.sensor_noise_std: expected 'default'"),
        ({"timing": {"control_dt": 0.0105}}, r"timing.control_dt: SimulationConfig\.control_dt .* whole multiple"),
        ({"seed": "one"}, r"seed: expected int"),
        ({"colour": "red"}, r"colour: unknown key"),
    ],
)
def test_bad_scenarios_name_the_field(data, message):
    with pytest.raises(ValueError, match=message):
        parse_scenario(data)


def test_bad_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[timing\nduration = 1")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(FileNotFoundError, match="shipped scenarios: paper-1"):
        load_scenario(tmp_path / "missing.toml")


def test_cli_run_writes_rollout_summary_and_recording(tmp_path, capsys):
    scenario = tmp_path / "short.toml"
    scenario.write_text('name = "short"\n[timing]\nduration = 3.0\n[faults]\npreset = "paper-1"\ntime_shift = -48.5\n')
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--rrd", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "short" and summary["onsets_s"] == [1.5] and summary["terminated"] is None
    data = np.load(out / "rollout.npz")
    assert data["t"].shape == (300,)
    assert (out / "rollout.csv").read_text().startswith("t,position_x")
    assert (out / "recording.rrd").stat().st_size > 0
    assert "short: flew the whole run" in capsys.readouterr().out


def test_cli_run_and_view_report_bad_input(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path)]) == 2
    assert "no scenario file" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "nope.rrd")]) == 2


def test_cli_lists_scenarios(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "paper-1" in out and "paper-3" in out
