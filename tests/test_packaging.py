"""The wheel holds the MJCF and the three subpackages mapped from the top-level folders."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(out),
            str(ROOT),
        ],
        check=False,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    (path,) = out.glob("quadsim-*.whl")
    return zipfile.ZipFile(path)


def test_wheel_contains_assets_and_subpackages(wheel):
    names = set(wheel.namelist())
    for required in (
        "quadsim/__init__.py",
        "quadsim/assets/__init__.py",
        "quadsim/assets/quadcopter.xml",
        "quadsim/assets/scenarios/paper-1.toml",
        "quadsim/assets/policies/psi_ddpg.zip",
        "quadsim/assets/policies/psi_ddpg.json",
        "quadsim/envs/__init__.py",
        "quadsim/agents/__init__.py",
        "quadsim/benchmarks/__init__.py",
        "quadsim/physics/batch_plant.py",
        "quadsim/faults/bank.py",
        "quadsim/control/augmented.py",
        "quadsim/simulation/loop.py",
        "quadsim/experiments/reproduction.py",
        "quadsim/envs/quad_fault_vector.py",
        "quadsim/campaigns/runner.py",
        "quadsim/assets/campaigns/quadsim-ftc-v1.toml",
        "quadsim/assets/campaigns/quadsim-ftc-v1.1.toml",
        "quadsim/assets/campaigns/firefly-rotor-off.toml",
        "quadsim/assets/policies/sha256.json",
        "quadsim/assets/policies/psi_td3.zip",
        "quadsim/assets/policies/psi_sac.zip",
        "quadsim/suite/quadfault.py",
        "quadsim/physics/scene_plant.py",
        "quadsim/envs/live_rerun.py",
        "quadsim/envs/action_modes.py",
        "quadsim/experiments/baselines.py",
        "quadsim/assets/policies/rotors_ppo.zip",
        "quadsim/assets/policies/rotors_ppo.json",
        "quadsim/assets/policies/hover_cf2x_ppo.zip",
        "quadsim/assets/policies/hover_cf2x_ppo.json",
    ):
        assert required in names, required
    # Every package of the source tree is in the wheel (pyproject.toml lists them one by one).
    for init in (ROOT / "quadsim").glob("*/__init__.py"):
        assert f"quadsim/{init.parent.name}/__init__.py" in names, init.parent.name
    # Nothing installs under generic top-level names.
    assert not {n.split("/")[0] for n in names} & {"envs", "agents", "assets", "tests", "examples"}


def test_installed_package_finds_its_template():
    from quadsim.physics.model import template_path

    assert Path(template_path()).is_file()
    assert Path(template_path()).read_text().lstrip().startswith("<!--")


def test_the_former_flat_module_names_still_import():
    """quadsim.params, quadsim.recording, ... are the very modules of the layered layout (quadsim._flat_names)."""
    import importlib

    from quadsim._flat_names import MOVED

    for old, new in MOVED.items():
        assert importlib.import_module(old) is importlib.import_module(new), old
    from quadsim.faults import FaultSchedule, preset  # packages that re-export the former modules' names
    from quadsim.simulation import SimulationConfig, simulate

    assert callable(simulate) and SimulationConfig().physics_dt == 0.01 and isinstance(preset("paper-1"), FaultSchedule)
