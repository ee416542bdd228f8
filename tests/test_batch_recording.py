"""Rerun for batches: one recording, one entity tree per vehicle, a 3D view of all; campaigns record chosen runs."""

from __future__ import annotations

import os
import tomllib

import numpy as np
import pytest

from quadsim.campaigns.command import main as campaign_main
from quadsim.campaigns.recording import chosen_runs
from quadsim.campaigns.spec import parse_campaign
from quadsim.faults import preset
from quadsim.simulation import SimulationConfig, simulate_batch
from quadsim.simulation.batch_recording import batch_blueprint, save_batch_rrd, thinned

from rerun_checks import entity_chunks, verified

CAMPAIGN = """
name = "tiny"
controllers = ["pid+ftc"]
chunk_size = 4
[flight]
duration = 2.0
[axes]
seed = [0, 1]
[[faults]]
kind = "none"
[[faults]]
name = "thrust-bias"
kind = "bias_gain"
target = "T"
magnitude = 2.0
onset = 1.0
"""


@pytest.fixture(autouse=True)
def rerun_home(tmp_path, monkeypatch):
    env = {"XDG_CONFIG_HOME": str(tmp_path / "config"), "XDG_DATA_HOME": str(tmp_path / "data")}
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    return env


@pytest.fixture(scope="module")
def batch():
    configs = [
        SimulationConfig(duration=1.0, seed=0),
        SimulationConfig(duration=1.0, seed=1, faults=preset("paper-1", time_shift=-49.5)),
        SimulationConfig(duration=1.0, seed=2, plant_params=SimulationConfig().params.replace(m=0.3)),
    ]
    return configs, simulate_batch(configs)


def test_one_recording_holds_a_tree_per_vehicle_and_verifies(batch, tmp_path):
    configs, rollouts = batch
    path = save_batch_rrd(rollouts, tmp_path / "batch.rrd", ids=["a", "b", "c"], schedules=[c.faults for c in configs])
    assert verified(path)
    entities = entity_chunks(path)
    for name in ("a", "b", "c"):
        for leaf in ("world/quad", "world/trail", "plots/outputs/z/true", "plots/thrusts/rotor1", "summary"):
            assert f"/vehicles/{name}/{leaf}" in entities, leaf
    (pose,) = [c for c in entities["/vehicles/b/world/quad"] if not c.is_static]
    assert pose.num_rows == rollouts[1].t.size
    assert "/vehicles/b/events/faults" in entities  # paper-1's onsets, shifted into the flight
    assert "/vehicles/a/events/faults" not in entities


def _views(item):
    if hasattr(item, "class_identifier"):
        yield item
    for child in getattr(item, "contents", None) or () if not isinstance(getattr(item, "contents", None), str) else ():
        yield from _views(child)


def test_blueprint_shows_all_vehicles_in_one_3d_view_and_a_tab_each():
    blueprint = batch_blueprint([f"v{i}" for i in range(20)], plotted=3)
    views = list(_views(blueprint.root_container))
    (spatial,) = [v for v in views if v.class_identifier == "3D"]
    assert spatial.origin == "vehicles" and spatial.name == "20 vehicles (m)"
    plotted = {v.origin.split("/")[1] for v in views if v.origin.startswith("vehicles/")}
    assert plotted == {"v0", "v1", "v2"}


def test_thinning_keeps_every_kth_period_and_the_last(batch):
    _, rollouts = batch
    r = rollouts[0]
    t = thinned(r, 30)
    np.testing.assert_array_equal(t.t, np.append(r.t[::30], r.t[-1]))
    assert t.position.shape == (t.t.size, 3) and thinned(r, 1) is r
    with pytest.raises(ValueError, match="every must be an integer >= 1"):
        thinned(r, 0)


def test_bad_ids_raise(batch, tmp_path):
    _, rollouts = batch
    with pytest.raises(ValueError, match="one id per rollout"):
        save_batch_rrd(rollouts, tmp_path / "x.rrd", ids=["a"])
    with pytest.raises(ValueError, match="distinct"):
        save_batch_rrd(rollouts, tmp_path / "x.rrd", ids=["a", "a", "b"])
    with pytest.raises(ValueError, match="without '/'"):
        save_batch_rrd(rollouts, tmp_path / "x.rrd", ids=["a", "b/c", "d"])
    assert not (tmp_path / "x.rrd").exists()


def test_campaign_records_the_chosen_runs(tmp_path, capsys):
    spec_file = tmp_path / "tiny.toml"
    spec_file.write_text(CAMPAIGN)
    spec = parse_campaign(tomllib.loads(CAMPAIGN))
    last = spec.runs[-1].run_id
    out = tmp_path / "out"
    assert campaign_main([str(spec_file), "--out", str(out), "--quiet", "--workers", "1",
                          "--record-runs", "1", "--record-ids", last]) == 0  # fmt: skip
    assert "recording.rrd" in capsys.readouterr().out
    path = out / "recording.rrd"
    assert verified(path)
    entities = entity_chunks(path)
    assert f"/vehicles/{last}/world/quad" in entities and f"/vehicles/{spec.runs[0].run_id}/world/quad" in entities
    assert len({e.split("/")[2] for e in entities if e.startswith("/vehicles/")}) == 2


def test_an_unknown_run_id_fails_before_the_campaign_flies(tmp_path, capsys):
    spec_file = tmp_path / "tiny.toml"
    spec_file.write_text(CAMPAIGN)
    out = tmp_path / "out"
    assert campaign_main([str(spec_file), "--out", str(out), "--quiet", "--record-ids", "nope"]) == 2
    assert "no run of campaign 'tiny' has the id(s) ['nope']" in capsys.readouterr().err
    assert not (out / "results.parquet").exists()
    spec = parse_campaign(tomllib.loads(CAMPAIGN))
    assert [r.run_id for r in chosen_runs(spec, count=2, run_ids=[spec.runs[3].run_id])] == [
        spec.runs[3].run_id, spec.runs[0].run_id, spec.runs[1].run_id,
    ]  # fmt: skip
    assert os.environ["XDG_CONFIG_HOME"]
