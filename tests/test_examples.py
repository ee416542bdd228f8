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
}


def test_every_example_has_short_arguments():
    assert {p.name for p in EXAMPLES.glob("*.py")} == set(SHORT_ARGS)


@pytest.mark.parametrize("name", sorted(SHORT_ARGS))
def test_example_runs(name, tmp_path):
    args = [*SHORT_ARGS[name]]
    if name == "fault_scenario.py":
        args += ["--out", str(tmp_path / "rollout.npz")]
    if name == "record_scenario.py":
        args += ["--out", str(tmp_path)]
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip()
    if name == "fault_scenario.py":
        assert "FTC on : flew the whole run" in done.stdout
        assert (tmp_path / "rollout.npz").is_file()
    if name == "record_scenario.py":
        assert (tmp_path / "recording.rrd").stat().st_size > 0
