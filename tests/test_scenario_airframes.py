"""Scenario files fly any airframe: ``[vehicle] airframe`` (a preset, a TOML file, a table), ``motor_lag`` and
``reallocate``, through ``quadsim run``; bad keys name their path."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadsim.cli import main
from quadsim.physics.airframe import Airframe
from quadsim.simulation.scenario import load_scenario, parse_scenario

CRAZYFLIE = """name = "crazyflie-yaw"
[vehicle]
airframe = "crazyflie2x"
[timing]
duration = 2.0
[reference]
steps = [{ t = 0.5, psi = 0.5 }]
"""


def test_quadsim_run_flies_a_crazyflie_scenario_file(tmp_path, capsys):
    """The 27-g X quad holds 1 m and turns 0.5 rad in yaw: four thrust columns at m g / 4 before the step."""
    path = tmp_path / "crazyflie.toml"
    path.write_text(CRAZYFLIE)
    scenario = load_scenario(path)
    assert scenario.config.airframe == Airframe.preset("crazyflie2x") and not scenario.config.quad_path
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "crazyflie-yaw" and summary["terminated"] is None
    data = np.load(out / "rollout.npz")
    thrusts, psi = data["thrusts"], data["y_true"][:, 3]
    hover = Airframe.preset("crazyflie2x").hover_thrusts()
    assert thrusts.shape == (200, 4)
    np.testing.assert_allclose(thrusts[:50], np.tile(hover, (50, 1)), rtol=1e-9)
    assert abs(psi[-1] - 0.5) < 0.02 and np.abs(data["y_true"][:, 0] - 1.0).max() < 1e-6
    assert "crazyflie-yaw: flew the whole run" in capsys.readouterr().out


def test_an_airframe_toml_next_to_the_scenario_and_its_motor_keys(tmp_path):
    """A relative .toml path is read from the scenario's folder; motor_lag and reallocate reach the config."""
    (tmp_path / "heavy.toml").write_text('preset = "firefly"\nname = "heavy-firefly"\nmass = 1.8\n')
    path = tmp_path / "hexa.toml"
    path.write_text('[vehicle]\nairframe = "heavy.toml"\nmotor_lag = false\nreallocate = "oracle"\n'
                    "[timing]\nduration = 1.0\n")  # fmt: skip
    config = load_scenario(path).config
    assert config.airframe.name == "heavy-firefly" and config.airframe.mass == 1.8 and config.n_rotors == 6
    assert config.motor_lag is False and not config.flown_airframe.motor_lagged and config.reallocate == "oracle"
    inline = parse_scenario({"vehicle": {"airframe": {"preset": "firefly", "mass": 1.8, "name": "heavy-firefly"}}})
    assert inline.config.airframe == config.airframe


@pytest.mark.parametrize(
    ("vehicle", "message"),
    [
        ({"airframe": "crazyflie2x", "preset": "paper"}, r"vehicle\.airframe: not with vehicle\.preset"),
        ({"airframe": "firefly", "overrides": {"m": 2.0}}, r"vehicle\.airframe: not with vehicle\.overrides"),
        ({"airframe": 3}, r"vehicle\.airframe: expected a preset name"),
        ({"airframe": "big-hexa"}, r"vehicle\.airframe: .*big-hexa"),
        ({"airframe": "missing.toml"}, r"vehicle\.airframe: no airframe file missing\.toml"),
        ({"airframe": {"preset": "firefly", "mas": 1.0}}, r"vehicle\.airframe: .*unknown Airframe field"),
        ({"motor_lag": True}, r"vehicle\.motor_lag: .*applies to an airframe"),
        ({"airframe": "firefly", "reallocate": "always"}, r"vehicle\.reallocate: .*must be one of"),
        ({"airframe": "firefly", "motor_lag": "no"}, r"vehicle\.motor_lag: expected bool"),
    ],
)
def test_bad_vehicle_keys_name_the_key(vehicle, message):
    with pytest.raises(ValueError, match=message):
        parse_scenario({"vehicle": vehicle})


def test_rotor_faults_past_the_fourth_on_a_hexacopter_scenario():
    """rotor6 is a fault target of the firefly (not of the quad: the error names the rotors it has)."""
    faults = {"list": [{"target": "rotor6", "kind": "rotor_off", "onset": 0.5}]}
    scenario = parse_scenario({"vehicle": {"airframe": "firefly", "reallocate": "oracle"}, "faults": faults,
                               "timing": {"duration": 1.0}})  # fmt: skip
    assert scenario.config.faults.faults[0].target.value == "rotor6"
    with pytest.raises(ValueError, match=r"rotor1\.\.rotor4"):
        parse_scenario({"vehicle": {"airframe": "crazyflie2x"}, "faults": faults})
