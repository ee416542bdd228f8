"""Campaigns that fly airframes: ``[flight] airframe``, the ``airframe`` and ``reallocate`` axes, one batch per
airframe, the run ids of campaigns without airframes, the shipped hexacopter rotor-off study and its report's
controllability table."""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from pathlib import Path

import pyarrow as pa
import pytest

from quadsim.campaigns import chunks as chunks_module
from quadsim.campaigns import load_campaign, parse_campaign, run_campaign
from quadsim.campaigns.benchmark import BENCHMARK
from quadsim.campaigns.chunks import chunks_of
from quadsim.campaigns.report import controllability_table, write_report
from quadsim.campaigns.results import read_manifest
from quadsim.campaigns.spec import VEHICLE_COLUMNS, available_campaigns
from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe
from quadsim.physics.controllability import analyse

from table_checks import same_table

BASE = """
name = "airframes"
controllers = ["pid"]

[flight]
duration = 1.0

[axes]
seed = [0, 1]

[[faults]]
kind = "none"

[[faults]]
name = "rotor-loss"
kind = "loss_of_effectiveness"
target = "rotor1"
magnitude = 0.3
onset = 0.5
"""


def base(**tables) -> dict:
    """BASE with some tables updated key by key (``flight={...}`` adds to [flight])."""
    data = tomllib.loads(BASE)
    for key, value in tables.items():
        data[key] = {**data.get(key, {}), **value} if isinstance(value, dict) else value
    return data


def run_table(spec, out: Path) -> pa.Table:
    return run_campaign(spec, out, workers=1, progress=False).table


# ---------------------------------------------------------------------- parsing
def test_flight_airframe_as_preset_table_or_file(tmp_path: Path) -> None:
    spec = parse_campaign(base(flight={"airframe": "crazyflie2x", "reallocate": "oracle"}))
    assert [a.name for a in spec.airframes] == ["crazyflie2x"]
    config = spec.config(spec.runs[0])
    assert config.airframe == Airframe.preset("crazyflie2x") and config.reallocate == "oracle"
    row = spec.runs[0].parameters()
    assert {k: row[k] for k in VEHICLE_COLUMNS} == {
        "airframe": "crazyflie2x", "motor_lag": Airframe.preset("crazyflie2x").motor_lagged, "reallocate": "oracle",
    }  # fmt: skip

    table = parse_campaign(base(flight={"airframe": {"preset": "firefly", "name": "heavy", "mass": 1.8}}))
    assert table.airframes[0].name == "heavy" and table.config(table.runs[0]).airframe.mass == 1.8

    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "light.toml").write_text('preset = "firefly"\nname = "light"\nmass = 1.2\n')
    campaign = tmp_path / "light.toml"
    text = BASE.replace("[flight]\n", '[flight]\nairframe = "frames/light.toml"\nmotor_lag = false\n')
    campaign.write_text(text)
    spec = load_campaign(campaign)  # the path is relative to the campaign file
    config = spec.config(spec.runs[0])
    assert config.airframe.name == "light" and config.airframe.mass == 1.2
    assert not config.flown_airframe.motor_lagged and spec.runs[0].parameters()["motor_lag"] is False
    # the digest covers the airframe's content: another file behind the same path is another campaign
    (tmp_path / "frames" / "light.toml").write_text('preset = "firefly"\nname = "light"\nmass = 1.3\n')
    assert load_campaign(campaign).digest != spec.digest


def test_airframe_and_reallocate_axes_expand_airframe_by_airframe() -> None:
    spec = parse_campaign(base(axes={"airframe": ["firefly", "crazyflie2x"], "reallocate": ["none", "oracle"]}))
    # 2 airframes x 2 reallocations x 2 fault cases x 2 seeds, the airframes' runs consecutive
    assert len(spec.runs) == 16
    assert [r.airframe for r in spec.runs] == ["firefly"] * 8 + ["crazyflie2x"] * 8
    assert [r.reallocate for r in spec.runs[:8]] == [None] * 4 + ["oracle"] * 4
    assert len({r.run_id for r in spec.runs}) == 16
    assert [spec.config(r).vehicle_name for r in spec.runs] == [r.airframe for r in spec.runs]


@pytest.mark.parametrize(
    ("flight", "axes", "path"),
    [
        ({"airframe": "nope"}, {}, "flight.airframe: SimulationConfig.airframe: airframe must be a preset ["),
        ({"airframe": 3}, {}, "flight.airframe: expected a preset name ["),
        ({"airframe": "missing.toml"}, {}, "flight.airframe: no airframe file"),
        ({"airframe": {"preset": "firefly", "mass": -1.0}}, {}, "flight.airframe: SimulationConfig.airframe: Airf"),
        ({"airframe": {"preset": "firefly", "colour": 1}}, {}, "flight.airframe: SimulationConfig.airframe: unknown"),
        ({"airframe": "firefly", "preset": "paper"}, {}, "flight.airframe: not with flight.preset"),
        ({"airframe": "firefly"}, {"airframe": ["firefly"]}, "axes.airframe: not with flight.airframe"),
        ({}, {"airframe": []}, "axes.airframe: expected a value or a non-empty list"),
        ({}, {"airframe": ["firefly", "nope"]}, "axes.airframe[1]: SimulationConfig.airframe"),
        ({}, {"airframe": ["firefly", "firefly"]}, "axes.airframe[1]: airframe 'firefly' is already"),
        ({"overrides": {"m": 1.0}}, {"airframe": ["firefly"]}, "axes.airframe[0]: not with flight.overrides"),
        ({"reallocate": "psychic"}, {}, "flight.reallocate: unknown reallocation 'psychic'; allowed: ['none', "),
        ({"reallocate": "oracle"}, {"reallocate": ["none"]}, "axes.reallocate: not with flight.reallocate"),
        ({}, {"reallocate": ["none", "on"]}, "axes.reallocate[1]: unknown reallocation 'on'; allowed"),
        ({}, {"reallocate": ["none", "none"]}, "axes.reallocate: each choice once"),
        ({"motor_lag": True}, {}, "flight.motor_lag: applies to an airframe"),
        ({"motor_lag": "yes", "airframe": "firefly"}, {}, "flight.motor_lag: expected bool"),
        ({"motor_lag": True, "airframe": "paper"}, {}, "flight.motor_lag: SimulationConfig.motor_lag"),
        ({"airframe": "firefly"}, {"vehicle.mass": [0.1]}, "axes.vehicle.mass: perturbs the plus quad"),
    ],
)  # fmt: skip
def test_bad_airframe_settings_name_the_key_path(flight: dict, axes: dict, path: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_campaign(base(flight=flight, axes=axes))
    assert path in str(info.value)
    if "SimulationConfig.airframe: airframe must be" in path:  # and what is allowed
        assert all(name in str(info.value) for name in AIRFRAME_PRESETS)


def test_airframe_campaign_errors_on_a_rotor_it_lacks_and_on_a_policy() -> None:
    faults = [{"kind": "rotor_off", "target": ["rotor4", "rotor5"]}]
    with pytest.raises(ValueError, match=r"faults\[0\]\.target: 'rotor5' is not a rotor of airframe 'crazyflie2x'; "
                                         r"allowed rotors: rotor1\.\.rotor4"):  # fmt: skip
        parse_campaign(base(axes={"airframe": ["firefly", "crazyflie2x"]}, faults=faults))
    assert len(parse_campaign(base(axes={"airframe": ["firefly"]}, faults=faults)).runs) == 4
    with pytest.raises(ValueError, match=r"controllers\[1\]: 'ddpg:shipped' is designed on the plus quad"):
        parse_campaign(base(flight={"airframe": "firefly"}, controllers=["pid+ftc", "ddpg:shipped"]))
    # a factory is designed on the airframe it flies (tests/test_benchmark_v2.py)
    assert len(parse_campaign(base(flight={"airframe": "firefly"}, controllers=["mypkg.ctrl:make"])).runs) == 4


# ---------------------------------------------------------------------- run ids of campaigns without airframes
def test_campaigns_without_airframes_keep_their_run_ids_and_columns() -> None:
    """No airframe, motor_lag or reallocate: no vehicle column, and the ids these files always had (a change would
    orphan every stored campaign folder's chunks)."""
    spec = load_campaign(BENCHMARK)
    ids = json.dumps([r.run_id for r in spec.runs]).encode()
    assert hashlib.sha256(ids).hexdigest() == "b6eabe6adf3e69144e8caa61dc0ab5101abc55bf362e81fc18c77f396e6d257b"
    assert not set(VEHICLE_COLUMNS) & set(spec.runs[0].parameters()) and spec.airframes == ()
    assert parse_campaign(base()).runs[2].run_id == "bd37d76374c79b6e"
    assert {len(c.runs) for c in chunks_of(parse_campaign(base(chunk_size=3)))} == {3, 1}
    # setting one of them adds the columns, so those are other runs
    realloc = parse_campaign(base(flight={"reallocate": "none"}))
    assert realloc.runs[0].parameters()["airframe"] == "" and realloc.runs[2].run_id != "bd37d76374c79b6e"


# ---------------------------------------------------------------------- flying
def test_mixed_airframes_fly_one_batch_each_as_alone(tmp_path: Path, monkeypatch) -> None:
    flown = []
    batch = chunks_module.simulate_batch

    def counting(configs, *args, **kwargs):
        flown.append([c.vehicle_name for c in configs])
        return batch(configs, *args, **kwargs)

    monkeypatch.setattr(chunks_module, "simulate_batch", counting)
    mixed = parse_campaign(base(axes={"airframe": ["crazyflie2x", "firefly"]}))
    table = run_table(mixed, tmp_path / "mixed")
    assert flown == [["crazyflie2x"] * 4, ["firefly"] * 4]  # one batch per airframe
    assert table.column("airframe").to_pylist() == ["crazyflie2x"] * 4 + ["firefly"] * 4
    assert table.column("outcome").to_pylist() == ["survived"] * 8
    alone = [
        run_table(parse_campaign(base(flight={"airframe": name})), tmp_path / name)
        for name in ("firefly", "crazyflie2x")
    ]
    # the same runs (the same parameters, so the same ids), the same numbers bit for bit
    one = pa.concat_tables(alone).drop_columns(["index"]).sort_by("run_id")
    assert same_table(table.drop_columns(["index"]).sort_by("run_id"), one)


ROTOR_OFF = """
name = "hex-rotor-off"
controllers = ["pid"]

[flight]
duration = 3.0

[axes]
airframe = ["firefly_ppnnpn", "frames/pnpnpn.toml"]
reallocate = ["none", "oracle"]

[[faults]]
kind = "rotor_off"
target = "rotor1"
onset = 0.5
"""


@pytest.fixture(scope="module")
def rotor_off(tmp_path_factory) -> Path:
    """A PPNNPN hex and a P N P N P N one from a file, rotor 1 off at 0.5 s, 3-s flights, with and without
    reallocation, flown and reported (without reallocation the PPNNPN hex flips within 0.8 s of the onset, the
    P N P N P N one within 1.9 s)."""
    root = tmp_path_factory.mktemp("rotor-off")
    (root / "frames").mkdir()
    (root / "frames" / "pnpnpn.toml").write_text('preset = "firefly"\nname = "hex-file"\n')
    (root / "campaign.toml").write_text(ROTOR_OFF)
    spec = load_campaign(root / "campaign.toml")
    run_campaign(spec, root / "out", workers=1, progress=False)
    write_report(root / "out")
    return root / "out"


def test_reallocation_keeps_a_ppnnpn_hex_flying_after_a_rotor_off(rotor_off: Path) -> None:
    rows = json.loads((rotor_off / "controllability.json").read_text())
    by = {(r["airframe"], r["lost"]): r for r in rows}
    ppnnpn = by[("firefly_ppnnpn", "1")]
    assert ppnnpn["survival_oracle"] == 1.0 and ppnnpn["survival_none"] == 0.0
    assert ppnnpn["rotors"] == "PPNNPN" and ppnnpn["controllable"] and ppnnpn["controllable_no_yaw"]
    assert ppnnpn["acai"] == pytest.approx(analyse("firefly_ppnnpn", failed=(0,)).acai)
    # the airframe of a file, which the report knows from the manifest: P N P N P N, no yaw margin (ACAI 0)
    hexfile = by[("hex-file", "1")]
    assert hexfile["rotors"] == "PNPNPN" and hexfile["acai"] == 0.0 and not hexfile["controllable"]
    assert hexfile["controllable_no_yaw"] and hexfile["survival_oracle"] == 1.0 and hexfile["survival_none"] == 0.0
    assert "hex-file" in read_manifest(rotor_off)["airframes"]
    report = (rotor_off / "report.md").read_text()
    assert "## Controllability and survival" in report and "## Scores per airframe" in report
    assert "| firefly_ppnnpn | PPNNPN | 1 |" in report


def test_controllability_table_of_a_table_without_airframes_is_empty() -> None:
    table = pa.table({"controller": ["pid"], "fault_kind": ["none"], "outcome": ["survived"]})
    assert controllability_table(table) == []


# ---------------------------------------------------------------------- the shipped study
def test_the_firefly_rotor_off_asset_parses() -> None:
    assert "firefly-rotor-off" in available_campaigns()
    spec = load_campaign("firefly-rotor-off")
    assert [a.name for a in spec.airframes] == ["firefly", "firefly_ppnnpn"]
    assert {(r.airframe, r.reallocate) for r in spec.runs} == {
        (a, r) for a in ("firefly", "firefly_ppnnpn") for r in (None, "oracle")
    }
    rotors = {dict(r.fault).get("target") for r in spec.runs if dict(r.fault).get("kind") == "rotor_off"}
    assert rotors == {f"rotor{i}" for i in range(1, 7)}
    assert len(spec.runs) == 2 * 2 * 7 * 3 and {c.runs[0].airframe for c in chunks_of(spec)} == {
        "firefly", "firefly_ppnnpn",
    }  # fmt: skip
    assert all(len({r.airframe for r in c.runs}) == 1 for c in chunks_of(spec))
    assert math.isclose(spec.duration, 10.0)


def test_a_controller_that_reallocates_on_isolation_keeps_the_firefly_flying(tmp_path: Path) -> None:
    """A controller table's ``reallocate = "isolated"``: pid+ftc whose observer's isolation of the lost rotor
    reconfigures the allocation survives the Firefly's rotor-off; the same pid+ftc without it flips. Bad entries are
    refused naming the key."""
    data = base(
        flight={"airframe": "firefly", "duration": 4.0},
        controllers=[
            "pid+ftc",
            {"name": "pid+ftc+realloc", "controller": "pid", "ftc": True, "reallocate": "isolated"},
        ],
        faults=[{"name": "rotor-off", "kind": "rotor_off", "target": "rotor1", "onset": 1.0}],
        axes={"seed": [0]},
    )
    spec = parse_campaign(data)
    rows = {r["controller"]: r for r in run_table(spec, tmp_path / "out").to_pylist()}
    assert rows["pid+ftc+realloc"]["outcome"] == "survived" and rows["pid+ftc"]["outcome"] != "survived"
    assert spec.config(spec.runs[1]).reallocate == "isolated" and spec.config(spec.runs[0]).reallocate is None
    bad = {"name": "x", "controller": "pid", "ftc": True, "reallocate": "sometimes"}
    with pytest.raises(ValueError, match=r"reallocate: must be one of \['isolated', 'oracle'\]"):
        parse_campaign({**data, "controllers": [bad]})
    with pytest.raises(ValueError, match=r"reallocate = 'isolated' .* needs observer = true"):
        parse_campaign({**data, "controllers": [{"name": "x", "controller": "pid", "reallocate": "isolated"}]})
