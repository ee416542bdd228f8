"""Every example runs with a short horizon."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SHORT_ARGS = {
    "validate_physics.py": ["--cases", "1"],
    "fault_scenario.py": ["--duration", "3"],
    "env_random_agent.py": ["--steps", "20"],
    "record_scenario.py": ["--duration", "2"],
    "dm_env_yaw.py": ["--steps", "10"],
    "arena_three_vehicles.py": ["--duration", "2"],
    "batch_to_rerun.py": ["--vehicles", "3", "--duration", "2"],
    "rotor_fault_policy.py": ["--episodes", "1"],
    "train_sb3.py": ["--steps", "200"],
    "small_campaign.py": ["--duration", "3"],
    "airframes.py": ["--duration", "2"],
    "reproduce_short.py": ["--duration", "12"],
    "crazyflie_hover.py": ["--duration", "3"],
    "submit_controller.py": ["--duration", "3"],
}


def test_every_example_has_short_arguments():
    assert {p.name for p in EXAMPLES.glob("*.py")} == set(SHORT_ARGS)


@pytest.mark.parametrize("name", sorted(SHORT_ARGS))
def test_example_runs(name, tmp_path):
    args = [*SHORT_ARGS[name]]
    if name == "fault_scenario.py":
        args += ["--out", str(tmp_path / "rollout.npz")]
    if name in ("record_scenario.py", "batch_to_rerun.py", "train_sb3.py", "small_campaign.py", "reproduce_short.py"):
        args += ["--out", str(tmp_path)]
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip()
    if name == "fault_scenario.py":
        assert "FTC on : flew the whole run" in done.stdout
        assert (tmp_path / "rollout.npz").is_file()
    if name == "record_scenario.py":
        assert (tmp_path / "recording.rrd").stat().st_size > 0
    if name == "batch_to_rerun.py":
        assert (tmp_path / "batch.rrd").stat().st_size > 0 and "3 vehicles" in done.stdout
    if name == "arena_three_vehicles.py":
        assert done.stdout.count("flying") == 3 and "contacts now: 0" in done.stdout
    if name == "rotor_fault_policy.py":
        assert "policy        episode 0" in done.stdout and "(success)" in done.stdout
    if name == "dm_env_yaw.py":
        assert "over 10 steps of 0.1 s" in done.stdout
    if name == "train_sb3.py":
        assert (tmp_path / "psi_ddpg_example.zip").is_file() and "this agent    : return" in done.stdout
    if name == "small_campaign.py":
        assert done.stdout.startswith("12 runs") and (tmp_path / "results.parquet").is_file()
    if name == "airframes.py":
        assert "firefly_ppnnpn" in done.stdout and "firefly: flew the whole run" in done.stdout
    if name == "crazyflie_hover.py":
        assert done.stdout.startswith("crazyflie2x: 4 rotors") and done.stdout.count("flew the whole run") == 2
    if name == "submit_controller.py":  # the three airframes of benchmark version 2, healthy and a rotor loss
        names = [line.split()[0] for line in done.stdout.splitlines()]
        assert names == ["paper", "paper", "crazyflie2x", "crazyflie2x", "firefly", "firefly"]
        assert done.stdout.count("healthy          flew the whole run") == 3
    if name == "reproduce_short.py":
        assert (tmp_path / "numbers.md").is_file() and "# Reproduction" in done.stdout
