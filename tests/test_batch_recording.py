"""Rerun for batches: one recording, one entity tree per vehicle, a 3D view of all; campaigns record chosen runs."""

from __future__ import annotations

import dataclasses
import os
import tomllib

import numpy as np
import pyarrow as pa
import pytest

from quadsim.campaigns.command import main as campaign_main
from quadsim.campaigns.recording import chosen_runs
from quadsim.campaigns.spec import parse_campaign
from quadsim.faults import preset
from quadsim.simulation import Rollout, SimulationConfig, simulate_batch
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


def _temporal(chunks) -> pa.RecordBatch:
    (chunk,) = [c for c in chunks if not c.is_static]
    return chunk.to_record_batch()


def _static(chunks) -> pa.RecordBatch:
    (chunk,) = [c for c in chunks if c.is_static]
    return chunk.to_record_batch()


def test_one_recording_holds_a_tree_per_vehicle_and_verifies(batch, tmp_path):
    configs, rollouts = batch
    path = save_batch_rrd(rollouts, tmp_path / "batch.rrd", ids=["a", "b", "c"], schedules=[c.faults for c in configs])
    assert verified(path)
    entities = entity_chunks(path)
    for name in ("a", "b", "c"):
        for leaf in ("plots", "summary"):
            assert f"/vehicles/{name}/{leaf}" in entities, leaf
    assert "/vehicles/b/events/faults" in entities  # paper-1's onsets, shifted into the flight
    assert "/vehicles/a/events/faults" not in entities
    # One multi-value entity per vehicle holds every series, in the order of its static names.
    r = rollouts[1]
    plots = _temporal(entities["/vehicles/b/plots"])
    assert plots.num_rows == r.t.size
    values = np.array(plots.column("Scalars:scalars").to_pylist())
    names = _static(entities["/vehicles/b/plots"]).column("SeriesLines:names").to_pylist()[0]
    assert values.shape == (r.t.size, 20 + 2 * len(r.channels)) and len(names) == values.shape[1]
    np.testing.assert_array_equal(values[:, 0:4], r.reference)
    np.testing.assert_array_equal(values[:, 4:8], r.y_true[:, :4])
    np.testing.assert_array_equal(values[:, 8:12], r.y_meas[:, :4])
    np.testing.assert_array_equal(values[:, 12:16], r.thrusts)
    np.testing.assert_array_equal(values[:, 16:20], r.saturation != 0)
    np.testing.assert_array_equal(values[:, 20:], np.hstack([r.f_true, r.f_hat]))
    assert names[0] == "z reference (m)" and names[12] == "rotor 1 thrust (N)" and names[20] == "T fault true (N)"
    # The 3D scene: one trail and one mesh instance per vehicle, labelled with its outcome.
    trails = _static(entities["/world/trails"])
    assert trails.column("LineStrips3D:labels").to_pylist()[0] == ["a: survived", "b: survived", "c: survived"]
    assert [len(s) for s in trails.column("LineStrips3D:strips").to_pylist()[0]] == [x.t.size for x in rollouts]
    poses = _temporal(entities["/world/fleet"])
    translations = np.array(poses.column("InstancePoses3D:translations").to_pylist())  # (K, vehicles, 3)
    assert translations.shape == (r.t.size, 3, 3)
    np.testing.assert_allclose(translations[:, 1], r.position, rtol=1e-6)
    assert "Mesh3D:vertex_positions" in _static(entities["/world/fleet"]).schema.names


def test_vehicles_that_stop_early_keep_their_last_pose(batch, tmp_path):
    _, rollouts = batch
    stopped = dataclasses.replace(
        rollouts[2],
        terminated="crash",
        **{f.name: getattr(rollouts[2], f.name)[:40] for f in dataclasses.fields(Rollout)
           if isinstance(getattr(rollouts[2], f.name), np.ndarray) and len(getattr(rollouts[2], f.name)) == 100},
    )  # fmt: skip
    path = save_batch_rrd([rollouts[0], stopped], tmp_path / "x.rrd", ids=["ok", "a b:c"], every=3)
    assert verified(path)
    entities = entity_chunks(path)
    assert _temporal(entities["/vehicles/ok/plots"]).num_rows == thinned(rollouts[0], 3).t.size == 34
    assert _temporal(entities[r"/vehicles/a\ b\:c/plots"]).num_rows == thinned(stopped, 3).t.size == 14
    (event,) = _temporal(entities[r"/vehicles/a\ b\:c/events/faults"]).column("TextLog:text").to_pylist()
    assert event == ["stopped early: crash"]
    translations = np.array(_temporal(entities["/world/fleet"]).column("InstancePoses3D:translations").to_pylist())
    assert translations.shape == (34, 2, 3)  # every time of either vehicle
    np.testing.assert_allclose(translations[-1, 1], stopped.position[-1], rtol=1e-6)  # held after its stop
    labels = _static(entities["/world/trails"]).column("LineStrips3D:labels").to_pylist()[0]
    assert labels == ["ok: survived", "a b:c: crash"]


def test_the_recording_does_not_depend_on_how_the_rollouts_sit_in_memory(batch, tmp_path):
    _, rollouts = batch  # simulate_batch's rollouts are columns of its (K, N, width) arrays
    copies = [
        dataclasses.replace(r, **{f.name: np.array(getattr(r, f.name)) for f in dataclasses.fields(Rollout)
                                  if isinstance(getattr(r, f.name), np.ndarray)})
        for r in rollouts
    ]  # fmt: skip
    assert not rollouts[0].thrusts.flags.c_contiguous and copies[0].thrusts.flags.c_contiguous
    found = []
    for name, batch_ in (("views", rollouts), ("copies", copies)):
        entities = entity_chunks(save_batch_rrd(batch_, tmp_path / f"{name}.rrd", every=7))
        plots = [np.array(_temporal(entities[f"/vehicles/{i}/plots"]).column("Scalars:scalars").to_pylist())
                 for i in range(3)]  # fmt: skip
        fleet = _temporal(entities["/world/fleet"]).column("InstancePoses3D:quaternions").to_pylist()
        trails = _static(entities["/world/trails"]).column("LineStrips3D:strips").to_pylist()
        found.append((plots, fleet, trails))
    for a, b in zip(found[0][0], found[1][0], strict=True):
        np.testing.assert_array_equal(a, b)
    assert found[0][1:] == found[1][1:]
    r = thinned(rollouts[1], 7)  # 100 periods: every 7th and the last
    np.testing.assert_array_equal(found[0][0][1][:, 12:16], r.thrusts)
    np.testing.assert_allclose(np.array(found[0][1])[:, 1], r.quat[:, [1, 2, 3, 0]], rtol=1e-6)


def _views(item):
    if hasattr(item, "class_identifier"):
        yield item
    for child in getattr(item, "contents", None) or () if not isinstance(getattr(item, "contents", None), str) else ():
        yield from _views(child)


def test_blueprint_shows_all_vehicles_in_one_3d_view_and_a_tab_each():
    channels = [("T", "tau_phi")] * 20
    blueprint = batch_blueprint([f"v{i}" for i in range(20)], plotted=3, channels=channels)
    views = list(_views(blueprint.root_container))
    (spatial,) = [v for v in views if v.class_identifier == "3D"]
    assert spatial.origin == "world" and spatial.name == "20 vehicles (m)"
    plots = [v for v in views if v.class_identifier == "TimeSeries"]
    assert {v.origin for v in plots} == {"vehicles/v0/plots", "vehicles/v1/plots", "vehicles/v2/plots"}
    shown = {v.name: np.nonzero(v.defaults[0].visible_series.as_arrow_array().to_pylist())[0].tolist() for v in plots}
    assert shown["z (m)"] == [0, 4, 8] and shown["psi (rad)"] == [3, 7, 11]
    assert shown["rotor thrusts (N)"] == [12, 13, 14, 15] and shown["saturation (1 = clipped)"] == [16, 17, 18, 19]
    assert shown["faults: true vs estimated (T, tau_phi)"] == [20, 21, 22, 23]
    # Without channels: the tabs of a tree of one entity per series (the live vector env's).
    live = list(_views(batch_blueprint(["0", "1"]).root_container))
    assert {v.origin for v in live} >= {"vehicles", "vehicles/0/plots/outputs/z", "vehicles/1/plots/thrusts"}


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
    assert f"/vehicles/{last}/plots" in entities and f"/vehicles/{spec.runs[0].run_id}/plots" in entities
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
