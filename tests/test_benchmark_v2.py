"""Benchmark version 2 (``quadsim benchmark --version 2``): three airframes, fault blocks per airframe, factories
designed on the airframe they fly, ``--airframe``, the quick variant, and the leaderboard per airframe with the
controllability of its rotor faults beside their survival. Flights are a tiny campaign derived from the v2 file."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import tomllib
from collections import Counter
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from quadsim.campaigns import load_campaign, parse_campaign
from quadsim.campaigns.benchmark import (
    BENCHMARK,
    BENCHMARK_V2,
    END,
    END_V2,
    START,
    START_V2,
    VERSIONS,
    airframe_variant,
    main,
    quick_variant,
)
from quadsim.campaigns.chunks import chunks_of, run_chunk
from quadsim.physics.airframe import Airframe
from quadsim.physics.controllability import analyse

AIRFRAMES = ("paper", "crazyflie2x", "firefly")
FAMILIES = {  # version 1.1's families
    "healthy", "actuator-bias-thrust", "actuator-bias-torque", "actuator-bias-yaw", "actuator-gain",
    "actuator-stuck", "actuator-drift-thrust", "actuator-noise", "actuator-intermittent", "actuator-delay",
    "rotor-loss", "rotor-off", "rotor-stuck", "sensor-bias-altitude", "sensor-bias-attitude", "sensor-stuck",
    "sensor-drift-altitude", "sensor-drift-attitude", "sensor-noise-altitude", "sensor-noise-attitude",
    "sensor-delay",
}  # fmt: skip


def v2_data() -> dict:
    return tomllib.loads(resources.files("quadsim.assets").joinpath("campaigns", f"{BENCHMARK_V2}.toml").read_text())


# ---------------------------------------------------------------------- factories a campaign imports (by this file)
SEEN: list = []  # what make_recording was designed with


class _Broken:
    """A controller whose commands are ``value`` on every channel (NaN, or -g on z: zero thrust)."""

    def __init__(self, n: int, value: np.ndarray) -> None:
        self.n, self.value = n, value

    def reset(self, ids=None) -> None:
        pass

    def virtual_acceleration(self, reference, y):
        return np.broadcast_to(self.value, np.shape(y)).copy()


def make_nan(*, params, control_dt, n):
    return _Broken(n, np.full(4, np.nan))


def make_zero_thrust(*, params, control_dt, n):
    return _Broken(n, np.array([-9.81, 0.0, 0.0, 0.0]))  # v_z = -g: T = m (g + v_z) = 0


def make_recording(*, params, control_dt, n):
    from quadsim.agents.indi import make

    SEEN.append(params)
    return make(params=params, control_dt=control_dt, n=n)


# ---------------------------------------------------------------------- the shipped file
def test_v2_flies_three_airframes_with_their_motors_every_family_and_every_rotor() -> None:
    spec = load_campaign(BENCHMARK_V2)
    assert VERSIONS == {"1": BENCHMARK, "2": BENCHMARK_V2} and spec.version == "2"
    assert [a.name for a in spec.airframes] == list(AIRFRAMES)
    assert [c.name for c in spec.controllers] == ["pid", "pid+ftc", "indi", "pid+ftc+realloc"]
    assert spec.controller("pid+ftc+realloc").reallocate == "isolated"
    lag = {r.airframe: dict(r.vehicle)["motor_lag"] for r in spec.runs}
    assert lag == {"paper": False, "crazyflie2x": False, "firefly": True}  # each airframe's own motors
    families = {a: {r.family for r in spec.runs if r.airframe == a} for a in AIRFRAMES}
    assert all(f == FAMILIES for f in families.values())
    for airframe in spec.airframes:
        rotors = {dict(r.fault)["target"] for r in spec.runs if r.airframe == airframe.name and r.family == "rotor-off"}
        assert rotors == {f"rotor{i + 1}" for i in range(airframe.n_rotors)}
    assert {int(dict(r.axes)["seed"]) for r in spec.runs} == {0, 1, 2}
    per_airframe = Counter(r.airframe for r in spec.runs)
    # 147 cases on a quad (version 1.1's at one onset), 165 on the hexacopter (two more rotors in three families)
    assert per_airframe == {
        "paper": 4 * 3 * 147,
        "crazyflie2x": 4 * 3 * 147,
        "firefly": 4 * 3 * 165,
    }  # 4 controllers, 3 seeds


def test_v2_scales_magnitudes_in_a_vehicles_units_to_it() -> None:
    """A thrust bias is the same share of each vehicle's weight (to two significant digits: within 5 %)."""
    spec = load_campaign(BENCHMARK_V2)
    for airframe in spec.airframes:
        biases = sorted(
            dict(r.fault)["beta"] for r in spec.runs
            if r.airframe == airframe.name and r.family == "actuator-bias-thrust" and r.controller == "pid"
            and dict(r.axes)["seed"] == 0
        )  # fmt: skip
        np.testing.assert_allclose(np.array(biases) / airframe.hover_thrust, [-0.87, -0.44, 0.44], rtol=0.05)


def test_quick_v2_keeps_every_family_airframe_and_controller_on_one_seed() -> None:
    full = load_campaign(BENCHMARK_V2)
    quick = parse_campaign(quick_variant(v2_data()))
    assert quick.name == f"{BENCHMARK_V2}-quick" and len(quick.runs) == 684
    assert Counter(r.airframe for r in quick.runs) == {"paper": 4 * 55, "crazyflie2x": 4 * 55, "firefly": 4 * 61}
    assert {(r.airframe, r.family, r.controller) for r in quick.runs} == {
        (r.airframe, r.family, r.controller) for r in full.runs
    }
    assert {dict(r.axes)["seed"] for r in quick.runs} == {0.0}
    assert {r.run_id for r in quick.runs} <= {r.run_id for r in full.runs}  # a subset of the full benchmark's runs


def test_airframe_variant_flies_the_same_runs_of_one_airframe() -> None:
    full = load_campaign(BENCHMARK_V2)
    for name in AIRFRAMES:
        one = parse_campaign(airframe_variant(v2_data(), name))
        assert one.name == f"{BENCHMARK_V2}-{name}" and [a.name for a in one.airframes] == [name]
        assert [r.run_id for r in one.runs] == [r.run_id for r in full.runs if r.airframe == name]
    with pytest.raises(ValueError, match=r"--airframe: 'hummingbird' is not an airframe of quadsim-ftc-v2; allowed: "
                                         r"\['paper', 'crazyflie2x', 'firefly'\]"):  # fmt: skip
        airframe_variant(v2_data(), "hummingbird")


# ---------------------------------------------------------------------- fault blocks per airframe, factories on them
def _tiny(controllers: list, families=("healthy", "rotor-loss", "rotor-off"), duration: float = 2.0) -> dict:
    """The v2 document cut to a few families (the rotor-loss at 30 %), one seed, short flights."""
    data = copy.deepcopy(v2_data())
    data["name"] = "v2-tiny"
    data["controllers"] = controllers
    data["flight"]["duration"] = duration
    data["axes"]["seed"] = [0]
    blocks = []
    for block in data["faults"]:
        if block["name"] in families:
            if "onset" in block:
                block["onset"] = 1.0
            if block["name"] == "rotor-loss":
                block["magnitude"], block["target"] = [0.3], "rotor1"
            blocks.append(block)
    data["faults"] = blocks
    return data


def test_fault_blocks_fly_on_their_airframes_only() -> None:
    spec = parse_campaign(_tiny(["pid"]))
    cases = Counter((r.airframe, r.family) for r in spec.runs)
    assert cases == {
        ("paper", "healthy"): 1, ("paper", "rotor-loss"): 1, ("paper", "rotor-off"): 4,
        ("crazyflie2x", "healthy"): 1, ("crazyflie2x", "rotor-loss"): 1, ("crazyflie2x", "rotor-off"): 4,
        ("firefly", "healthy"): 1, ("firefly", "rotor-loss"): 1, ("firefly", "rotor-off"): 6,
    }  # fmt: skip
    data = _tiny(["pid"])
    data["faults"][-1]["airframe"] = ["firefly", "hummingbird"]
    with pytest.raises(ValueError, match=r"faults\[4\]\.airframe\[1\]: 'hummingbird' is not an airframe of this "
                                         r"campaign; allowed: \['paper', 'crazyflie2x', 'firefly'\]"):  # fmt: skip
        parse_campaign(data)
    data["faults"][-1]["airframe"] = ["paper"]  # rotors 5 and 6 on a quad
    with pytest.raises(ValueError, match=r"faults\[4\]\.target: 'rotor5' is not a rotor of airframe 'paper'"):
        parse_campaign(data)
    plain = {"name": "plain", "faults": [{"kind": "none", "airframe": "paper"}]}
    with pytest.raises(ValueError, match=r"faults\[0\]\.airframe: the campaign flies no airframe"):
        parse_campaign(plain)


def test_a_factory_is_designed_on_the_airframe_it_flies() -> None:
    spec = parse_campaign(_tiny([{"name": "rec", "controller": "test_benchmark_v2:make_recording"}],
                                families=("healthy",), duration=0.5))  # fmt: skip
    SEEN.clear()
    for chunk in chunks_of(spec):
        rows = run_chunk(spec, chunk.runs)
        assert [r["outcome"] for r in rows] == ["survived"]
    assert [type(p).__name__ for p in SEEN] == ["QuadParams", "Airframe", "Airframe"]  # paper flies as QuadParams
    assert SEEN[0] == Airframe.preset("paper").to_quad_params()
    assert SEEN[1:] == [Airframe.preset("crazyflie2x"), Airframe.preset("firefly")]


# ---------------------------------------------------------------------- the leaderboard per airframe
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + " }"
    return repr(v)


def _toml(data: dict) -> str:
    """A campaign document as TOML: scalars and lists, then its tables, then its arrays of tables."""
    lines = [f"{json.dumps(k)} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict) and k != "faults"]
    for key, table in data.items():
        if isinstance(table, dict):
            lines += [f"[{key}]", *(f"{json.dumps(k)} = {_value(v)}" for k, v in table.items())]
    for block in data["faults"]:
        lines += ["[[faults]]", *(f"{json.dumps(k)} = {_value(v)}" for k, v in block.items())]
    return "\n".join(lines) + "\n"


def _table_rows(text: str, heading: str) -> list[list[str]]:
    """The rows of the first Markdown table after ``heading`` in ``text``."""
    lines = text.split(heading, 1)[1].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| "))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("| "):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def test_leaderboard_per_airframe_with_controllability_and_broken_controllers_last(tmp_path: Path) -> None:
    data = _tiny(["pid", {"name": "nan", "controller": "test_benchmark_v2:make_nan"},
                  {"name": "zero-thrust", "controller": "test_benchmark_v2:make_zero_thrust"}])  # fmt: skip
    source = tmp_path / "v2-tiny.toml"
    source.write_text(_toml(data))
    assert tomllib.loads(source.read_text()) == data
    doc = tmp_path / "BENCHMARK.md"
    quoted = f"Version 2 writes between `{START_V2}` and `{END_V2}`."  # a marker in the text is not one
    doc.write_text(f"# v1\n\n{START}\nversion 1's table\n{END}\n\n# v2\n\n{quoted}\n\n{START_V2}\nold\n{END_V2}\n")
    out = tmp_path / "out"
    assert main(["--benchmark", str(source), "--out", str(out), "--quiet", "--workers", "1",
                 "--leaderboard", str(doc)]) == 0  # fmt: skip
    text = (out / "leaderboard.md").read_text()
    assert [line[4:] for line in text.splitlines() if line.startswith("### ")] == list(AIRFRAMES)
    for name in AIRFRAMES:
        section = text.split(f"### {name}", 1)[1].split("### ", 1)[0]
        board = _table_rows(section, "runs.")
        ranks = {row[1]: (int(row[0]), float(row[3])) for row in board}
        assert set(ranks) == {"pid", "nan", "zero-thrust"}
        assert ranks["pid"][0] == 1 and ranks["pid"][1] > 0
        assert ranks["nan"][1] == ranks["zero-thrust"][1] == 0 and min(ranks["nan"][0], ranks["zero-thrust"][0]) > 1
        controllability = _table_rows(section, f"Rotor faults of {name}: controllability and survival.")
        airframe = Airframe.preset(name)
        off = next(row for row in controllability if row[0] == "rotor-off")
        assert off[2] == ",".join(str(i + 1) for i in range(airframe.n_rotors))
        no_yaw = analyse(airframe, failed=(0,), yaw=False)
        assert float(off[5]) == pytest.approx(no_yaw.acai, abs=5e-4 * max(1.0, abs(no_yaw.acai)))
        assert off[6] == ("yes" if no_yaw.controllable else "no") and off[4] == "no"  # no hover with yaw
        assert off[8:] == ["0", "0"]  # survival of nan and zero-thrust
        if not no_yaw.controllable:  # the quads: no hover margin even without yaw, every flight lost
            assert off[7] == "0"
    # firefly keeps a margin without yaw after any single loss; the quads do not
    assert "0.994" in text.split("### firefly", 1)[1]
    written = doc.read_text()
    assert f"{START}\nversion 1's table\n{END}" in written  # version 1's section untouched
    assert written.startswith(f"# v1\n\n{START}\nversion 1's table\n{END}\n\n# v2\n\n{quoted}\n\n{START_V2}\n`v2-tiny`")
    assert "\nold\n" not in written and written.endswith(f"\n{END_V2}\n") and "### firefly" in written


def test_cli_version_and_airframe_errors(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--version", "2", "--benchmark", BENCHMARK, "--out", "x"])
    assert "not allowed with argument" in capsys.readouterr().err
    assert main(["--version", "2", "--airframe", "hummingbird", "--out", "x"]) == 2
    assert "'hummingbird' is not an airframe of quadsim-ftc-v2" in capsys.readouterr().err


def test_a_submission_is_scored_by_its_module_path_and_a_missing_module_fails_before_flying(tmp_path, capsys) -> None:
    """The worked example of BENCHMARK.md, "Submitting a controller": ``--controller mine=MODULE:make`` from the
    repository's root with PYTHONPATH=.; a module not on the path is an error before any run flies."""
    source = tmp_path / "v2-tiny.toml"
    source.write_text(_toml(_tiny(["pid"], families=("healthy", "rotor-loss"))))
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "out"
    command = [str(Path(sys.executable).parent / "quadsim"), "benchmark", "--benchmark", str(source),
               "--out", str(out), "--quiet", "--workers", "1",
               "--controller", "mine=examples.submit_controller:make"]  # fmt: skip
    done = subprocess.run(command, cwd=root, env={**os.environ, "PYTHONPATH": "."}, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    for name in AIRFRAMES:
        section = (out / "leaderboard.md").read_text().split(f"### {name}", 1)[1]
        assert {row[1] for row in _table_rows(section, "runs.")} == {"pid", "mine"}
    assert main(["--benchmark", str(source), "--out", str(tmp_path / "none"), "--quiet",
                 "--controller", "mine=no_such_module_here:make"]) == 2  # fmt: skip
    assert "controller 'mine': no module 'no_such_module_here' on the Python path" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()
